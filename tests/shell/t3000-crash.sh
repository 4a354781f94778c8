#!/usr/bin/env bash
test_description='crash safety: record, merge, pull, push and trade are killed with SIGKILL at
random points; after every kill git fsck --strict and xmap fsck are clean, the branch is the old
state or the new one and nothing between, and a rerun of the command completes (a record whose
patch had landed is refused as a duplicate instead).

XMAP_CRASH_TRIALS sets the number of trials (default 40; the long run takes 1000), and
XMAP_CRASH_SEED the seed of the kill times (default 1).'
. "$(dirname "$0")/test-lib.sh"

trials=${XMAP_CRASH_TRIALS:-40}
RANDOM=${XMAP_CRASH_SEED:-1}
ops="record merge pull push trade"

daemon_stop() {
	test -f "$TRASH/daemon.pid" && kill "$(cat "$TRASH/daemon.pid")" 2>/dev/null
	test -s "$TRASH/seller.ready" && kill "$(json_get "$TRASH/seller.ready" 'j["pid"]')" 2>/dev/null
	return 0
}
trap 'daemon_stop; test_at_exit_' EXIT

# run_op OP DIR [KILL_AFTER]: runs OP in the copy DIR, under timeout -s KILL when given a delay
# in seconds; exits with the command's status (137 when killed).
run_op() {
	ro_kill=${3:+timeout -s KILL $3}
	case $1 in
	record) $ro_kill "$XMAP" -C "$2" record --nodes "$TRASH/foray.jsonl" -m foray ;;
	merge) $ro_kill "$XMAP" -C "$2" merge peer/main ;;
	pull) $ro_kill "$XMAP" -C "$2" pull "$TRASH/peer.xmap" ;;
	push) $ro_kill "$XMAP" -C "$2" push "$(cat "$TRASH/daemon-url")/$(basename "$2").remote" ;;
	trade) $ro_kill "$XMAP" -C "$2" trade --strategy all "$(cat "$TRASH/seller-market")" ;;
	esac
}

# the branch that OP changes: the copy's own, or for push the remote's
changed_repo() { if test "$1" = push; then echo "$2.remote"; else echo "$2"; fi; }

# fresh DIR: a copy of the robot's repository (and for push, of the remote it pushes to).
fresh() {
	rm -rf "$1" "$1.remote" &&
	cp -a robot.xmap "$1" &&
	cp -a remote.xmap "$1.remote"
}

test_expect_success 'setup: a robot, a peer it merges, a remote it pushes to, a seller it trades with' '
	xmap init --agent robot1 robot.xmap >/dev/null &&
	git -C robot.xmap config xmap.lockTimeout 5 &&
	make_nodes 40 a0000000 --edges --agent=robot1 >base.jsonl &&
	xmap -C robot.xmap record --nodes "$TRASH/base.jsonl" -m base >/dev/null &&
	xmap clone -q robot.xmap peer.xmap &&
	make_nodes 200 b0000000 --edges --agent=robot2 >peer.jsonl &&
	xmap -C peer.xmap record --agent robot2 --nodes "$TRASH/peer.jsonl" -m peer >/dev/null &&
	git clone -q --bare robot.xmap remote.xmap &&
	xmap -C robot.xmap remote add peer "$TRASH/peer.xmap" &&
	xmap -C robot.xmap fetch peer >/dev/null &&
	make_nodes 200 c0000000 --edges --agent=robot1 >foray.jsonl &&
	make_nodes 1 d0000000 --agent=robot1 >local.jsonl &&
	xmap -C robot.xmap record --nodes "$TRASH/local.jsonl" -m local >/dev/null &&
	echo "$(start_git_daemon "$TRASH/daemon.pid" remote.xmap)" >daemon-url &&
	xmap clone -q peer.xmap seller.xmap &&
	{ xmap -C "$TRASH/seller.xmap" serve --ready-file "$TRASH/seller.ready" --log "$TRASH/seller.log" \
		--timeout 5000 >"$TRASH/seller.serve" 2>&1 </dev/null 5>&- & } &&
	for i in $(seq 100); do test -s seller.ready && break; sleep 0.1; done &&
	json_get seller.ready "j[\"market\"]" >seller-market
'

