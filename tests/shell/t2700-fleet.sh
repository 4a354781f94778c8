#!/usr/bin/env bash
test_description='xmap fleet run: robots as separate processes with their own repositories and
servers, synchronised by the board; the same seed gives the same results for any --jobs and
any latency; bad fleet files are refused before anything is written'
. "$(dirname "$0")/test-lib.sh"

cat >fleet.yaml <<'YAML'
name: t2700
streets: [ST-ANNES, BEVINGTON]
robots: 3
rounds: 2
logs: {frames: 12, spacing: 2.0}
arms: [ebn, all, bandit-explore-exploit, central]
trials: 1
seed: 5
YAML

test_expect_success 'a small fleet runs every arm and writes its results' '
	xmap fleet run fleet.yaml --out one --jobs 2 --cache cache >out 2>err &&
	grep "fleet .t2700.: 24 drives written to one" out &&
	test_line_count = 25 one/drives.csv &&
	head -1 one/drives.csv | grep "^trial,arm,round,robot,street,log,condition,frames,localised" &&
	for arm in ebn all bandit-explore-exploit central; do
		test "$(grep -c ",$arm," one/drives.csv)" = 6 || return 1
	done &&
	test -s one/dropouts.csv && test -s one/timings.csv && test -s one/wire.csv &&
	test -s one/report.md && test -s one/summary.csv &&
	test -s one/plots/dropouts-ST-ANNES.png && test -s one/plots/map-size.png &&
	grep "12 logs\|logs (" err
'

test_expect_success 'trading robots bought from each other over git and the market protocol' '
	awk -F, "\$2 == \"all\" && \$17 > 0 { n++ } END { exit !(n >= 3) }" one/drives.csv &&
	awk -F, "\$2 == \"ebn\" && \$17 != 0 { exit 1 }" one/drives.csv &&
	awk -F, "\$2 == \"all\" && \$17 > 0 && (\$26 == 0 || \$27 == 0) { exit 1 }" one/drives.csv &&
	awk -F, "\$2 == \"all\" && \$21 > 0 && \$22 > 0 && \$23 > 0 { n++ } END { exit !n }" one/drives.csv &&
	awk -F, "NR > 1 && \$2 == \"all\" && \$5 > 0 { n++ } END { exit !(n >= 3) }" one/wire.csv &&
	git -C one/runs/trial-0/all/robot1.xmap log --format=%s | grep "^Merge\|^Foray" &&
	git -C one/runs/trial-0/all/robot1.xmap fsck --strict &&
	(cd one/runs/trial-0/all/robot1.xmap && xmap fsck >/dev/null)
'

test_expect_success 'CENTRAL robots push to and pull from one git daemon, and end where it is' '
	test_line_count = 2 one/central.csv &&
	awk -F, "NR == 2 && \$3 == 3 && \$4 == 2 && \$6 > 0 && \$7 > 0 { ok = 1 } END { exit !ok }" one/central.csv &&
	d=one/runs/trial-0/central &&
	git -C $d/central.xmap fsck --strict &&
	test -x $d/central.xmap/hooks/pre-receive &&
	for r in robot1 robot2 robot3; do
		test "$(git -C $d/$r.xmap rev-parse HEAD)" = "$(git -C $d/central.xmap rev-parse HEAD)" || return 1
	done &&
	git -C $d/central.xmap log --format=%s | grep "^Merge" &&
	awk -F, "\$2 == \"central\" && \$3 == 1 && \$18 == 0 { exit 1 }" one/drives.csv &&
	test -z "$(ls $d/*.shop.git 2>/dev/null)"
'

test_expect_success 'the same seed gives byte-identical results with --jobs 1 and 100 ms of latency' '
	xmap fleet run fleet.yaml --out two --jobs 1 --latency 100 --cache cache >/dev/null 2>&1 &&
	test_cmp one/drives.csv two/drives.csv &&
	test_cmp one/dropouts.csv two/dropouts.csv &&
	test_cmp one/summary.csv two/summary.csv
'

test_expect_success 'robots on hosts of their own (network namespaces) give the same results' '
	sed "s/^seed: 5/seed: 5\nnetns: true/" fleet.yaml >netns.yaml &&
	grep "^netns: true" netns.yaml &&
	{ xmap fleet run netns.yaml --out four --jobs 2 --cache cache >/dev/null 2>err || { cat err; false; }; } &&
	# All but the market bytes, which carry the addresses (HTTP Host, the git URL in hello):
	# 10.213.0.3 is a byte longer than 127.0.0.1.
	cut -d, -f1-23,26- one/drives.csv >one.cut && cut -d, -f1-23,26- four/drives.csv >four.cut &&
	head -1 one.cut | grep ",candidates,git_pack_bytes," &&
	test_cmp one.cut four.cut &&
	test_cmp one/dropouts.csv four/dropouts.csv &&
	grep "\"10\.213\.0\.[0-9]*:[0-9]*\"" four/runs/trial-0/all/robot1.trade-0.json &&
	! ip link show | grep " xmb[0-9]*:\| xh[0-9]*-[0-9]*@"
'

test_expect_success 'another seed plans another experiment' '
	xmap fleet run fleet.yaml --out three --seed 6 --trials 1 --cache cache >/dev/null 2>&1 &&
	! cmp -s one/drives.csv three/drives.csv
'

test_expect_success 'an earlier run is not overwritten without --force' '
	test_must_fail --code=1 xmap fleet run fleet.yaml --out one 2>err &&
	grep "exists and is not empty" err
'

bad_fleet() { # NAME TEXT WANT: the file is refused naming WANT, and nothing is written
	printf "%s\n" "$2" >"$1.yaml" &&
	test_must_fail --code=1 xmap fleet run "$1.yaml" --out "out-$1" 2>err &&
	grep -- "$3" err &&
	! test -e "out-$1"
}

test_expect_success 'bad fleet files are refused with the line and key, writing nothing' '
	bad_fleet typo "streets: [ST-ANNES]
robots: 2
round: 3" "typo.yaml: line 3: unknown key .round." &&
	bad_fleet street "streets: [NOWHERE]
robots: 2" "no street .NOWHERE." &&
	bad_fleet one-robot "streets: [ST-ANNES]
robots: 1" "robots. must be in" &&
	bad_fleet arm "streets: [ST-ANNES]
robots: 2
arms: [ebn, everyone]" "everyone" &&
	bad_fleet condition "streets: [ST-ANNES]
robots: 2
logs: {conditions: [day, snow]}" "snow" &&
	bad_fleet syntax "streets: [ST-ANNES
robots: 2" "syntax.yaml: line" &&
	test_must_fail --code=1 xmap fleet run missing.yaml --out out-missing 2>err &&
	grep "missing.yaml" err && ! test -e out-missing
'

test_done
