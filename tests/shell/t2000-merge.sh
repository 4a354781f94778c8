#!/usr/bin/env bash
test_description='xmap merge: Γ∪ (--policy union) and the default Γ_M (match) over histories
fetched with real git, symmetric, idempotent, fast-forwarding, refusing what cannot be merged
(and a choice policy other than the one the map was made with) and writing nothing when it
refuses'
. "$(dirname "$0")/test-lib.sh"

fetch() { # INTO FROM NAME: git fetch FROM's main into INTO's refs/remotes/NAME/main
	git -C "$1" fetch --quiet "$TRASH/$2" "+main:refs/remotes/$3/main"
}

test_expect_success 'setup: two robots with a common history and divergent forays' '
	xmap init --agent robot1 a.xmap >/dev/null &&
	make_nodes 4 a0000000 --edges --agent=robot1 >common.jsonl &&
	xmap -C a.xmap record --nodes "$TRASH/common.jsonl" -m common >/dev/null &&
	git clone --quiet --bare a.xmap b.xmap &&
	git -C b.xmap config xmap.agent robot2 &&
	make_nodes 3 b0000000 --agent=robot1 >a1.jsonl &&
	{ cat a1.jsonl && echo "{\"delete\":\"$(uuid 1 a0000000)\"}"; } >a-patch.jsonl &&
	xmap -C a.xmap record --nodes "$TRASH/a-patch.jsonl" -m "robot1 foray" >/dev/null &&
	make_nodes 2 c0000000 --agent=robot2 >b-patch.jsonl &&
	xmap -C b.xmap record --nodes "$TRASH/b-patch.jsonl" -m "robot2 foray" >/dev/null &&
	fetch a.xmap b.xmap b && fetch b.xmap a.xmap a &&
	git clone --quiet --bare a.xmap a2.xmap && git clone --quiet --bare b.xmap b2.xmap &&
	git clone --quiet --bare a.xmap a3.xmap && fetch a3.xmap b.xmap b
'

test_expect_success 'merge --policy union makes a merge commit whose tree is the union' '
	xmap -C a.xmap merge --policy union b/main >out &&
	grep "^merged [0-9a-f]\{12\} state [0-9a-f]\{12\}: 2 inserted, 0 deleted\$" out &&
	test "$(git -C a.xmap rev-list --parents -n1 HEAD | wc -w)" = 3 &&
	git -C a.xmap log -1 --format=%B >msg &&
	grep "^Merge b/main\$" msg && grep "^Xmap-Policy: union\$" msg &&
	! grep "^Xmap-Matched:" msg &&
	xmap -C a.xmap stats --json >stats &&
	test "$(json_get stats "j[\"nodes\"]")" = 8 &&
	test "$(json_get stats "j[\"tombstones\"]")" = 1 &&
	xmap -C a.xmap fsck >/dev/null &&
	git -C a.xmap fsck --strict --no-progress
'

test_expect_success 'merging the other way round gives the same state id' '
	xmap -C b.xmap merge --policy union a/main >out &&
	grep ": 3 inserted, 1 deleted\$" out &&
	test "$(xmap -C a.xmap state)" = "$(xmap -C b.xmap state)" &&
	test "$(git -C a.xmap rev-parse HEAD)" != "$(git -C b.xmap rev-parse HEAD)"
'

test_expect_success 'the default policy is match; with nothing to match it makes the union' '
	xmap -C a3.xmap merge b/main >out &&
	grep "^merged [0-9a-f]\{12\} state [0-9a-f]\{12\}: 2 inserted, 0 deleted; 0 pairs matched, 0 superseded\$" out &&
	git -C a3.xmap log -1 --format=%B >msg &&
	grep "^Xmap-Policy: match\$" msg &&
	grep "^Xmap-Matched: 0\$" msg && grep "^Xmap-Superseded: 0\$" msg &&
	test "$(xmap -C a3.xmap state)" = "$(xmap -C a.xmap state)" &&
	git -C a3.xmap update-ref refs/heads/main main^1 &&
	xmap -C a3.xmap merge --json b/main >out &&
	test "$(json_get out "j[\"kind\"]")" = merged &&
	test "$(json_get out "j[\"compared\"]")" = 5 &&
	test "$(json_get out "j[\"matched\"]")" = 0 &&
	test "$(json_get out "j[\"matches\"]")" = "[]" &&
	test "$(json_get out "j[\"state\"]")" = "$(git -C a.xmap rev-parse HEAD^{tree})" &&
	xmap -C a3.xmap fsck >/dev/null
