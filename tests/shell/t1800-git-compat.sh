#!/usr/bin/env bash
test_description='an xmap repository is plain git: git log, git fsck --strict, git clone,
fetch and push, git gc, and commits made by git itself'
. "$(dirname "$0")/test-lib.sh"

U1=$(uuid 1) U2=$(uuid 2)

test_expect_success 'setup: records, a delete, a revert and some refused writes' '
	xmap init --agent robot-1 repo >/dev/null &&
	make_nodes 4 --edges >four.jsonl &&
	xmap -C repo record -m "first" --nodes "$TRASH/four.jsonl" >/dev/null &&
	make_nodes 2 --edges --start=5 >two.jsonl &&
	GIT_COMMITTER_DATE="@1700000100 +0000" xmap -C repo record --nodes "$TRASH/two.jsonl" >/dev/null &&
	GIT_COMMITTER_DATE="@1700000200 +0000" xmap -C repo delete "$U2" >/dev/null &&
	GIT_COMMITTER_DATE="@1700000300 +0000" xmap -C repo revert HEAD~1 >/dev/null &&
	test_must_fail xmap -C repo record --nodes "$TRASH/two.jsonl" 2>/dev/null &&
	test_must_fail xmap -C repo delete "$(uuid 99)" 2>/dev/null &&
	test_must_fail xmap -C repo revert HEAD~4 2>/dev/null
'

test_expect_success 'git fsck --strict finds nothing wrong' '
	git -C repo fsck --strict --no-progress >out 2>&1 &&
	test_must_be_empty out
'

test_expect_success 'refused writes left no unreachable object behind' '
	git -C repo fsck --strict --unreachable --no-reflogs --no-progress >out 2>&1 &&
	test_must_be_empty out
'

