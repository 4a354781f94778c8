#!/usr/bin/env bash
test_description='two or more writers on one repository: each waits for the writer lock
(xmap.lockTimeout) or fails with a clear message and changes nothing; many concurrent record and
pull processes lose no acknowledged patch; lock files of a killed writer are recovered, those of
anybody else are not touched'
. "$(dirname "$0")/test-lib.sh"

writers=8
records=6
pullers=2
pulls=4

test_expect_success 'setup: one repository, and a peer of its own for every puller' '
	xmap init --agent robot1 a.xmap >/dev/null &&
	for p in $(seq $pullers); do
		xmap clone -q a.xmap p$p.xmap || return 1
	done
'

test_expect_success "$writers recorders ($records patches each) and $pullers pullers ($pulls pulls each) at once" '
	for w in $(seq $writers); do
		for k in $(seq $records); do
			make_nodes 3 "$(printf %08x $((w * 100 + k)))" --agent=robot1 >n-$w-$k.jsonl || return 1
		done
	done &&
	for w in $(seq $writers); do
		{
			for k in $(seq $records); do
				if xmap -C a.xmap record --json --nodes "$TRASH/n-$w-$k.jsonl" -m "w$w k$k" >r-$w-$k.json 2>r-$w-$k.err; then
					json_get r-$w-$k.json "j[\"commit\"]" >>acked-$w
				else
					echo "w$w k$k: $(cat r-$w-$k.err)" >>failed
				fi
			done
		} </dev/null 5>&- &
	done &&
	for p in $(seq $pullers); do
		{
			for k in $(seq $pulls); do
				make_nodes 2 "$(printf %08x $((p * 1000 + k)))" --agent=peer$p >pn-$p-$k.jsonl &&
				xmap -C p$p.xmap record --agent peer$p --nodes "$TRASH/pn-$p-$k.jsonl" >/dev/null &&
				git -C p$p.xmap rev-parse main >pulled-$p-$k &&
				if xmap -C a.xmap pull -q "$TRASH/p$p.xmap" 2>pull-$p-$k.err; then
					cat pulled-$p-$k >>acked-pull-$p
				else
					echo "p$p k$k: $(cat pull-$p-$k.err)" >>failed
				fi
			done
		} </dev/null 5>&- &
	done &&
	wait &&
	! test -s failed &&
	cat acked-* >acked &&
	test_line_count = $((writers * records + pullers * pulls)) acked
'

test_expect_success 'every acknowledged patch is in the final history, and the map holds all of them' '
	lost=0 &&
	while read c; do
		git -C a.xmap merge-base --is-ancestor $c main || { echo "lost: $c"; lost=$((lost + 1)); }
	done <acked &&
	say "# $(wc -l <acked) acknowledged patches from $((writers + pullers)) concurrent writers, $lost lost" &&
	test $lost = 0 &&
	xmap -C a.xmap stats --json >stats &&
	test "$(json_get stats "j[\"nodes\"]")" = $((writers * records * 3 + pullers * pulls * 2)) &&
	git -C a.xmap fsck --strict --no-progress &&
	xmap -C a.xmap fsck >/dev/null
'

test_expect_success 'a writer that cannot get the lock in time fails, says who holds it, and changes nothing' '
	repo_snapshot a.xmap before &&
	make_nodes 1 e0000000 --agent=robot1 >late.jsonl &&
	git -C a.xmap config xmap.lockTimeout 0.3 &&
	{ flock a.xmap/xmap-writer sleep 3 </dev/null 5>&- & } &&
	sleep 0.3 &&
	test_must_fail --code=1 xmap -C a.xmap record --nodes "$TRASH/late.jsonl" 2>err &&
	grep "^error: another xmap process" err &&
	grep "gave up after 300 ms" err &&
	test_repo_unchanged a.xmap before &&
	git -C a.xmap config xmap.lockTimeout 10 &&
	xmap -C a.xmap record --nodes "$TRASH/late.jsonl" >/dev/null 2>err &&
	wait &&
	xmap -C a.xmap show --json HEAD >/dev/null
'

