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

# Hosts for the next tests: one network namespace each, held by a sleep and joined to one bridge
# by a veth pair, made here and not by xmap. The coordinator knows only their addresses and a
# launch command, on-host, which runs a command on a robot's host as `ssh HOST COMMAND` would.
make_hosts() {
	ip link add xtb$$ type bridge && ip addr add 10.214.0.1/16 dev xtb$$ && ip link set xtb$$ up &&
	for i in 1 2 3; do
		unshare --net sleep infinity &
		echo $! >robot$i.pid &&
		pid=$! &&
		for t in $(seq 200); do
			test "$(readlink /proc/$pid/ns/net)" != "$(readlink /proc/self/ns/net)" && break
			sleep 0.01
		done &&
		ip link add xth$$-$i type veth peer name xtr$$-$i &&
		ip link set xtr$$-$i netns $pid &&
		ip link set xth$$-$i master xtb$$ && ip link set xth$$-$i up &&
		nsenter --net=/proc/$pid/ns/net ip addr add 10.214.0.$((i + 1))/16 dev xtr$$-$i &&
		nsenter --net=/proc/$pid/ns/net ip link set xtr$$-$i up &&
		nsenter --net=/proc/$pid/ns/net ip link set lo up || return 1
	done
}
remove_hosts() {
	for i in 1 2 3; do test -s robot$i.pid && kill $(cat robot$i.pid) 2>/dev/null; done
	ip link del xtb$$ 2>/dev/null
	rm -f robot?.pid
	true
}
cat >on-host <<SH
#!/bin/sh
# on-host ROBOT COMMAND...: COMMAND in ROBOT's namespace. Before robot1's real start, a robot of
# another run (trial-7/ebn) tries to join the board, and must be refused.
robot=\$1
shift
echo "\$robot \$*" >>"$PWD/launched"
ns=--net=/proc/\$(cat "$PWD/\$robot.pid")/ns/net
if [ "\$robot" = robot1 ] && ! [ -e "$PWD/stale.out" ]; then
	stale=\$(printf "%s\\n" "\$@" | sed "s,^trial-[0-9]*/.*,trial-7/ebn,")
	nsenter \$ns -- \$stale >"$PWD/stale.out" 2>&1
	echo "exit \$?" >>"$PWD/stale.out"
fi
exec nsenter \$ns -- "\$@"
SH
chmod +x on-host
{ cat fleet.yaml && cat <<YAML; } >hosts.yaml
hosts:
  board: 10.214.0.1
  launch: [$PWD/on-host, "{robot}"]
  robots: {robot1: 10.214.0.2, robot2: 10.214.0.3, robot3: 10.214.0.4}
YAML

test_expect_success 'robots on hosts reached by a launch command give the netns results, byte for byte' '
	make_hosts &&
	{ xmap fleet run hosts.yaml --out five --jobs 2 --cache cache >/dev/null 2>err || { cat err; remove_hosts; false; }; } &&
	remove_hosts &&
	# The addresses are as long as those of the netns run (10.213.0.x), so even the market bytes agree.
	test_cmp four/drives.csv five/drives.csv &&
	test_cmp four/dropouts.csv five/dropouts.csv &&
	grep "\"10\.214\.0\.[0-9]*:[0-9]*\"" five/runs/trial-0/all/robot1.trade-0.json &&
	# Each robot of each of the four runs was started by the launch command, on its host.
	test_line_count = 12 launched &&
	grep "^robot2 $(dirname "$XMAP")/xmap-vision fleet robot --board 10\.214\.0\.1:[0-9]* --name robot2 --run trial-0/central$" launched &&
	grep "the board is running .trial-0/ebn., not .trial-7/ebn." stale.out &&
	grep "^exit 1$" stale.out
'

test_expect_success 'a robot whose launch command fails stops the run, naming it' '
	sed "s,launch: .*,launch: [false],; s,board: .*,board: 127.0.0.1," hosts.yaml >nohost.yaml &&
	test_must_fail --code=128 xmap fleet run nohost.yaml --out six --cache cache 2>err &&
	grep "trial 0, arm ebn: robot[1-3] exited 1" err &&
	sed "s,launch: .*,launch: [no-such-launcher]," hosts.yaml >nolauncher.yaml &&
	test_must_fail --code=1 xmap fleet run nolauncher.yaml --out seven 2>err &&
	grep "hosts.launch: .no-such-launcher. is not installed" err &&
	! test -e seven &&
	# Without make_hosts, 10.214.0.1 is no address of this machine.
	test_must_fail --code=1 xmap fleet run hosts.yaml --out seven 2>err &&
	grep "hosts.board: the board cannot listen on 10.214.0.1" err &&
	! test -e seven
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