test_expect_success 'uninterrupted, each command ends at one state, the same every run; its time is measured' '
	for op in $ops; do
		for k in 1 2; do
			fresh ref-$op-$k &&
			git -C "$(changed_repo $op ref-$op-$k)" rev-parse main >old-$op &&
			start=$(date +%s%N) &&
			run_op $op ref-$op-$k >/dev/null 2>ref-$op-$k.err &&
			end=$(date +%s%N) &&
			git -C "$(changed_repo $op ref-$op-$k)" rev-parse main >new-$op-$k || { cat ref-$op-$k.err; return 1; }
		done &&
		test_cmp new-$op-1 new-$op-2 &&
		mv new-$op-1 new-$op &&
		! test_cmp old-$op new-$op >/dev/null &&
		echo $(((end - start) / 1000)) >usec-$op || return 1
	done &&
	say "# uninterrupted: $(for op in $ops; do printf "%s %s ms  " $op $(($(cat usec-$op) / 1000)); done)"
'

# check_trial OP DIR: the invariants after a kill.
check_trial() {
	ct_repo=$(changed_repo "$1" "$2") &&
	git -C "$2" fsck --strict --no-progress >fsck.out 2>&1 || { echo "git fsck of $2:"; cat fsck.out; return 1; }
	git -C "$ct_repo" fsck --strict --no-progress >fsck.out 2>&1 || { echo "git fsck of $ct_repo:"; cat fsck.out; return 1; }
	xmap -C "$2" fsck >fsck.out 2>&1 || { echo "xmap fsck of $2:"; cat fsck.out; return 1; }
	ct_head=$(git -C "$ct_repo" rev-parse main) &&
	if test "$ct_head" = "$(cat old-$1)"; then
		echo old
	elif test "$ct_head" = "$(cat new-$1)"; then
		echo new
	else
		echo "$2: main is $ct_head, neither the old state nor the new one"
		return 1
	fi
}

test_expect_success "$trials trials: SIGKILL at a random point, then fsck, the branch, and a rerun" '
	: >outcomes &&
	for i in $(seq $trials); do
		op=$(echo $ops | cut -d" " -f$((RANDOM % 5 + 1))) &&
		usec=$(cat usec-$op) &&
		# uniform over 0 to 1.2 times the uninterrupted run, in microseconds
		delay=$(((RANDOM * 32768 + RANDOM) % (usec * 6 / 5 + 1))) &&
		dir=trial-$i &&
		fresh $dir &&
		{ run_op $op $dir $(printf "%d.%06d" $((delay / 1000000)) $((delay % 1000000))) >/dev/null 2>$dir.err
		  rc=$?; } &&
		state=$(check_trial $op $dir) || { echo "trial $i ($op, killed after $delay us):"; echo "$state"; return 1; }
		if test $op = record && test "$state" = new; then
			# the patch landed before the kill: recording it again is refused as a duplicate
			test_must_fail --code=1 run_op $op $dir >/dev/null 2>$dir.rerun &&
			grep -q "already exists" $dir.rerun || { echo "trial $i: record again:"; cat $dir.rerun; return 1; }
		else
			run_op $op $dir >/dev/null 2>$dir.rerun ||
				{ echo "trial $i ($op after $delay us): the rerun failed:"; cat $dir.rerun; return 1; }
		fi
		test "$(check_trial $op $dir)" = new || { echo "trial $i ($op): the rerun did not end at the new state"; return 1; }
		recovered=$(grep -c "^warning: removed" $dir.rerun)
		echo "$op $rc $state $recovered" >>outcomes &&
		rm -rf $dir $dir.remote $dir.err $dir.rerun || return 1
	done &&
	test_line_count = $trials outcomes &&
	awk "{ n++; if (\$2 == 137) { k++; s[\$3]++ } r += \$4 }
	     END { printf \"# %d trials: %d killed (%d at the old state, %d at the new), %d ended before the kill; %d stale lock files recovered\\n\", n, k, s[\"old\"], s[\"new\"], n - k, r }" \
		outcomes >summary &&
	say "$(cat summary)" &&
	awk "{ n[\$1]++ } END { for (op in n) printf \"%s %d  \", op, n[op] }" outcomes >per-op &&
	say "# trials per command: $(cat per-op)" &&
	# the kills must land inside the commands, not all before or after them
	test "$(awk "\$2 == 137 && \$3 == \"old\"" outcomes | wc -l)" -gt 0 &&
	test "$(awk "\$2 != 137" outcomes | wc -l)" -gt 0
'

# test_done removes the trash and the EXIT trap: stop the servers first.
daemon_stop
test_done
