#!/usr/bin/env bash
# Case study 4 of the paper (Section VIII, "Exploiting trusted vendors"): five robots on RHODES;
# robot5 alone sees a structural change in mid-run, then everyone meets it. BANDIT-EXPLOIT (the
# most trusted seller, always) against BANDIT-EXPLORE-EXPLOIT (now and then another), and EBN.
# Prints what the paper claims (Fig. 6) next to what this run measured.
#
#   examples/case-study-4.sh [--reduced] [OUT]     (default OUT: case-study-4)
#
# --reduced: five rounds of 40 frames, one trial (a few minutes); without it the whole street,
# six rounds, M = 5. XMAP names the xmap executable (default: xmap on PATH).
. "$(dirname "$0")/case-study-lib.sh"
case_study trust case-study-4 -- "$@"
"$xmap" fleet run "$fleet" --out "$out" --force
change_round=$(sed -n 's/^change: {.*round: \([0-9]*\).*/\1/p' "$fleet")
change_robot=$(sed -n 's/^change: {robot: \([^,]*\),.*/\1/p' "$fleet")
echo
echo "Case study 4: trust on RHODES ($(basename "$fleet")); $change_robot meets the change in round $change_round"
python3 - "$out" "$change_round" "$change_robot" <<'PY'
import csv, os, sys
out, change, changer = sys.argv[1], int(sys.argv[2]), sys.argv[3]
drives = list(csv.DictReader(open(os.path.join(out, "drives.csv"))))
arms = list(dict.fromkeys(r["arm"] for r in drives))
def blind(rows):
    m = sum(float(r["metres"]) for r in rows)
    return 100 * sum(float(r["dropout_metres"]) for r in rows) / m if m else 0.0
after = {a: [r for r in drives if r["arm"] == a and int(r["round"]) > change] for a in arms}
before = {a: [r for r in drives if r["arm"] == a and int(r["round"]) < change] for a in arms}
# Purchases from the robot that met the change, in the trades from its round on, by others.
def from_changer(a):
    rows = [r for r in drives if r["arm"] == a and int(r["round"]) >= change and r["robot"] != changer]
    return sum(r["partners"].split().count(changer) for r in rows), len(rows)
print(f"{'arm':24s} {'blind m/100 m before':>21s} {'after the change':>17s} {'trades buying from ' + changer:>26s}")
for a in arms:
    n, of = from_changer(a)
    share = f"{n} of {of}" if a != "ebn" else "-"
    print(f"{a:24s} {blind(before[a]):21.2f} {blind(after[a]):17.2f} {share:>26s}")
claims = []
if "bandit-exploit" in arms and "bandit-explore-exploit" in arms:
    e, x = blind(after["bandit-explore-exploit"]), blind(after["bandit-exploit"])
    claims.append(("after the change, EXPLORE-EXPLOIT beats pure EXPLOIT", e < x, f"{e:.2f} against {x:.2f} blind m per 100 m"))
    ne, _ = from_changer("bandit-explore-exploit")
    nx, _ = from_changer("bandit-exploit")
    claims.append((f"EXPLORE-EXPLOIT buys from {changer} more often", ne > nx, f"{ne} against {nx} trades"))
if "ebn" in arms:
    for a in arms:
        if a != "ebn":
            claims.append((f"{a} beats EBN after the change", blind(after[a]) < blind(after["ebn"]),
                           f"{blind(after[a]):.2f} against {blind(after['ebn']):.2f}"))
print()
print(f"{'claim (paper, Fig. 6)':56s} {'measured':9s} numbers")
for claim, ok, numbers in claims:
    print(f"{claim:56s} {'yes' if ok else 'no':9s} {numbers}")
PY
echo
echo "Report: $out/report.md"
