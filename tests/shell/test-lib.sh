# test-lib.sh: the harness of the xmap shell tests, in the style of git's t/test-lib.sh.
#
# A test script sets test_description, sources this file, runs test_expect_success blocks
# and ends with test_done:
#
#   test_description='what this script covers'
#   . "$(dirname "$0")/test-lib.sh"
#   test_expect_success 'a repository can be created' '
#       xmap init repo &&
#       test -d repo/objects
#   '
#   test_done
#
# Every script runs in a fresh trash directory (the working directory of all its tests),
# which is removed at the end when every test passed and kept for inspection otherwise.
# Test bodies are eval'd in the script's own shell (no subshell): a body is a chain of
# commands joined by &&, and its exit status decides the test. Use ( cd DIR && ... ) rather
# than a bare cd, and do all setup inside test bodies.
#
# Environment:
#   XMAP             the xmap binary (set by ctest; default $XMAP_SOURCE_DIR/build/xmap)
#   XMAP_SOURCE_DIR  the source tree (default: two levels above this file)
#   TMPDIR           where the trash directory is made (default /tmp)
# Options (after the script name): -v/--verbose shows the output of every test, -x traces the
# bodies (and implies -v), -i/--immediate stops at the first failure, -h/--help prints the
# script's description.

# --- options -----------------------------------------------------------------------------
verbose=
immediate=
trace=
for arg in "$@"; do
	case $arg in
	-v | --verbose) verbose=t ;;
	-x) trace=t verbose=t ;;
	-i | --immediate) immediate=t ;;
	-h | --help)
		printf '%s\n' "${test_description:-(no description)}"
		exit 0
		;;
	*)
		echo "error: unknown test option '$arg'" >&2
		exit 1
		;;
	esac
done