'

test_expect_success 'merging again is a no-op' '
	before=$(git -C a.xmap rev-parse HEAD) &&
	xmap -C a.xmap merge b/main >out &&
	echo "Already up to date." >expect &&
	test_cmp expect out &&
	test "$(git -C a.xmap rev-parse HEAD)" = "$before"
'

test_expect_success 'a robot behind fast-forwards' '
	fetch a2.xmap a.xmap a &&
	xmap -C a2.xmap merge a/main --json >out &&
	test_json_valid out &&
	test "$(json_get out "j[\"kind\"]")" = fast-forward &&
	test "$(git -C a2.xmap rev-parse HEAD)" = "$(git -C a.xmap rev-parse HEAD)"
'

test_expect_success 'merge of a repository with another format is refused, nothing written' '
	xmap init --fanout 1 other.xmap >/dev/null &&
	make_nodes 1 d0000000 >o.jsonl &&
	xmap -C other.xmap record --nodes "$TRASH/o.jsonl" >/dev/null &&
	fetch b2.xmap other.xmap other &&
	repo_snapshot b2.xmap before &&
	test_must_fail --code=1 xmap -C b2.xmap merge other/main 2>err &&
	grep "^error: .*shares no history" err &&
	test_repo_unchanged b2.xmap before
'

test_expect_success 'a node with different content on the two sides is a conflict' '
	printf "{\"id\":\"%s\",\"t\":1}\n" "$(uuid 9 e0000000)" >x1.jsonl &&
	printf "{\"id\":\"%s\",\"t\":2}\n" "$(uuid 9 e0000000)" >x2.jsonl &&
	git clone --quiet --bare b2.xmap c.xmap &&
	xmap -C b2.xmap record --nodes "$TRASH/x1.jsonl" >/dev/null &&
	xmap -C c.xmap record --nodes "$TRASH/x2.jsonl" >/dev/null &&
	fetch b2.xmap c.xmap c &&
	repo_snapshot b2.xmap before &&
	test_must_fail --code=1 xmap -C b2.xmap merge c/main 2>err &&
	grep "^error: node $(uuid 9 e0000000) has different content in the two maps\$" err &&
	test_repo_unchanged b2.xmap before
'

test_expect_success 'unknown revision, unknown policy, a choice policy the map was not made with' '
	test_must_fail --code=128 xmap -C a.xmap merge no-such-ref 2>err &&
	grep "^fatal: unknown revision .no-such-ref." err &&
	fetch a3.xmap b2.xmap b2 &&
	repo_snapshot a3.xmap before &&
	test_must_fail --code=129 xmap -C a3.xmap merge --policy bogus b2/main 2>err &&
	grep "^--policy: bogus not in {union,match}" err &&
	test_repo_unchanged a3.xmap before &&
	test_must_fail --code=129 xmap -C a3.xmap merge --choice bogus b2/main 2>err &&
	grep "^--choice: bogus not in {inliers,appearance,memory}" err &&
	test_repo_unchanged a3.xmap before &&
	for choice in appearance memory
	do
		test_must_fail --code=1 xmap -C a3.xmap merge --choice $choice b2/main >out 2>err &&
		test_must_be_empty out &&
		echo "error: this map chooses by inliers (fixed when it was made); a fleet must use one choice policy" >expect &&
		test_cmp expect err &&
		test_repo_unchanged a3.xmap before || return 1
	done &&
	test_must_fail --code=1 xmap -C a3.xmap merge --choice memory HEAD 2>err &&
	test_cmp expect err &&
	test_repo_unchanged a3.xmap before &&
	xmap -C a3.xmap merge --choice inliers b2/main >out &&
	grep "^merged .*: 1 inserted, 0 deleted" out &&
	git -C a3.xmap log -1 --format=%B >msg &&
	grep "^Xmap-Policy: match\$" msg
'

test_done
