#!/usr/bin/env bash
# Case study 6 of the paper (Section VIII, "Managing a useful shopping list"): four robots on
# MATERIALS buy by product, the CURRENT one, a WINDOW around it, or with what the favourite
# seller RECOMMENDs, one fleet run per shopping list (the first with single-robot EBN beside).
# Prints what the paper claims (Fig. 8) next to what this run measured.
#
#   examples/case-study-6.sh [--reduced] [OUT]     (default OUT: case-study-6)
#
# --reduced: three rounds of 50 frames, one trial (a few minutes); without it the whole street,
# six rounds, M = 5. XMAP names the xmap executable (default: xmap on PATH).
. "$(dirname "$0")/case-study-lib.sh"
case_study shopping case-study-6 -- "$@"
mkdir -p "$out"
for list in current window recommend; do
	arms=$(sed -n 's/^arms: \[\(.*\)\]/\1/p' "$fleet")
	[ "$list" = current ] && arms="ebn, $arms"
	sed -e "s/^shopping: .*/shopping: $list/" -e "s/^arms: .*/arms: [$arms]/" \
		-e "s/^name: \(.*\)/name: \1-$list/" "$fleet" >"$out/$list.yaml"
	"$xmap" fleet run "$out/$list.yaml" --out "$out/$list" --cache "$out/cache" --force
done
echo
echo "Case study 6: shopping lists on MATERIALS ($(basename "$fleet"))"
python3 - "$out" <<'PY'
import csv, os, sys
out = sys.argv[1]
rows = {}  # shopping list (or "ebn") -> summary row
for s in ("current", "window", "recommend"):
    for r in csv.DictReader(open(os.path.join(out, s, "summary.csv"))):
        rows["ebn" if r["arm"] == "ebn" else s] = r
bought = {}
for s in ("current", "window", "recommend"):
    nodes = [float(r["nodes_bought"]) for r in csv.DictReader(open(os.path.join(out, s, "drives.csv"))) if r["arm"] != "ebn"]
    bought[s] = sum(nodes) / len(nodes) if nodes else 0.0
print(f"{'shopping':10s} {'blind m per 100 m':>18s} {'P(X>=10 m)':>11s} {'longest m':>10s} {'localised':>10s} {'nodes bought':>13s}")
for s in ("ebn", "current", "window", "recommend"):
    r = rows[s]
    loc = 100 * float(r["localised"]) / float(r["frames"]) if float(r["frames"]) else 0
    nb = f"{bought[s]:13.1f}" if s in bought else f"{'-':>13s}"
    print(f"{s:10s} {float(r['blind_per_100m']):18.2f} {float(r['p_ge_10m']):11.3f} {float(r['longest']):10.1f} {loc:9.1f}% {nb}")
blind = {s: float(rows[s]["blind_per_100m"]) for s in rows}
longest = {s: float(rows[s]["longest"]) for s in rows}
small = {s: float(rows[s]["p_ge_10m"]) for s in rows}
claims = [
    ("WINDOW beats CURRENT (blind metres per 100 m)", blind["window"] < blind["current"],
     f"{blind['window']:.2f} against {blind['current']:.2f}"),
    ("RECOMMEND beats CURRENT (blind metres per 100 m)", blind["recommend"] < blind["current"],
     f"{blind['recommend']:.2f} against {blind['current']:.2f}"),
    ("RECOMMEND has the shortest tail (longest drop-out)",
     longest["recommend"] < min(longest["current"], longest["window"]),
     f"{longest['recommend']:.1f} m; current {longest['current']:.1f}, window {longest['window']:.1f}"),
    ("every shopping list beats single-robot EBN", all(blind[s] < blind["ebn"] for s in ("current", "window", "recommend")),
     f"EBN {blind['ebn']:.2f}"),
]
print()
print(f"{'claim (paper, Fig. 8)':52s} {'measured':9s} numbers")
for claim, ok, numbers in claims:
    print(f"{claim:52s} {'yes' if ok else 'no':9s} {numbers}")
PY
echo
echo "Reports: $out/{current,window,recommend}/report.md"