test_expect_success 'the packs xmap wrote pass git verify-pack' '
	for idx in repo/objects/pack/*.idx; do
		git -C repo verify-pack "$TRASH/$idx" || return 1
	done
'

test_expect_success 'git log shows the same history as xmap log' '
	git -C repo log --format="%h %s" --abbrev=12 >git-log &&
	xmap -C repo log --oneline >xmap-log &&
	test_cmp git-log xmap-log &&
	test_line_count = 5 git-log &&
	git -C repo log --format="%H %T %an" >git-full &&
	xmap -C repo log --json >json &&
	json_get json "\"\\n\".join(\"%s %s %s\" % (e[\"commit\"], e[\"state\"], e[\"agent\"]) for e in j)" >xmap-full &&
	test_cmp git-full xmap-full
'

test_expect_success 'git sees the state: HEAD^{tree} is the state id, nodes are blobs' '
	git -C repo rev-parse HEAD^{tree} >expect &&
	xmap -C repo state >actual &&
	test_cmp expect actual &&
	git -C repo ls-tree -r HEAD nodes >nodes &&
	xmap -C repo stats >stats &&
	test_line_count = $(sed -n "s/^nodes //p" stats) nodes &&
	test_line_count = 3 nodes &&
	! grep -v "^100644 blob " nodes &&
	git -C repo ls-tree -r --name-only HEAD nodes >paths &&
	path=$(grep "$U1\$" paths) &&
	test "$(git -C repo cat-file -t HEAD:$path)" = blob &&
	git -C repo cat-file blob HEAD:$path >node.blob &&
	head -c 4 node.blob >magic &&
	printf "XMN\001" >expect &&
	cmp expect magic
'

test_expect_success 'git show --stat of a patch names the node blobs it touched' '
	git -C repo show --stat=200 --format= HEAD~2 >stat &&
	grep "nodes/../../$(uuid 5) " stat &&
	grep "nodes/../../$(uuid 6) " stat &&
	grep "summary" stat
'

test_expect_success 'git clone --bare gives a repository xmap reads the same' '
	git clone -q --bare repo clone.git &&
	xmap -C repo state >expect &&
	xmap -C clone.git state >actual &&
	test_cmp expect actual &&
	xmap -C repo log >expect &&
	xmap -C clone.git log >actual &&
	test_cmp expect actual &&
	xmap -C repo export >expect &&
	xmap -C clone.git export >actual &&
	test_cmp expect actual &&
	xmap -C clone.git fsck
'

test_expect_success 'a clone keeps the format, so it records the same states' '
	git -C clone.git config xmap.agent robot-2 &&
	make_nodes 1 --start=7 >seven.jsonl &&
	xmap -C clone.git record --nodes "$TRASH/seven.jsonl" >/dev/null &&
	git clone -q --bare repo other.git &&
	git -C other.git config xmap.agent robot-2 &&
	xmap -C other.git record --nodes "$TRASH/seven.jsonl" >/dev/null &&
	test "$(xmap -C clone.git state)" = "$(xmap -C other.git state)" &&
	git -C clone.git fsck --strict --no-progress
'

test_expect_success 'git fetch and git push carry patches between robots' '
	git -C repo fetch -q "$TRASH/clone.git" main:refs/remotes/robot-2/main &&
	xmap -C repo diff main robot-2/main >actual &&
	echo "+ $(uuid 7)" >expect &&
	test_cmp expect actual &&
	git -C clone.git push -q "$TRASH/repo" main:main &&
	xmap -C repo state >actual &&
	xmap -C clone.git state >expect &&
	test_cmp expect actual &&
	xmap -C repo fsck &&
	git -C repo fsck --strict --no-progress
'

test_expect_success 'a work-tree clone works with xmap, from the top and from below' '
	git clone -q repo work &&
	mkdir work/sub &&
	xmap -C repo state >expect &&
	xmap -C work state >actual &&
	test_cmp expect actual &&
	xmap -C work/sub state >actual &&
	test_cmp expect actual &&
	(cd work/sub && "$XMAP" stats >../../stats) &&
	grep "^nodes 4$" stats
'

test_expect_success 'after git gc xmap reads and writes as before' '
	xmap -C repo export >before.jsonl &&
	xmap -C repo state >before &&
	git -C repo gc -q --aggressive --prune=now &&
	xmap -C repo state >after &&
	test_cmp before after &&
	xmap -C repo export >after.jsonl &&
	test_cmp before.jsonl after.jsonl &&
	xmap -C repo fsck &&
	make_nodes 1 --start=10 >ten.jsonl &&
	xmap -C repo record --nodes "$TRASH/ten.jsonl" >/dev/null &&
	xmap -C repo delete "$(uuid 10)" >/dev/null &&
	xmap -C repo diff HEAD~2 HEAD >diff &&
	test_must_be_empty diff &&
	xmap -C repo fsck &&
	git -C repo fsck --strict --no-progress
'

test_expect_success 'xmap reads a commit that git made on top of a patch' '
	tree=$(git -C repo rev-parse HEAD^{tree}) &&
	commit=$(git_commit_tree repo -p HEAD -m "housekeeping by hand" "$tree") &&
	git -C repo update-ref refs/heads/main "$commit" &&
	xmap -C repo log -n 1 >actual &&
	cat >expect <<-EOF &&
	commit $commit
	Agent:  C O Mitter
	Date:   Tue Nov 14 22:13:20 2023 +0000

	    housekeeping by hand
	EOF
	test_cmp expect actual &&
	xmap -C repo show HEAD >actual &&
	echo >>expect &&
	test_cmp expect actual &&
	xmap -C repo log --json -n 1 >json &&
	test "$(json_get json "j[0][\"inserted\"]")" = 0 &&
	test "$(json_get json "j[0][\"agent\"]")" = "C O Mitter" &&
	make_nodes 1 --start=8 >eight.jsonl &&
	xmap -C repo record --nodes "$TRASH/eight.jsonl" >/dev/null &&
	test "$(git -C repo rev-parse HEAD~1)" = "$commit"
'

# A refusal may leave an unreachable pack behind (the contract only promises that nothing
# becomes reachable and no ref moves).
test_expect_success 'a write to a locked branch is refused (exit 1) and moves nothing' '
	touch repo/refs/heads/main.lock &&
	head=$(git -C repo rev-parse HEAD) &&
	state=$(xmap -C repo state) &&
	make_nodes 1 --start=9 >nine.jsonl &&
	test_must_fail --code=1 xmap -C repo record --nodes "$TRASH/nine.jsonl" >out 2>err &&
	test_must_be_empty out &&
	test_line_count = 1 err &&
	grep "^error: .*locked" err &&
	rm repo/refs/heads/main.lock &&
	test "$(git -C repo rev-parse HEAD)" = "$head" &&
	test "$(xmap -C repo state)" = "$state" &&
	git -C repo fsck --strict --no-progress &&
	xmap -C repo record --nodes "$TRASH/nine.jsonl" >/dev/null &&
	xmap -C repo show "$(uuid 9)" >show &&
	grep "^status live$" show
'

test_done
