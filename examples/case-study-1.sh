#!/usr/bin/env bash
# Case study 1 of the paper (Section VIII, "Sharing expertise"): four robots on BEVINGTON,
# BROAD, ORI and TRINITY, trading (ALL) against single-robot EBN. Runs the fleet, then prints
# what the paper claims next to what this run measured.
#
#   examples/case-study-1.sh [--reduced] [OUT]     (default OUT: case-study-1)
#
# --reduced is the README's main job (about two minutes); without it the full study (M = 5).
# XMAP names the xmap executable (default: xmap on PATH).
. "$(dirname "$0")/case-study-lib.sh"
case_study sharing-expertise case-study-1 -- "$@"
"$xmap" fleet run "$fleet" --out "$out" --force
echo
echo "Case study 1: sharing expertise ($(basename "$fleet"))"
echo "Blind metres per 100 m driven (drop-outs), trading (all) against EBN, by street:"
awk -F, '
NR == 1 { next }
{ blind[$1 "," $2] = $6; loc[$2] += $4; frames[$2] += $3; streets[$1] = 1 }
END {
	printf "%-12s %10s %10s  %s\n", "street", "ebn", "all", "trading beats EBN"
	every = "yes"
	for (s in streets) order[++n] = s
	for (i = 1; i <= n; i++) for (j = i + 1; j <= n; j++) if (order[j] < order[i]) { t = order[i]; order[i] = order[j]; order[j] = t }
	for (i = 1; i <= n; i++) {
		s = order[i]; e = blind[s ",ebn"]; a = blind[s ",all"]
		verdict = (a + 0 < e + 0) ? "yes" : "no"
		if (verdict == "no") every = "no"
		printf "%-12s %10.2f %10.2f  %s\n", s, e, a, verdict
	}
	printf "\n%-44s %-10s %s\n", "claim (paper, Fig. 3)", "measured", "numbers"
	printf "%-44s %-10s %s\n", "trading beats EBN on every street", every, "blind metres per 100 m above"
	le = frames["ebn"] ? 100 * loc["ebn"] / frames["ebn"] : 0
	la = frames["all"] ? 100 * loc["all"] / frames["all"] : 0
	printf "%-44s %-10s %.1f%% against %.1f%% of frames localised\n", "trading localises more of the drive than EBN", (la > le ? "yes" : "no"), la, le
}' "$out/summary.csv"
echo
echo "Report: $out/report.md; plots: $out/plots/; data: $out/drives.csv, $out/dropouts.csv"
