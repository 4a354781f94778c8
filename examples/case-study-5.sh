#!/usr/bin/env bash
# Case study 5 of the paper (Section VIII, "Valuing data in the market"): three robots on
# OBSERVATORY, one fleet run per value metric gamma (Γ_M's choice policy: VO inliers, appearance
# match score, memory), and how many nodes the localiser had to compare on each side of each
# merge. Prints what the paper claims (Fig. 7) next to what this run measured.
#
#   examples/case-study-5.sh [--reduced] [OUT]     (default OUT: case-study-5)
#
# --reduced: three rounds of 40 frames, one trial (a few minutes); without it the whole street,
# five rounds, M = 5. XMAP names the xmap executable (default: xmap on PATH).
. "$(dirname "$0")/case-study-lib.sh"
case_study valuing case-study-5 -- "$@"
mkdir -p "$out"
for gamma in inliers appearance memory; do
	sed -e "s/^choice: .*/choice: $gamma/" -e "s/^name: \(.*\)/name: \1-$gamma/" "$fleet" >"$out/$gamma.yaml"
	"$xmap" fleet run "$out/$gamma.yaml" --out "$out/$gamma" --cache "$out/cache" --force
done
echo
echo "Case study 5: valuing data on OBSERVATORY ($(basename "$fleet"))"
python3 - "$out" <<'PY'
import csv, os, sys
out = sys.argv[1]
kinds = ("inliers", "appearance", "memory")
mean = lambda xs: sum(xs) / len(xs) if xs else 0.0
fig = {}
for g in kinds:
    s = next(csv.DictReader(open(os.path.join(out, g, "summary.csv"))))
    d = [r for r in csv.DictReader(open(os.path.join(out, g, "drives.csv"))) if int(r["purchases"]) > 0]
    fig[g] = dict(blind=float(s["blind_per_100m"]), tail=float(s["p_ge_10m"]),
                  lhs=mean([float(r["lhs_nodes"]) for r in d]), rhs=mean([float(r["rhs_nodes"]) for r in d]),
                  cand=mean([float(r["candidates"]) for r in d]), matched=mean([float(r["matched"]) for r in d]),
                  size=mean([float(r["map_nodes"]) for r in d]))
print(f"{'gamma':11s} {'blind m/100 m':>14s} {'P(X>=10 m)':>11s} {'LHS nodes':>10s} {'RHS nodes':>10s} {'pairs verified':>15s} {'matched':>8s} {'map':>6s}")
print(f"{'':11s} {'':>14s} {'':>11s} {'(per trade, compared by the localiser)':>38s}")
for g in kinds:
    f = fig[g]
    print(f"{g:11s} {f['blind']:14.2f} {f['tail']:11.3f} {f['lhs']:10.1f} {f['rhs']:10.1f} {f['cand']:15.1f} {f['matched']:8.2f} {f['size']:6.1f}")
best = min(kinds, key=lambda g: fig[g]["blind"])
sets = {g: fig[g]["lhs"] + fig[g]["rhs"] for g in kinds}
claims = [
    ("appearance (match score) is the best gamma for localisation", best == "appearance",
     f"best here: {best} ({fig[best]['blind']:.2f} blind m per 100 m)"),
    ("the value metric changes the node sets the localiser matches", max(sets.values()) > 1.1 * min(sets.values()),
     ", ".join(f"{g} {sets[g]:.1f}" for g in kinds) + " nodes a trade"),
]
print()
print(f"{'claim (paper, Fig. 7)':62s} {'measured':9s} numbers")
for claim, ok, numbers in claims:
    print(f"{claim:62s} {'yes' if ok else 'no':9s} {numbers}")
PY
echo
echo "Reports: $out/{inliers,appearance,memory}/report.md"
