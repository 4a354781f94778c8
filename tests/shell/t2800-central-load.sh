#!/usr/bin/env bash
test_description='CENTRAL under load: twelve robots record and trade at once against one bare
repository behind git daemon, with the pre-receive hook; pushes are compare-and-swap on the
branch and retried, so no acknowledged patch is lost and every robot ends at the same state'
. "$(dirname "$0")/test-lib.sh"

robots=12
rounds=3

test_expect_success 'setup: a central repository with the hook behind git daemon, twelve clones' '
	xmap init central.xmap >/dev/null &&
	xmap -C central.xmap hooks install >/dev/null &&
	echo "$(start_git_daemon "$TRASH/daemon.pid" central.xmap)/central.xmap" >url &&
	for r in $(seq $robots); do
		xmap clone -q "$(cat url)" r$r.xmap &&
		git -C r$r.xmap config xmap.agent robot$r || return 1
	done
'

test_expect_success 'twelve robots record and trade at once, three rounds: pushes race and are retried' '
	for k in $(seq $rounds); do
		for r in $(seq $robots); do
			make_nodes 2 "$(printf %08x $((k * 100 + r)))" --start=$(((k * robots + r) * 2)) --agent=robot$r \
				>n-$k-$r.jsonl &&
			xmap -C r$r.xmap record --nodes "$TRASH/n-$k-$r.jsonl" -m "robot$r round $k" >rec-$k-$r ||
				return 1
			# The patch is acknowledged: its commit is what must reach the server.
			git -C r$r.xmap rev-parse HEAD >>acknowledged
		done &&
		for r in $(seq $robots); do
			{ xmap -C r$r.xmap trade --strategy central origin --json >t-$k-$r.json 2>t-$k-$r.err
			  echo $? >rc-$k-$r; } </dev/null 5>&- &
		done &&
		wait &&
		for r in $(seq $robots); do
			test "$(cat rc-$k-$r)" = 0 || { cat t-$k-$r.err; return 1; }
		done || return 1
	done &&
	cat t-*.json | python3 -c "
import json, sys
retries = [json.loads(l)[\"retries\"] for l in sys.stdin if l.strip()]
assert len(retries) == $((robots * rounds)), len(retries)
print(sum(retries))" >retries &&
	say "# $(cat retries) pushes retried after losing a race" &&
	test "$(cat retries)" -gt 0
'

test_expect_success 'no acknowledged patch is lost, and one more trade each puts every robot on one state' '
	test_line_count = $((robots * rounds)) acknowledged &&
	while read c; do
		git -C central.xmap merge-base --is-ancestor $c main || { echo "lost: $c"; return 1; }
	done <acknowledged &&
	for r in $(seq $robots); do
		xmap -C r$r.xmap trade --strategy central origin >/dev/null || return 1
	done &&
	main=$(git -C central.xmap rev-parse main) &&
	for r in $(seq $robots); do
		test "$(git -C r$r.xmap rev-parse main)" = "$main" || return 1
	done &&
	xmap -C central.xmap stats --json >stats &&
	test "$(json_get stats "j[\"nodes\"] + j[\"tombstones\"]")" = $((robots * rounds * 2)) &&
	git -C central.xmap fsck --strict --no-progress &&
	xmap -C central.xmap fsck >/dev/null
'

test_expect_success 'the merges name the remote, not its URL' '
	git -C central.xmap log --merges --format=%s main >subjects &&
	test -s subjects &&
	! grep "git://" subjects &&
	grep "^Merge origin/main$" subjects
'

kill "$(cat "$TRASH/daemon.pid")" 2>/dev/null
test_done