# hold_lock REPO SECONDS: holds REPO's writer lock in the background, returning once it is held.
hold_lock() {
	{ flock "$1/xmap-writer" sleep "$2" </dev/null 5>&- & } &&
	while flock -n "$1/xmap-writer" true; do sleep 0.05; done
}

test_expect_success 'xmap remote add and remove wait for the writer lock too' '
	git -C a.xmap config xmap.lockTimeout 0.3 &&
	hold_lock a.xmap 4 &&
	test_must_fail --code=1 xmap -C a.xmap remote add late "$TRASH/a.xmap" 2>err &&
	grep "^error: another xmap process" err &&
	test_must_fail git -C a.xmap config remote.late.url &&
	git -C a.xmap config xmap.lockTimeout 10 &&
	xmap -C a.xmap remote add late "$TRASH/a.xmap" &&
	wait &&
	test "$(git -C a.xmap config remote.late.url)" = "$TRASH/a.xmap" &&
	git -C a.xmap config xmap.lockTimeout 0.3 &&
	hold_lock a.xmap 4 &&
	test_must_fail --code=1 xmap -C a.xmap remote remove late 2>err &&
	grep "^error: another xmap process" err &&
	git -C a.xmap config remote.late.url &&
	git -C a.xmap config xmap.lockTimeout 10 &&
	xmap -C a.xmap remote remove late &&
	wait &&
	test_must_fail git -C a.xmap config remote.late.url &&
	git -C a.xmap config --unset xmap.lockTimeout
'

test_expect_success 'a bad xmap.lockTimeout is refused before anything is written' '
	repo_snapshot a.xmap before &&
	git -C a.xmap config xmap.lockTimeout soon &&
	make_nodes 1 e1000000 --agent=robot1 >bad.jsonl &&
	test_must_fail --code=1 xmap -C a.xmap record --nodes "$TRASH/bad.jsonl" 2>err &&
	grep "xmap.lockTimeout must be seconds" err &&
	test_repo_unchanged a.xmap before &&
	git -C a.xmap config --unset xmap.lockTimeout
'

test_expect_success 'the lock files of a writer killed mid-update are removed, with a warning' '
	printf "pid 999999\nupdating %s\nrefs/heads/main.lock\nlogs/refs/heads/main.lock\n" "$(date +%s%N)" \
		>a.xmap/xmap-writer &&
	echo junk >a.xmap/refs/heads/main.lock &&
	make_nodes 1 e2000000 --agent=robot1 >after-crash.jsonl &&
	xmap -C a.xmap record --nodes "$TRASH/after-crash.jsonl" >/dev/null 2>err &&
	grep "^warning: removed .*refs/heads/main.lock., left behind by an xmap process killed while it wrote" err &&
	test_line_count = 1 err &&
	! test -e a.xmap/refs/heads/main.lock &&
	! test -s a.xmap/xmap-writer &&
	git -C a.xmap fsck --strict --no-progress
'

# The refs and the state: a write refused at the ref update leaves its pack behind, unreachable,
# as git leaves objects (git gc prunes them).
refs_snapshot() {
	{ git -C "$1" for-each-ref --format="%(refname) %(objectname)" && xmap -C "$1" state; } >"$2"
}

test_expect_success 'a lock file nobody journalled (a live git, or older than the journal) is left alone' '
	refs_snapshot a.xmap before &&
	printf "pid 999999\nupdating %s\nrefs/heads/main.lock\n" "$(date +%s%N)" >a.xmap/xmap-writer &&
	echo live >a.xmap/refs/heads/main.lock &&
	touch -d "1 hour ago" a.xmap/refs/heads/main.lock &&
	make_nodes 1 e3000000 --agent=robot1 >blocked.jsonl &&
	test_must_fail --code=1 xmap -C a.xmap record --nodes "$TRASH/blocked.jsonl" 2>err &&
	grep "locked by another process; nothing was changed" err &&
	test "$(cat a.xmap/refs/heads/main.lock)" = live &&
	rm a.xmap/refs/heads/main.lock &&
	refs_snapshot a.xmap after &&
	test_cmp before after
'

test_done
