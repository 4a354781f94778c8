#!/usr/bin/env bash
test_description='I/O faults: a disk that fills at any byte of a record, merge or pull, and fsync
that fails, give a clear error and a non-zero exit, and leave the branches and the state as they
were, with no torn file; once there is space again the command completes. The faults come from
an LD_PRELOAD shim (tests/support/faultinject.c) that acts on files in the repository only.'
. "$(dirname "$0")/test-lib.sh"

if ! test -f "$XMAP_FAULTINJECT"; then
	echo "error: the fault shim '$XMAP_FAULTINJECT' is missing (build the xmap_faultinject target)" >&2
	exit 1
fi
# Under AddressSanitizer the shim comes before the sanitizer's runtime in the preload list.
export ASAN_OPTIONS="${ASAN_OPTIONS:+$ASAN_OPTIONS:}verify_asan_link_order=0"

ops="record merge pull"

# run_op OP DIR: the command under test, in DIR.
run_op() {
	case $1 in
	record) "$XMAP" -C "$2" record --nodes "$TRASH/foray.jsonl" -m foray ;;
	merge) "$XMAP" -C "$2" merge peer/main ;;
	pull) "$XMAP" -C "$2" pull -q "$TRASH/peer.xmap" ;;
	esac
}

# faulty DIR VAR=VALUE... -- OP: runs OP in DIR with the shim acting on DIR.
faulty() (
	f_dir=$1
	shift
	while test "$1" != --; do export "$1"; shift; done
	shift
	export LD_PRELOAD="$XMAP_FAULTINJECT" XMAP_FAULT_DIR="$TRASH/$f_dir"
	run_op "$1" "$f_dir"
)

# What a failed command must leave: every ref, the state, and no torn file (a temporary pack, a
# pack without its index, a lock file).
refs_snapshot() {
	{ git -C "$1" for-each-ref --format="%(refname) %(objectname)" && xmap -C "$1" state; } >"$2"
}
no_debris() {
	nd=$(cd "$1" && { find . -name "tmp_*" -o -name "*.lock"; for p in objects/pack/*.pack; do
		test -e "$p" && ! test -e "${p%.pack}.idx" && echo "$p"; done; })
	test -z "$nd" || { echo "$1 holds debris: $nd"; return 1; }
}

test_expect_success 'setup: a robot with a fetched peer; the shim counts what each command writes' '
	xmap init --agent robot1 robot.xmap >/dev/null &&
	make_nodes 40 a0000000 --edges --agent=robot1 >base.jsonl &&
	xmap -C robot.xmap record --nodes "$TRASH/base.jsonl" -m base >/dev/null &&
	xmap clone -q robot.xmap peer.xmap &&
	make_nodes 200 b0000000 --edges --agent=robot2 >peer.jsonl &&
	xmap -C peer.xmap record --agent robot2 --nodes "$TRASH/peer.jsonl" -m peer >/dev/null &&
	xmap -C robot.xmap remote add peer "$TRASH/peer.xmap" &&
	xmap -C robot.xmap fetch peer >/dev/null &&
	make_nodes 1 d0000000 --agent=robot1 >local.jsonl &&
	xmap -C robot.xmap record --nodes "$TRASH/local.jsonl" -m local >/dev/null &&
	make_nodes 200 c0000000 --edges --agent=robot1 >foray.jsonl &&
	for op in $ops; do
		rm -rf count-$op.xmap && cp -a robot.xmap count-$op.xmap &&
		faulty count-$op.xmap XMAP_FAULT_COUNT="$TRASH/bytes-$op" -- $op >/dev/null &&
		git -C count-$op.xmap rev-parse main >new-$op &&
		test "$(cat bytes-$op)" -gt 1000 || return 1
	done &&
	say "# bytes written: $(for op in $ops; do printf "%s %s  " $op $(cat bytes-$op); done)"
'

# The bytes a command writes vary by a few from run to run (the writer lock holds a pid), so the
# last points stop 10 bytes short of the count.
test_expect_success 'the disk fills at 24 points of each command: refused, unchanged, then completed' '
	: >outcomes &&
	for op in $ops; do
		total=$(cat bytes-$op) &&
		for k in $(seq 0 23); do
			# spread over the writes, and the last few bytes, where the refs are
			if test $k -lt 20; then n=$((total * k / 20)); else n=$((total - 10 - (k - 20) * 40)); fi
			rm -rf full.xmap && cp -a robot.xmap full.xmap &&
			refs_snapshot full.xmap before &&
			test_must_fail --code=128 faulty full.xmap XMAP_FAULT_SPACE=$n -- $op >out 2>err &&
			grep -q "No space left on device" err || { echo "$op with $n bytes of space:"; cat err; return 1; }
			refs_snapshot full.xmap after &&
			test_cmp before after &&
			no_debris full.xmap &&
			git -C full.xmap fsck --strict --no-progress &&
			xmap -C full.xmap fsck >/dev/null &&
			run_op $op full.xmap >/dev/null 2>err &&
			test "$(git -C full.xmap rev-parse main)" = "$(cat new-$op)" &&
			echo "$op $n refused" >>outcomes || return 1
		done || return 1
	done &&
	say "# full disk: $(wc -l <outcomes) points, each refused with the repository unchanged, then completed"
'

test_expect_success 'fsync that fails with EIO: refused, unchanged, no debris' '
	for op in $ops; do
		rm -rf eio.xmap && cp -a robot.xmap eio.xmap &&
		refs_snapshot eio.xmap before &&
		test_must_fail --code=128 faulty eio.xmap XMAP_FAULT_FSYNC=EIO -- $op 2>err &&
		grep "Input/output error" err &&
		refs_snapshot eio.xmap after &&
		test_cmp before after &&
		no_debris eio.xmap &&
		git -C eio.xmap fsck --strict --no-progress || return 1
	done
'

test_done