# --- locations ---------------------------------------------------------------------------
TEST_LIB_DIR=$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd) || exit 1
: "${XMAP_SOURCE_DIR:=$(cd "$TEST_LIB_DIR/../.." && pwd)}"
: "${XMAP:=$XMAP_SOURCE_DIR/build/xmap}"
case $XMAP in
/*) ;;
*) XMAP=$(pwd)/$XMAP ;;
esac
export XMAP XMAP_SOURCE_DIR
if ! test -x "$XMAP"; then
	echo "error: xmap binary '$XMAP' is not executable (set XMAP)" >&2
	echo "0 passed, 1 failed"
	exit 1
fi
TEST_NAME=$(basename "$0" .sh)

# --- pinned environment --------------------------------------------------------------------
TRASH_DIRECTORY=$(mktemp -d "${TMPDIR:-/tmp}/xmap-$TEST_NAME.XXXXXX") || exit 1
TRASH_DIRECTORY=$(cd "$TRASH_DIRECTORY" && pwd -P) || exit 1
TRASH=$TRASH_DIRECTORY
export TRASH_DIRECTORY TRASH
HOME=$TRASH/home
mkdir -p "$HOME" || exit 1
export HOME
TZ=UTC LANG=C LC_ALL=C
export TZ LANG LC_ALL
GIT_AUTHOR_DATE='@1700000000 +0000'
GIT_COMMITTER_DATE='@1700000000 +0000'
export GIT_AUTHOR_DATE GIT_COMMITTER_DATE
GIT_CONFIG_NOSYSTEM=1
export GIT_CONFIG_NOSYSTEM
# git stops looking for a repository above the trash directory.
GIT_CEILING_DIRECTORIES=$(dirname "$TRASH")
export GIT_CEILING_DIRECTORIES
unset XDG_CONFIG_HOME GIT_DIR GIT_WORK_TREE GIT_INDEX_FILE GIT_OBJECT_DIRECTORY \
	GIT_ALTERNATE_OBJECT_DIRECTORIES GIT_CONFIG GIT_CONFIG_GLOBAL GIT_CONFIG_SYSTEM \
	GIT_CONFIG_PARAMETERS GIT_CONFIG_COUNT GIT_NAMESPACE GIT_AUTHOR_NAME GIT_AUTHOR_EMAIL \
	GIT_COMMITTER_NAME GIT_COMMITTER_EMAIL EMAIL GIT_PAGER PAGER GIT_TRACE GIT_EDITOR
cd "$TRASH" || exit 1

# --- the command under test ----------------------------------------------------------------
xmap() { "$XMAP" "$@"; }

# What `xmap init` adds to the format file by default: the fleet's features and the default
# place vocabulary (built beside the binary), by its git blob id.
XMAP_DEFAULT_VOCABULARY=$(dirname "$XMAP")/share/xmap/default.xvoc
if ! test -f "$XMAP_DEFAULT_VOCABULARY"; then
	echo "error: the default vocabulary '$XMAP_DEFAULT_VOCABULARY' is missing (build the default_vocabulary target)" >&2
	exit 1
fi
XMAP_VOCABULARY_OID=$(git hash-object "$XMAP_DEFAULT_VOCABULARY")
format_tail() {
	printf "features orb features=1000 scale=1.2 levels=8 fast=12 edge=19\nvocabulary %s\n" "$XMAP_VOCABULARY_OID"
}

# --- bookkeeping --------------------------------------------------------------------------
test_count=0
test_success=0
test_failure=0
test_failed_names=
test_done_called=
test_out=$TRASH/.test-output

# The report goes to fd 5 (the script's stdout), so that it is seen even when a body exits
# while its own output is redirected.
exec 5>&1
say() { printf '%s\n' "$*" >&5; }

test_print_indented() { # FILE: shows FILE with a "# " prefix, for failure reports
	sed 's/^/#	/' "$1"
}

test_finish_() {
	test_done_called=t
	say "# passed $test_success of $test_count"
	if test "$test_failure" -ne 0; then
		say "# failed $test_failure of $test_count:$test_failed_names"
		say "# trash directory kept: $TRASH"
	fi
	say "1..$test_count"
	say "$test_success passed, $test_failure failed"
	if test "$test_failure" -eq 0; then
		cd / && rm -rf "$TRASH"
		return 0
	fi
	return 1
}

# A body that calls exit (or a script that dies) still reports, and fails.
test_at_exit_() {
	code=$?
	if test -z "$test_done_called"; then
		say "# FATAL: unexpected exit with code $code (test_done not reached)"
		if test -z "$verbose" && test -s "$test_out"; then
			say "#	--- output:"
			test_print_indented "$test_out" >&5
		fi
		test_count=$((test_count + 1))
		test_failure=$((test_failure + 1))
		test_failed_names="$test_failed_names (unexpected exit)"
		test_finish_
		exit 1
	fi
}
trap test_at_exit_ EXIT

# Runs a body in a function of its own, so that a body may "return 1" (from a loop, as git's
# tests do) without leaving test_expect_success.
test_eval_inner_() {
	eval "$1"
}
test_eval_() {
	if test -n "$trace"; then
		set -x
		test_eval_inner_ "$1"
		{ test_eval_rc_=$?; set +x; } 2>/dev/null
		return $test_eval_rc_
	fi
	test_eval_inner_ "$1"
}

# test_expect_success 'DESCRIPTION' 'BODY': runs BODY with eval in this shell; a non-zero
# exit status is a failure.
test_expect_success() {
	if test $# -ne 2; then
		echo "bug in the test script: test_expect_success wants 2 arguments, not $#" >&2
		exit 1
	fi
	test_count=$((test_count + 1))
	if test -n "$verbose"; then
		say "# running $test_count: $1"
		test_eval_ "$2" </dev/null
	else
		test_eval_ "$2" >"$test_out" 2>&1 </dev/null
	fi
	test_rc=$?
	cd "$TRASH" || exit 1 # a test that changed directory by mistake cannot break the next
	if test "$test_rc" -eq 0; then
		test_success=$((test_success + 1))
		say "ok $test_count - $1"
	else
		test_failure=$((test_failure + 1))
		test_failed_names="$test_failed_names $test_count"
		say "not ok $test_count - $1 (exit $test_rc)"
		printf '%s\n' "$2" | sed 's/^/#	/' >&5
		if test -z "$verbose" && test -s "$test_out"; then
			say "#	--- output:"
			test_print_indented "$test_out" >&5
		fi
		if test -n "$immediate"; then
			test_finish_
			exit 1
		fi
	fi
	return 0
}

# test_done: prints the counts; exits 1 when any test failed.
test_done() {
	if test_finish_; then
		trap - EXIT
		exit 0
	fi
	trap - EXIT
	exit 1
}

# --- assertions ----------------------------------------------------------------------------

# test_must_fail [--code=N] CMD...: passes when CMD exits non-zero (exactly N with --code).
# Without --code, death by a signal (exit 130..192) or "command not found" (127) fails.
test_must_fail() {
	want=
	case ${1-} in
	--code=*)
		want=${1#--code=}
		shift
		;;
	esac
	"$@"
	exit_code=$?
	if test -n "$want"; then
		if test "$exit_code" -ne "$want"; then
			echo "test_must_fail: '$*' exited $exit_code, want $want" >&2
			return 1
		fi
		return 0
	fi
	if test "$exit_code" -eq 0; then
		echo "test_must_fail: command succeeded: $*" >&2
		return 1
	elif test "$exit_code" -gt 129 && test "$exit_code" -le 192; then
		echo "test_must_fail: died by signal $((exit_code - 128)): $*" >&2
		return 1
	elif test "$exit_code" -eq 127; then
		echo "test_must_fail: command not found: $*" >&2
		return 1
	fi
	return 0
}

# test_cmp EXPECTED ACTUAL: passes when the files are equal, else shows a unified diff.
test_cmp() {
	diff -u "$@"
}

# test_line_count OP N FILE: e.g. test_line_count = 1 err
test_line_count() {
	if test $# -ne 3; then
		echo "bug in the test script: test_line_count wants 3 arguments" >&2
		return 1
	fi
	lines=$(wc -l <"$3") || return 1
	if ! test "$lines" "$1" "$2"; then
		echo "test_line_count: $3 has $lines lines, want $1 $2:" >&2
		cat "$3" >&2
		return 1
	fi
}

# test_must_be_empty FILE
test_must_be_empty() {
	if test -s "$1"; then
		echo "'$1' is not empty:" >&2
		cat "$1" >&2
		return 1
	fi
}

# test_json_valid [FILE]: the file (or stdin) parses as one JSON document.
test_json_valid() {
	if test $# -eq 1; then
		python3 -c 'import json,sys; json.load(sys.stdin)' <"$1"
	else
		python3 -c 'import json,sys; json.load(sys.stdin)'
	fi
}

# json_get FILE EXPR: prints the Python expression EXPR evaluated with j = the JSON of FILE;
# strings print bare, other values as JSON.
json_get() {
	python3 -c '
import json, sys
j = json.load(open(sys.argv[1]))
v = eval(sys.argv[2])
print(v if isinstance(v, str) else json.dumps(v, sort_keys=True))
' "$1" "$2"
}

# --- map input -------------------------------------------------------------------------------

# uuid I [PREFIX]: a valid, deterministic UUID (version 4 layout) from the counter I and an
# 8-hex-digit PREFIX (default 00000000), e.g. "uuid 3 a0000000" gives
# a0000000-0000-4000-8000-000000000003.
uuid() {
	printf '%s-0000-4000-8000-%012x' "${2:-00000000}" "$1"
}

# descriptor_b64 I: base64 of 4 bytes derived from I, a small ORB-like descriptor.
descriptor_b64() {
	printf "\\$(printf %03o $(($1 % 256)))\\$(printf %03o $((($1 * 7 + 1) % 256)))\\$(printf %03o $((($1 * 13 + 2) % 256)))\\$(printf %03o $((($1 * 31 + 3) % 256)))" | base64
}

# make_nodes N [PREFIX] [--edges] [--start=K] [--agent=NAME]: N JSON lines of nodes with ids
# uuid K..K+N-1 PREFIX (K defaults to 1), each with a time, a product, a quality, one
# 4-byte descriptor with its keypoint and landmark. With --edges every node but the first
# has an odometry edge to the one before it (the first links to uuid K-1 when K > 1).
# With --agent the nodes name their agent, so that the bytes do not depend on who records.
make_nodes() {
	mn_n=$1
	shift
	mn_prefix=00000000
	mn_edges=
	mn_start=1
	mn_agent=
	for mn_arg in "$@"; do
		case $mn_arg in
		--edges) mn_edges=t ;;
		--start=*) mn_start=${mn_arg#--start=} ;;
		--agent=*) mn_agent=${mn_arg#--agent=} ;;
		*) mn_prefix=$mn_arg ;;
		esac
	done
	mn_i=$mn_start
	while test "$mn_i" -lt $((mn_start + mn_n)); do
		printf '{"id":"%s"' "$(uuid "$mn_i" "$mn_prefix")"
		test -n "$mn_agent" && printf ',"agent":"%s"' "$mn_agent"
		printf ',"t":%d.5,"product":"cam-%d","quality":{"score":0.%d}' "$mn_i" $((mn_i % 3)) $((mn_i % 10))
		printf ',"descriptors":{"kind":"orb","bytes":4,"data":"%s"}' "$(descriptor_b64 "$mn_i")"
		printf ',"keypoints":[[%d,%d]],"landmarks":[[%d,0.25,-1]]' "$mn_i" $((mn_i * 2)) "$mn_i"
		if test -n "$mn_edges" && test "$mn_i" -gt 1; then
			printf ',"edges":[{"to":"%s","kind":"odometry","translation":[1,0,0],"rotation":[1,0,0,0]}]' \
				"$(uuid $((mn_i - 1)) "$mn_prefix")"
		fi
		printf '}\n'
		mn_i=$((mn_i + 1))
	done
}

# start_git_daemon PIDFILE REPO: git daemon over $TRASH on a free port of 127.0.0.1, pushes
# enabled, detached (its pid in PIDFILE); waits until REPO (a directory under $TRASH) answers
# and prints the daemon's base URL, git://127.0.0.1:PORT.
start_git_daemon() {
	sgd_port=$(python3 -c "import socket; s=socket.socket(); s.bind((\"127.0.0.1\", 0)); print(s.getsockname()[1])") &&
	git daemon --reuseaddr --base-path="$TRASH" --export-all --enable=receive-pack \
		--listen=127.0.0.1 --port=$sgd_port --pid-file="$1" --detach &&
	for sgd_i in $(seq 50); do
		git ls-remote "git://127.0.0.1:$sgd_port/$2" >/dev/null 2>&1 && break
		sleep 0.1
	done &&
	echo "git://127.0.0.1:$sgd_port"
}

# --- repository helpers ---------------------------------------------------------------------

# objects_list REPO: every file under REPO/objects, sorted (to show that nothing was written).
objects_list() {
	(cd "$1/objects" && find . -type f | LC_ALL=C sort)
}

# repo_snapshot REPO FILE: what a failed command must not change: HEAD, the state, the stats
# and the object files.
repo_snapshot() {
	{
		echo "HEAD $(git -C "$1" rev-parse HEAD)" &&
			echo "state $(xmap -C "$1" state)" &&
			xmap -C "$1" stats &&
			objects_list "$1"
	} >"$2"
}

# test_repo_unchanged REPO BEFORE: REPO still matches the snapshot BEFORE.
test_repo_unchanged() {
	repo_snapshot "$1" "$2.after" &&
		test_cmp "$2" "$2.after"
}

# git_commit_tree REPO ARGS...: git commit-tree in REPO with a fixed identity (the
# environment has none).
git_commit_tree() {
	gct_repo=$1
	shift
	git -C "$gct_repo" -c user.name='C O Mitter' -c user.email=committer@example.com commit-tree "$@"
}
