#!/usr/bin/env bash
# Case study 2 of the paper (Section VIII, "Scaling marketplace interactions with the size of
# the fleet"): teams of 2 to 5 robots on ST-ANNES, one fleet run per team size, and per robot
# the CPU time its server spent delivering what others bought, and the bytes it sent, by
# strategy, against team size. Prints what the paper claims next to what this run measured.
#
#   examples/case-study-2.sh [--reduced] [--to N] [OUT]     (default OUT: case-study-2)
#
# --reduced: teams of 2 to 4, two rounds of 20 frames, one trial (a few minutes); without it
# teams of 2 to 5, M = 5. --to N runs teams up to N robots (12 for the issue's scaling target).
# XMAP names the xmap executable (default: xmap on PATH).
. "$(dirname "$0")/case-study-lib.sh"
case_study scaling case-study-2 --to -- "$@"
largest=${to:-$([ $reduced = 1 ] && echo 4 || echo 5)}
mkdir -p "$out"
for n in $(seq 2 "$largest"); do
	sed "s/^robots: .*/robots: $n/; s/^name: \(.*\)/name: \1-$n/" "$fleet" >"$out/team-$n.yaml"
	"$xmap" fleet run "$out/team-$n.yaml" --out "$out/team-$n" --cache "$out/cache" --force
done
echo
echo "Case study 2: scaling ($(basename "$fleet"), teams of 2 to $largest)"
python3 - "$out" "$largest" <<'PY'
import csv, os, subprocess, sys
out, largest = sys.argv[1], int(sys.argv[2])
sizes = list(range(2, largest + 1))
# Per arm and team size: mean per robot and round of serving CPU and of bytes served.
cpu, sent, bought, trade = {}, {}, {}, {}
for n in sizes:
    d = os.path.join(out, f"team-{n}")
    for r in csv.DictReader(open(os.path.join(d, "timings.csv"))):
        cpu.setdefault(r["arm"], {}).setdefault(n, []).append(float(r["serving_cpu"]))
        trade.setdefault(r["arm"], {}).setdefault(n, []).append(float(r["trade_cpu"]))
    for r in csv.DictReader(open(os.path.join(d, "wire.csv"))):
        sent.setdefault(r["arm"], {}).setdefault(n, []).append(float(r["served_bytes_sent"]))
    for r in csv.DictReader(open(os.path.join(d, "drives.csv"))):
        bought.setdefault(r["arm"], {}).setdefault(n, []).append(float(r["purchases"]))
mean = lambda xs: sum(xs) / len(xs) if xs else 0.0
arms = sorted(cpu)
print(f"{'arm':24s} {'team':>4s} {'serving CPU s':>14s} {'bytes sent':>12s} {'purchases':>10s} {'trading CPU s':>14s}   (per robot and round)")
for a in arms:
    for n in sizes:
        print(f"{a:24s} {n:4d} {mean(cpu[a][n]):14.4f} {mean(sent[a][n]):12.0f} {mean(bought[a][n]):10.2f} {mean(trade[a][n]):14.4f}")
data = os.path.join(out, "scaling.dat")
with open(data, "w") as f:
    for a in arms:
        f.write(f"# {a}\n")
        for n in sizes:
            f.write(f"{n} {mean(cpu[a][n])} {mean(sent[a][n])}\n")
        f.write("\n\n")
try:
    plot = "set terminal pngcairo size 800,500; set key top left; set xlabel 'team size';"
    for col, name, label in ((2, "scaling-cpu.png", "serving CPU per robot and round (s)"),
                             (3, "scaling-bytes.png", "bytes sent per robot and round")):
        series = ", ".join(f"'{data}' index {i} using 1:{col} with linespoints title '{a}'" for i, a in enumerate(arms))
        subprocess.run(["gnuplot", "-e", f"{plot} set ylabel '{label}'; set output '{os.path.join(out, name)}'; plot {series}"],
                       check=True)
except (OSError, subprocess.CalledProcessError) as e:
    print(f"(no plots: {e})")
small, big = sizes[0], sizes[-1]
growth = lambda table, a: mean(table[a][big]) / mean(table[a][small]) if mean(table[a][small]) > 0 else float("inf")
team = big / small
print()
print(f"{'claim (paper, Fig. 4)':64s} {'measured':9s} numbers")
rows = []
if "all" in arms:
    g = growth(sent, "all")
    rows.append((f"ALL: bytes a robot sends grow with team size", g > 1.5, f"{g:.2f}x from {small} to {big} robots"))
    g = growth(cpu, "all")
    rows.append((f"ALL: a robot's serving CPU grows with team size", g > 1.5, f"{g:.2f}x from {small} to {big} robots"))
for a in arms:
    if not a.startswith("bandit"):
        continue
    g = growth(sent, a)
    rows.append((f"{a}: bytes a robot sends do not grow (< 1.5x)", g < 1.5, f"{g:.2f}x from {small} to {big} robots"))
    g = growth(cpu, a)
    rows.append((f"{a}: serving CPU grows no faster than the team", g <= team, f"{g:.2f}x against the team's {team:.1f}x"))
    g = growth(trade, a)
    rows.append((f"{a}: trading CPU grows no faster than the team", g <= team, f"{g:.2f}x against the team's {team:.1f}x"))
for claim, ok, numbers in rows:
    print(f"{claim:64s} {'yes' if ok else 'no':9s} {numbers}")
PY
echo
echo "Plots: $out/scaling-cpu.png, $out/scaling-bytes.png; runs: $out/team-*/"
