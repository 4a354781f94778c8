#!/usr/bin/env bash
test_description='xmap delete makes tombstones; xmap revert inverts a patch, restores exact
states, and refuses when a later patch depends on what it would undo'
. "$(dirname "$0")/test-lib.sh"

U1=$(uuid 1) U2=$(uuid 2) U3=$(uuid 3) U4=$(uuid 4) U5=$(uuid 5)
U10=$(uuid 10) U11=$(uuid 11)

check_repo() { # REPO
	git -C "$1" fsck --strict --no-progress &&
		xmap -C "$1" fsck >/dev/null
}

patch_line() { # REPO INSERTED DELETED: the expected output of the last write
	echo "recorded $(git -C "$1" rev-parse --short=12 HEAD) state $(git -C "$1" rev-parse --short=12 HEAD^{tree}): $2 inserted, $3 deleted"
}

test_expect_success 'setup: three nodes in a chain' '
	xmap init repo >/dev/null &&
	make_nodes 3 --edges >three.jsonl &&
	xmap -C repo record --nodes "$TRASH/three.jsonl" >/dev/null &&
	xmap -C repo state >state-3
'

test_expect_success 'delete makes a tombstone' '
	xmap -C repo delete "$U3" >out 2>err &&
	test_must_be_empty err &&
	patch_line repo 0 1 >expect &&
	test_cmp expect out &&
	xmap -C repo stats >stats &&
	grep "^nodes 2$" stats &&
	grep "^edges 1$" stats &&
	grep "^tombstones 1$" stats &&
	git -C repo ls-tree -r --name-only HEAD >paths &&
	grep "^tombstones/../../$U3$" paths &&
	! grep "^nodes/.*$U3$" paths &&
	check_repo repo
'

test_expect_success 'the delete commit has a default subject and trailers' '
	git -C repo log -1 --format=%B >actual &&
	cat >expect <<-\EOF &&
	delete 1 node

	Xmap-Agent: anonymous
	Xmap-Inserted: 0
	Xmap-Deleted: 1

	EOF
	test_cmp expect actual
'

test_expect_success 'show names the deleted node as deleted' '
	xmap -C repo show "$U3" >actual &&
	printf "id %s\nstatus deleted\n" "$U3" >expect &&
	test_cmp expect actual
'

test_expect_success 're-recording a deleted node is refused (exit 1)' '
	repo_snapshot repo before &&
	sed -n 3p three.jsonl >again.jsonl &&
	test_must_fail --code=1 xmap -C repo record --nodes "$TRASH/again.jsonl" 2>err &&
	test_line_count = 1 err &&
	grep "^error: $TRASH/again.jsonl:1: node $U3 was deleted" err &&
	test_repo_unchanged repo before
'

test_expect_success 'deleting it again is refused (exit 1)' '
	repo_snapshot repo before &&
	test_must_fail --code=1 xmap -C repo delete "$U3" 2>err &&
	grep "already deleted" err &&
	test_repo_unchanged repo before
'

test_expect_success 'revert of a delete brings the node back, exactly' '
	xmap -C repo revert HEAD >out &&
	patch_line repo 1 0 >expect &&
	test_cmp expect out &&
	xmap -C repo state >actual &&
	test_cmp state-3 actual &&
	xmap -C repo show "$U3" >show &&
	grep "^status live$" show &&
	xmap -C repo stats >stats &&
	grep "^tombstones 0$" stats &&
	grep "^nodes 3$" stats &&
	check_repo repo
'

test_expect_success 'the revert commit names what it reverts' '
	deleted=$(git -C repo rev-parse HEAD~1) &&
	git -C repo log -1 --format=%B >actual &&
	cat >expect <<-EOF &&
	Revert "delete 1 node"

	This reverts commit $deleted.

	Xmap-Agent: anonymous
	Xmap-Inserted: 1
	Xmap-Deleted: 0

	EOF
	test_cmp expect actual
'

test_expect_success 'delete of several nodes, including one with edges into it' '
	xmap -C repo delete --json -m "drop the start" "$U1" "$U2" >out &&
	test_json_valid out &&
	test "$(json_get out "j[\"inserted\"]")" = 0 &&
	test "$(json_get out "j[\"deleted\"]")" = 2 &&
	test "$(json_get out "j[\"commit\"]")" = "$(git -C repo rev-parse HEAD)" &&
	test "$(json_get out "j[\"state\"]")" = "$(xmap -C repo state)" &&
	git -C repo log -1 --format=%s >actual &&
	echo "drop the start" >expect &&
	test_cmp expect actual &&
	xmap -C repo stats >stats &&
	grep "^nodes 1$" stats &&
	grep "^tombstones 2$" stats &&
	check_repo repo
'

test_expect_success 'the default subject counts the nodes' '
	xmap init plural >/dev/null &&
	make_nodes 2 >two.jsonl &&
	xmap -C plural record --nodes "$TRASH/two.jsonl" >/dev/null &&
	xmap -C plural delete "$U1" "$U2" >/dev/null &&
	git -C plural log -1 --format=%s >actual &&
	echo "delete 2 nodes" >expect &&
	test_cmp expect actual
'

test_expect_success 'revert of an insert patch gives back the state of its parent' '
	xmap init ins >/dev/null &&
	make_nodes 3 --edges >p1.jsonl &&
	make_nodes 2 --edges --start=4 >p2.jsonl &&
	xmap -C ins record --nodes "$TRASH/p1.jsonl" >/dev/null &&
	xmap -C ins record --nodes "$TRASH/p2.jsonl" >/dev/null &&
	xmap -C ins revert HEAD >out &&
	patch_line ins 0 2 >expect &&
	test_cmp expect out &&
	xmap -C ins state HEAD~2 >expect &&
	xmap -C ins state >actual &&
	test_cmp expect actual &&
	git -C ins ls-tree -r --name-only HEAD tombstones >tombs &&
	test_must_be_empty tombs &&
	check_repo ins
