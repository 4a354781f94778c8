#!/usr/bin/env bash
# Case study 3 of the paper (Section VIII, "Mitigating resource limitations"): four robots on
# BLACKHALL; map size over time, bytes received, time downloading and drop-outs for ALL against
# BANDIT-EXPLORE and the other strategies, and single-robot EBN. Prints what the paper claims
# (Fig. 5) next to what this run measured.
#
#   examples/case-study-3.sh [--reduced] [OUT]     (default OUT: case-study-3)
#
# --reduced: three rounds of 40 frames, one trial (a few minutes); without it the whole street,
# six rounds, M = 5. XMAP names the xmap executable (default: xmap on PATH).
. "$(dirname "$0")/case-study-lib.sh"
case_study resources case-study-3 -- "$@"
"$xmap" fleet run "$fleet" --out "$out" --force
echo
echo "Case study 3: resource limits on BLACKHALL ($(basename "$fleet"))"
python3 - "$out" <<'PY'
import csv, os, sys
out = sys.argv[1]
drives = list(csv.DictReader(open(os.path.join(out, "drives.csv"))))
timings = list(csv.DictReader(open(os.path.join(out, "timings.csv"))))
summary = {r["arm"]: r for r in csv.DictReader(open(os.path.join(out, "summary.csv")))}
arms = list(dict.fromkeys(r["arm"] for r in drives))
last = max(int(r["round"]) for r in drives)
mean = lambda xs: sum(xs) / len(xs) if xs else 0.0
size = {a: mean([float(r["map_nodes"]) for r in drives if r["arm"] == a and int(r["round"]) == last]) for a in arms}
received = {a: mean([float(r["git_pack_bytes"]) + float(r["market_bytes_received"]) for r in drives if r["arm"] == a])
            for a in arms}
download = {a: mean([float(r["downloading_seconds"]) for r in timings if r["arm"] == a]) for a in arms}
blind = {a: float(summary[a]["blind_per_100m"]) for a in arms}
print(f"{'arm':24s} {'map (last round)':>16s} {'bytes received':>15s} {'download s':>11s} {'blind m/100 m':>14s} {'P(X>=10 m)':>11s}")
print(f"{'':24s} {'':>16s} {'(per trade)':>15s} {'(per trade)':>11s}")
for a in arms:
    print(f"{a:24s} {size[a]:16.1f} {received[a]:15.0f} {download[a]:11.3f} {blind[a]:14.2f} {float(summary[a]['p_ge_10m']):11.3f}")
claims = []
if "all" in arms and "bandit-explore" in arms:
    claims += [
        ("BANDIT-EXPLORE keeps a smaller map than ALL", size["bandit-explore"] < size["all"],
         f"{size['bandit-explore']:.1f} against {size['all']:.1f} nodes"),
        ("BANDIT-EXPLORE receives fewer bytes than ALL", received["bandit-explore"] < received["all"],
         f"{received['bandit-explore']:.0f} against {received['all']:.0f} B a trade"),
        ("BANDIT-EXPLORE spends less time downloading than ALL", download["bandit-explore"] < download["all"],
         f"{download['bandit-explore']:.3f} against {download['all']:.3f} s a trade"),
        ("BANDIT-EXPLORE localises no better than ALL (the drop-off)", blind["bandit-explore"] >= blind["all"],
         f"{blind['bandit-explore']:.2f} against {blind['all']:.2f} blind m per 100 m"),
    ]
if "ebn" in arms:
    for a in arms:
        if a.startswith("bandit"):
            claims.append((f"{a} still beats single-robot EBN", blind[a] < blind["ebn"],
                           f"{blind[a]:.2f} against {blind['ebn']:.2f} blind m per 100 m"))
print()
print(f"{'claim (paper, Fig. 5)':56s} {'measured':9s} numbers")
for claim, ok, numbers in claims:
    print(f"{claim:56s} {'yes' if ok else 'no':9s} {numbers}")
PY
echo
echo "Report: $out/report.md (map size per round: $out/plots/map-size.png)"
