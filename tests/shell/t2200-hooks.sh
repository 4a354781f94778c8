#!/usr/bin/env bash
test_description='xmap hooks install: the CENTRAL pre-receive hook, driven by the real git CLI,
takes good pushes and refuses states failing the integrity battery, rewinds and deletions'
. "$(dirname "$0")/test-lib.sh"

test_expect_success 'setup: a central repository with the hook, and a robot' '
	xmap init central.xmap >/dev/null &&
	xmap -C central.xmap hooks install >out &&
	grep "^installed .*/hooks/pre-receive\$" out &&
	test -x central.xmap/hooks/pre-receive &&
	grep "^XMAP=\${XMAP:-/" central.xmap/hooks/pre-receive &&
	xmap clone -q central.xmap robot.xmap
'

test_expect_success 'installing again needs --force' '
	test_must_fail --code=1 xmap -C central.xmap hooks install 2>err &&
	grep "use --force" err &&
	xmap -C central.xmap hooks install --force >/dev/null
'

test_expect_success 'a good push is taken' '
	make_nodes 3 a0000000 --edges >f1.jsonl &&
	xmap -C robot.xmap record --nodes "$TRASH/f1.jsonl" >/dev/null &&
	git -C robot.xmap push --quiet origin main &&
	test "$(git -C central.xmap rev-parse main)" = "$(git -C robot.xmap rev-parse main)"
'

test_expect_success 'a push whose state fails fsck is refused, and central keeps its state' '
	before=$(git -C central.xmap rev-parse main) &&
	tree=$( { git -C robot.xmap ls-tree main && printf "100644 blob %s\tjunk\n" \
		"$(echo junk | git -C robot.xmap hash-object -w --stdin)"; } | git -C robot.xmap mktree) &&
	bad=$(git_commit_tree robot.xmap $tree -p main -m bad) &&
	test_must_fail git -C robot.xmap push --quiet origin "$bad:refs/heads/main" 2>err &&
	grep "xmap: refusing refs/heads/main" err &&
	grep "bad-path junk" err &&
	test "$(git -C central.xmap rev-parse main)" = "$before"
'

test_expect_success 'a bad commit followed by a good one is refused too' '
	before=$(git -C central.xmap rev-parse main) &&
	good_tree=$(git -C robot.xmap rev-parse main^{tree}) &&
	fix=$(git_commit_tree robot.xmap $good_tree -p $bad -m fix) &&
	test_must_fail git -C robot.xmap push --quiet origin "$fix:refs/heads/main" 2>err &&
	grep "xmap: refusing refs/heads/main: the state of commit $bad fails" err &&
	test "$(git -C central.xmap rev-parse main)" = "$before"
'

test_expect_success 'a rewind and a deletion are refused' '
	test_must_fail git -C robot.xmap push --quiet --force origin main~1:refs/heads/main 2>err &&
	grep "non-fast-forward" err &&
	test_must_fail git -C robot.xmap push --quiet origin :refs/heads/main 2>err &&
	grep "refusing to delete refs/heads/main" err
'

test_done