'

test_expect_success 'nodes taken away by a revert may be recorded again' '
	xmap -C ins record --nodes "$TRASH/p2.jsonl" >/dev/null &&
	xmap -C ins state HEAD~2 >expect &&
	xmap -C ins state >actual &&
	test_cmp expect actual
'

test_expect_success 'revert of a revert re-applies the patch' '
	xmap -C ins revert HEAD >/dev/null &&
	xmap -C ins revert HEAD >/dev/null &&
	xmap -C ins state HEAD~2 >expect &&
	xmap -C ins state >actual &&
	test_cmp expect actual &&
	check_repo ins
'

test_expect_success 'revert of an older patch that nothing depends on' '
	xmap init old >/dev/null &&
	make_nodes 1 >a.jsonl &&
	make_nodes 1 --start=2 >b.jsonl &&
	make_nodes 1 --start=3 >c.jsonl &&
	xmap -C old record --nodes "$TRASH/a.jsonl" >/dev/null &&
	xmap -C old record --nodes "$TRASH/b.jsonl" >/dev/null &&
	xmap -C old record --nodes "$TRASH/c.jsonl" >/dev/null &&
	xmap -C old revert HEAD~1 >/dev/null &&
	xmap init fresh >/dev/null &&
	cat a.jsonl c.jsonl | xmap -C fresh record --nodes - >/dev/null &&
	test "$(xmap -C fresh state)" = "$(xmap -C old state)" &&
	check_repo old
'

test_expect_success 'revert --json and -m' '
	xmap -C old revert --json -m "put b back" HEAD >out &&
	test_json_valid out &&
	test "$(json_get out "j[\"inserted\"]")" = 1 &&
	test "$(json_get out "j[\"deleted\"]")" = 0 &&
	test "$(json_get out "j[\"commit\"]")" = "$(git -C old rev-parse HEAD)" &&
	git -C old log -1 --format=%s >actual &&
	echo "put b back" >expect &&
	test_cmp expect actual &&
	git -C old log -1 --format=%b >body &&
	grep "^This reverts commit $(git -C old rev-parse HEAD~1)\.$" body
'

test_expect_success 'revert is refused when a later node has an edge into a node it removes' '
	xmap init dep >/dev/null &&
	printf "{\"id\":\"%s\"}\n" "$U10" >p10.jsonl &&
	printf "{\"id\":\"%s\",\"edges\":[{\"to\":\"%s\"}]}\n" "$U11" "$U10" >p11.jsonl &&
	xmap -C dep record --nodes "$TRASH/p10.jsonl" >/dev/null &&
	xmap -C dep record --nodes "$TRASH/p11.jsonl" >/dev/null &&
	repo_snapshot dep before &&
	test_must_fail --code=1 xmap -C dep revert HEAD~1 >out 2>err &&
	test_must_be_empty out &&
	test_line_count = 1 err &&
	grep "^error: node $U11 .*edge to $U10" err &&
	test_repo_unchanged dep before
'

test_expect_success '...and allowed once the dependent patch is reverted first' '
	xmap -C dep revert HEAD >/dev/null &&
	xmap -C dep revert HEAD~2 >/dev/null &&
	xmap -C dep state HEAD~4 >expect &&
	xmap -C dep state >actual &&
	test_cmp expect actual &&
	check_repo dep
'

test_expect_success 'revert is refused when a node it inserted was deleted later' '
	xmap init later >/dev/null &&
	make_nodes 2 >two.jsonl &&
	xmap -C later record --nodes "$TRASH/two.jsonl" >/dev/null &&
	xmap -C later delete "$U1" >/dev/null &&
	repo_snapshot later before &&
	test_must_fail --code=1 xmap -C later revert HEAD~1 2>err &&
	test_line_count = 1 err &&
	grep "^error: .*$U1" err &&
	test_repo_unchanged later before
'

test_expect_success 'reverting the root commit is refused (exit 1)' '
	repo_snapshot repo before &&
	root=$(git -C repo rev-list --max-parents=0 HEAD) &&
	for rev in $root main~4 "HEAD~4"; do
		test_must_fail --code=1 xmap -C repo revert $rev >out 2>err &&
		test_must_be_empty out &&
		test_line_count = 1 err &&
		grep "^error: cannot revert the root commit" err || return 1
	done &&
	test_repo_unchanged repo before
'

test_expect_success 'revert of a patch of tombstone lines takes its tombstones away' '
	xmap init tomb >/dev/null &&
	make_nodes 1 >one.jsonl &&
	xmap -C tomb record --nodes "$TRASH/one.jsonl" >/dev/null &&
	xmap -C tomb state >before-tombs &&
	printf "{\"tombstone\":\"%s\"}\n{\"tombstone\":\"%s\",\"superseded_by\":\"%s\",\"translation\":[1,0,0]}\n" \
		"$U4" "$U5" "$U1" >tombs.jsonl &&
	xmap -C tomb record --nodes "$TRASH/tombs.jsonl" >/dev/null &&
	xmap -C tomb stats >stats &&
	grep "^tombstones 2$" stats &&
	xmap -C tomb revert HEAD >/dev/null &&
	xmap -C tomb state >actual &&
	test_cmp before-tombs actual &&
	check_repo tomb
'

test_done
