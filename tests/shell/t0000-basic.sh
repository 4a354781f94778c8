#!/usr/bin/env bash
test_description='the test harness itself: test_expect_success, test_must_fail, test_cmp,
test_done, the trash directory, the pinned environment and the input helpers'
. "$(dirname "$0")/test-lib.sh"

test_expect_success 'a body that succeeds passes' '
	true
'

test_expect_success 'an && chain runs every command' '
	chain=1 &&
	chain=$((chain + 1)) &&
	test "$chain" = 2
'

test_expect_success 'bodies run in this shell, not in a subshell' '
	set_by_earlier_body=yes
'

test_expect_success '...so a later body sees what an earlier one set' '
	test "$set_by_earlier_body" = yes
'

test_expect_success 'the tests run in the trash directory' '
	test "$(pwd -P)" = "$TRASH" &&
	case $TRASH in
	"${TMPDIR:-/tmp}"/*) ;;
	*) false ;;
	esac
'

test_expect_success 'the environment is pinned' '
	test "$HOME" = "$TRASH/home" &&
	test -d "$HOME" &&
	test "$TZ" = UTC &&
	test "$LANG" = C &&
	test "$LC_ALL" = C &&
	test "$GIT_AUTHOR_DATE" = "@1700000000 +0000" &&
	test "$GIT_COMMITTER_DATE" = "@1700000000 +0000" &&
	test "$GIT_CONFIG_NOSYSTEM" = 1 &&
	test -z "${XDG_CONFIG_HOME+set}" &&
	test -z "${GIT_AUTHOR_NAME+set}" &&
	test -z "${GIT_COMMITTER_EMAIL+set}" &&
	test -x "$XMAP" &&
	test -d "$XMAP_SOURCE_DIR/doc"
'

test_expect_success 'xmap runs $XMAP' '
	xmap --version >out &&
	grep "^xmap " out
'

test_expect_success 'test_must_fail passes when the command fails' '
	test_must_fail false &&
	test_must_fail sh -c "exit 1" &&
	test_must_fail sh -c "exit 128" &&
	test_must_fail sh -c "exit 129"
'

test_expect_success 'test_must_fail fails when the command succeeds' '
	! test_must_fail true 2>err &&
	grep "command succeeded" err
'

test_expect_success 'test_must_fail fails when the command dies by a signal' '
	! test_must_fail sh -c "kill -SEGV \$\$" 2>err &&
	grep "signal" err &&
	! test_must_fail sh -c "exit 134" 2>err
'

test_expect_success 'test_must_fail fails when the command does not exist' '
	! test_must_fail no-such-command-xmap-test 2>err
'

test_expect_success 'test_must_fail --code=N requires exactly N' '
	test_must_fail --code=1 sh -c "exit 1" &&
	test_must_fail --code=128 sh -c "exit 128" &&
	! test_must_fail --code=128 sh -c "exit 1" 2>err &&
	grep "exited 1, want 128" err &&
	! test_must_fail --code=1 true 2>err &&
	test_must_fail --code=139 sh -c "kill -SEGV \$\$"
'

test_expect_success 'test_cmp passes on equal files and fails on different ones' '
	printf "a\nb\n" >one &&
	printf "a\nb\n" >two &&
	printf "a\nc\n" >three &&
	test_cmp one two &&
	! test_cmp one three >diff &&
	grep "^-b" diff &&
	grep "^+c" diff
'

test_expect_success 'test_line_count and test_must_be_empty' '
	printf "x\ny\n" >two-lines &&
	test_line_count = 2 two-lines &&
	! test_line_count = 1 two-lines 2>/dev/null &&
	: >empty &&
	test_must_be_empty empty &&
	! test_must_be_empty two-lines 2>/dev/null
'

test_expect_success 'uuid builds valid, distinct ids from a counter' '
	test "$(uuid 1)" = 00000000-0000-4000-8000-000000000001 &&
	test "$(uuid 255 a0000000)" = a0000000-0000-4000-8000-0000000000ff &&
	test "$(uuid 1)" != "$(uuid 1 b0000000)"
'

test_expect_success 'make_nodes writes deterministic JSON lines' '
	make_nodes 3 --edges >a.jsonl &&
	make_nodes 3 --edges >b.jsonl &&
	test_cmp a.jsonl b.jsonl &&
	test_line_count = 3 a.jsonl &&
	python3 -c "
import json, sys
lines = [json.loads(l) for l in open(\"a.jsonl\")]
assert [l[\"id\"] for l in lines] == [\"$(uuid 1)\", \"$(uuid 2)\", \"$(uuid 3)\"]
assert \"edges\" not in lines[0]
assert lines[2][\"edges\"][0][\"to\"] == \"$(uuid 2)\"
assert all(l[\"descriptors\"][\"bytes\"] == 4 for l in lines)
" &&
	make_nodes 2 c0000000 --start=5 --agent=r1 >c.jsonl &&
	grep -c "\"id\":\"c0000000-0000-4000-8000-00000000000[56]\",\"agent\":\"r1\"" c.jsonl >count &&
	echo 2 >expect &&
	test_cmp expect count
'

test_expect_success 'make_nodes output is accepted by xmap record' '
	xmap init nodes.xmap &&
	make_nodes 4 --edges >n.jsonl &&
	xmap -C nodes.xmap record --nodes "$TRASH/n.jsonl" &&
	xmap -C nodes.xmap stats >stats &&
	grep "^nodes 4$" stats &&
	grep "^edges 3$" stats
'

# A nested script run through the library: its report and exit status.
write_child() { # NAME BODY...
	{
		echo "test_description=child"
		echo ". \"$TEST_LIB_DIR/test-lib.sh\""
		for t in "${@:2}"; do
			printf "%s\n" "$t"
		done
		echo "test_done"
	} >"$1"
}

test_expect_success 'test_done reports the counts and exits 1 when a test failed' '
	mkdir -p child-tmp &&
	write_child child-fail.sh \
		"test_expect_success \"good\" \"true\"" \
		"test_expect_success \"bad\" \"false\"" \
		"test_expect_success \"good again\" \"true\"" &&
	test_must_fail --code=1 env TMPDIR="$TRASH/child-tmp" bash child-fail.sh >out &&
	grep "^ok 1 - good$" out &&
	grep "^not ok 2 - bad" out &&
	grep "^# passed 2 of 3$" out &&
	grep "^# failed 1 of 3" out &&
	tail -n 1 out >last &&
	echo "2 passed, 1 failed" >expect &&
	test_cmp expect last &&
	ls child-tmp >kept &&
	test_line_count = 1 kept
'

test_expect_success 'test_done exits 0 and removes the trash directory when all passed' '
	rm -rf child-tmp && mkdir child-tmp &&
	write_child child-pass.sh \
		"test_expect_success \"one\" \"echo hidden output\"" \
		"test_expect_success \"two\" \"test_must_fail false\"" &&
	env TMPDIR="$TRASH/child-tmp" bash child-pass.sh >out &&
	tail -n 1 out >last &&
	echo "2 passed, 0 failed" >expect &&
	test_cmp expect last &&
	! grep "hidden output" out &&
	ls child-tmp >left &&
	test_must_be_empty left
'

test_expect_success 'a body may return 1 from a loop, which fails only that test' '
	rm -rf child-tmp && mkdir child-tmp &&
	write_child child-return.sh \
		"test_expect_success \"returns 1\" \"for i in 1 2; do return 1; done\"" \
		"test_expect_success \"returns 0\" \"for i in 1 2; do true || return 1; done\"" \
		"test_expect_success \"still runs\" \"true\"" &&
	test_must_fail --code=1 env TMPDIR="$TRASH/child-tmp" bash child-return.sh >out &&
	grep "^not ok 1 - returns 1" out &&
	grep "^ok 2 - returns 0$" out &&
	grep "^ok 3 - still runs$" out &&
	tail -n 1 out >last &&
	echo "2 passed, 1 failed" >expect &&
	test_cmp expect last
'

test_expect_success 'a body that exits still gets a report and a failure' '
	rm -rf child-tmp && mkdir child-tmp &&
	write_child child-exit.sh \
		"test_expect_success \"one\" \"true\"" \
		"test_expect_success \"exits\" \"exit 0\"" &&
	test_must_fail env TMPDIR="$TRASH/child-tmp" bash child-exit.sh >out &&
	grep "unexpected exit" out &&
	tail -n 1 out >last &&
	echo "1 passed, 1 failed" >expect &&
	test_cmp expect last
'

test_done
