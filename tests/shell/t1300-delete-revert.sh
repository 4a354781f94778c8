#!/usr/bin/env bash
test_description='xmap delete makes tombstones (of live and of superseded nodes); xmap revert
deletes what a patch inserted (tombstones are permanent, so deletions and supersessions cannot
be reverted)'

# The revert semantics tested here are those of commit f6d8875 ("revert deletes what a patch
# inserted instead of restoring the old tree"). doc/commands.md and man/xmap-revert.1 still
# describe the older plain inverse (exact parent state, deletions come back).
. "$(dirname "$0")/test-lib.sh"

U1=$(uuid 1) U2=$(uuid 2) U3=$(uuid 3) U4=$(uuid 4) U5=$(uuid 5)
U6=$(uuid 6) U7=$(uuid 7) U10=$(uuid 10) U11=$(uuid 11)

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

test_expect_success 'delete errors name the argument position' '
	repo_snapshot repo before &&
	test_must_fail --code=1 xmap -C repo delete "$U1" "$(uuid 99)" 2>err &&
	test_line_count = 1 err &&
	grep "^error: argument:2: no node $(uuid 99) to delete$" err &&
	test_repo_unchanged repo before
'

test_expect_success 'revert of a delete is refused (exit 1): deleted nodes never come back' '
	repo_snapshot repo before &&
	test_must_fail --code=1 xmap -C repo revert HEAD >out 2>err &&
	test_must_be_empty out &&
	test_line_count = 1 err &&
	grep "^error: commit $(git -C repo rev-parse --short=12 HEAD) deleted or superseded 1 node(s); deleted nodes never come back" err &&
	test_repo_unchanged repo before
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
	grep "^nodes 0$" stats &&
	grep "^tombstones 3$" stats &&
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

test_expect_success 'revert of an insert patch deletes its nodes: the live map is its parent'"'"'s' '
	xmap init ins >/dev/null &&
	make_nodes 3 --edges >p1.jsonl &&
	make_nodes 2 --edges --start=4 >p2.jsonl &&
	xmap -C ins record --nodes "$TRASH/p1.jsonl" >/dev/null &&
	xmap -C ins record --nodes "$TRASH/p2.jsonl" >/dev/null &&
	xmap -C ins revert HEAD >out &&
	patch_line ins 0 2 >expect &&
	test_cmp expect out &&
	xmap -C ins diff HEAD~2 HEAD >diff &&
	test_must_be_empty diff &&
	xmap -C ins export HEAD~2 >expect &&
	xmap -C ins export >export &&
	grep "^{\"id\":" export >actual &&
	test_cmp expect actual &&
	xmap -C ins stats >stats &&
	grep "^nodes 3$" stats &&
	grep "^tombstones 2$" stats &&
	git -C ins ls-tree -r --name-only HEAD tombstones >tombs &&
	grep "/$U4$" tombs &&
	grep "/$U5$" tombs &&
	check_repo ins
'

test_expect_success 'the revert commit names what it reverts' '
	reverted=$(git -C ins rev-parse HEAD~1) &&
	git -C ins log -1 --format=%B >actual &&
	cat >expect <<-EOF &&
	Revert "record 2 inserted, 0 deleted"

	This reverts commit $reverted.

	Xmap-Agent: anonymous
	Xmap-Inserted: 0
	Xmap-Deleted: 2

	EOF
	test_cmp expect actual
'

test_expect_success 'nodes taken away by a revert cannot be recorded again' '
	repo_snapshot ins before &&
	test_must_fail --code=1 xmap -C ins record --nodes "$TRASH/p2.jsonl" 2>err &&
	test_line_count = 1 err &&
	grep "^error: $TRASH/p2.jsonl:1: node $U4 was deleted" err &&
	test_repo_unchanged ins before
'

test_expect_success 'a revert cannot be reverted (it deleted nodes)' '
	repo_snapshot ins before &&
	test_must_fail --code=1 xmap -C ins revert HEAD 2>err &&
	test_line_count = 1 err &&
	grep "deleted nodes never come back" err &&
	test_repo_unchanged ins before
'

test_expect_success 'revert of an older patch: the same state as recording the rest' '
	xmap init old >/dev/null &&
	make_nodes 1 >a.jsonl &&
	make_nodes 1 --start=2 >b.jsonl &&
	make_nodes 1 --start=3 >c.jsonl &&
	xmap -C old record --nodes "$TRASH/a.jsonl" >/dev/null &&
	xmap -C old record --nodes "$TRASH/b.jsonl" >/dev/null &&
	xmap -C old record --nodes "$TRASH/c.jsonl" >/dev/null &&
	xmap -C old revert HEAD~1 >out &&
	grep ": 0 inserted, 1 deleted$" out &&
	xmap init fresh >/dev/null &&
	{ cat a.jsonl c.jsonl && echo "{\"tombstone\":\"$U2\"}"; } >rest.jsonl &&
	xmap -C fresh record --nodes "$TRASH/rest.jsonl" >/dev/null &&
	test "$(xmap -C fresh state)" = "$(xmap -C old state)" &&
	check_repo old
'

test_expect_success 'revert --json and -m' '
	make_nodes 1 --start=4 >d.jsonl &&
	xmap -C old record --nodes "$TRASH/d.jsonl" >/dev/null &&
	xmap -C old revert --json -m "drop d" HEAD >out &&
	test_json_valid out &&
	test "$(json_get out "j[\"inserted\"]")" = 0 &&
	test "$(json_get out "j[\"deleted\"]")" = 1 &&
	test "$(json_get out "j[\"commit\"]")" = "$(git -C old rev-parse HEAD)" &&
	test "$(json_get out "j[\"state\"]")" = "$(xmap -C old state)" &&
	git -C old log -1 --format=%s >actual &&
	echo "drop d" >expect &&
	test_cmp expect actual
'

# doc/commands.md: the body "This reverts commit OID." is added with -m too.
test_expect_success 'revert -m still says which commit it reverts' '
	git -C old log -1 --format=%b >body &&
	grep "^This reverts commit $(git -C old rev-parse HEAD~1)\.$" body
'

test_expect_success 'revert deletes a node even when a later node has an edge into it' '
	xmap init dep >/dev/null &&
	printf "{\"id\":\"%s\"}\n" "$U10" >p10.jsonl &&
	printf "{\"id\":\"%s\",\"edges\":[{\"to\":\"%s\"}]}\n" "$U11" "$U10" >p11.jsonl &&
	xmap -C dep record --nodes "$TRASH/p10.jsonl" >/dev/null &&
	xmap -C dep record --nodes "$TRASH/p11.jsonl" >/dev/null &&
	xmap -C dep revert HEAD~1 >out &&
	grep ": 0 inserted, 1 deleted$" out &&
	xmap -C dep show "$U10" >show &&
	grep "^status deleted$" show &&
	xmap -C dep show "$U11" >show &&
	grep "^edge odometry $U10 " show &&
	xmap -C dep fsck >fsck &&
	echo "components 1" >expect &&
	test_cmp expect fsck &&
	check_repo dep
'

test_expect_success 'revert deletes only the inserted nodes that are still live' '
	xmap init later >/dev/null &&
	make_nodes 3 >three.jsonl &&
	xmap -C later record --nodes "$TRASH/three.jsonl" >/dev/null &&
	xmap -C later delete "$U1" >/dev/null &&
	xmap -C later revert HEAD~1 >out &&
	grep ": 0 inserted, 2 deleted$" out &&
	xmap -C later stats >stats &&
	grep "^nodes 0$" stats &&
	grep "^tombstones 3$" stats &&
	check_repo later
'

test_expect_success 'revert is refused when nothing it inserted is still live' '
	repo_snapshot later before &&
	test_must_fail --code=1 xmap -C later revert HEAD~2 >out 2>err &&
	test_must_be_empty out &&
	test_line_count = 1 err &&
	grep "^error: no node that commit $(git -C later rev-parse --short=12 HEAD~2) inserted is still in the map; nothing to revert$" err &&
	test_repo_unchanged later before
'

test_expect_success 'revert of a patch that inserted and deleted is refused' '
	xmap init mixed >/dev/null &&
	make_nodes 1 >one.jsonl &&
	xmap -C mixed record --nodes "$TRASH/one.jsonl" >/dev/null &&
	{ make_nodes 1 --start=2 && echo "{\"delete\":\"$U1\"}"; } >mixed.jsonl &&
	xmap -C mixed record --nodes "$TRASH/mixed.jsonl" >/dev/null &&
	repo_snapshot mixed before &&
	test_must_fail --code=1 xmap -C mixed revert HEAD 2>err &&
	grep "deleted or superseded 1 node(s)" err &&
	test_repo_unchanged mixed before
'

test_expect_success 'a patch of tombstone lines only has nothing to revert' '
	xmap init tomb >/dev/null &&
	make_nodes 1 >one.jsonl &&
	xmap -C tomb record --nodes "$TRASH/one.jsonl" >/dev/null &&
	printf "{\"tombstone\":\"%s\"}\n{\"tombstone\":\"%s\"}\n" "$U4" "$U5" >tombs.jsonl &&
	xmap -C tomb record --nodes "$TRASH/tombs.jsonl" >/dev/null &&
	repo_snapshot tomb before &&
	test_must_fail --code=1 xmap -C tomb revert HEAD 2>err &&
	test_line_count = 1 err &&
	grep "nothing to revert" err &&
	test_repo_unchanged tomb before
'

# Supersessions come from match lines: U6 (vo_inliers 10) and U7 (vo_inliers 20) show one
# place, so U6 is superseded by U7, which ranks higher.
sup_pair() { # REPO: records U6 then, in a second patch, U7 and the match
	xmap init "$1" >/dev/null &&
		echo "{\"id\":\"$U6\",\"quality\":{\"vo_inliers\":10}}" >"$TRASH/u6.jsonl" &&
		xmap -C "$1" record --nodes "$TRASH/u6.jsonl" >/dev/null &&
		cat >"$TRASH/u7.jsonl" <<-EOF &&
		{"id":"$U7","quality":{"vo_inliers":20}}
		{"match":["$U6","$U7"],"score":0.5,"inliers":12}
		EOF
		xmap -C "$1" record --nodes "$TRASH/u7.jsonl" >/dev/null &&
		xmap -C "$1" show "$U6" >"$TRASH/show" &&
		grep "^status superseded$" "$TRASH/show" &&
		grep "^superseded-by $U7 " "$TRASH/show"
}

test_expect_success 'delete of a superseded node: a deletion replaces the supersession' '
	sup_pair sup &&
	echo "{\"id\":\"$U1\",\"edges\":[{\"to\":\"$U6\"}]}" >u1.jsonl &&
	xmap -C sup record --nodes "$TRASH/u1.jsonl" >/dev/null &&
	xmap -C sup fsck >fsck &&
	echo "components 1" >expect &&
	test_cmp expect fsck &&
	xmap -C sup delete "$U6" >out 2>err &&
	test_must_be_empty err &&
	patch_line sup 0 1 >expect &&
	test_cmp expect out &&
	xmap -C sup show "$U6" >actual &&
	printf "id %s\nstatus deleted\n" "$U6" >expect &&
	test_cmp expect actual &&
	xmap -C sup show "$U7" >show &&
	grep "^status live$" show &&
	! grep "^match " show &&
	git -C sup ls-tree -r --name-only HEAD >paths &&
	grep "^tombstones/../../$U6$" paths &&
	! grep "^superseded/" paths &&
	! grep "^matches/" paths &&
	xmap -C sup stats >stats &&
	grep "^nodes 2$" stats &&
	grep "^tombstones 1$" stats &&
	xmap -C sup fsck >fsck &&
	echo "components 2" >expect &&
	test_cmp expect fsck &&
	check_repo sup
'

test_expect_success 'a deleted superseded node cannot be deleted again' '
	repo_snapshot sup before &&
	test_must_fail --code=1 xmap -C sup delete "$U6" 2>err &&
	test_line_count = 1 err &&
	grep "^error: argument:1: no node $U6 to delete (it is already deleted)$" err &&
	test_repo_unchanged sup before
'

test_expect_success 'deleting the survivor brings the superseded node back' '
	sup_pair revive &&
	xmap -C revive delete "$U7" >out &&
	patch_line revive 0 1 >expect &&
	test_cmp expect out &&
	xmap -C revive show "$U6" >show &&
	grep "^status live$" show &&
	! grep "^superseded-by " show &&
	! grep "^match " show &&
	xmap -C revive diff HEAD~1 HEAD >actual &&
	printf "+ %s\n- %s\n" "$U6" "$U7" >expect &&
	test_cmp expect actual &&
	git -C revive ls-tree -r --name-only HEAD >paths &&
	grep "^tombstones/" paths >tombs &&
	test_line_count = 1 tombs &&
	grep "/$U7$" tombs &&
	! grep "^superseded/\|^matches/" paths &&
	xmap -C revive stats >stats &&
	grep "^nodes 1$" stats &&
	grep "^tombstones 1$" stats &&
	check_repo revive
'

test_expect_success 'revert deletes a node that was superseded since' '
	sup_pair since &&
	xmap -C since revert HEAD~1 >out &&
	patch_line since 0 1 >expect &&
	test_cmp expect out &&
	xmap -C since show "$U6" >show &&
	grep "^status deleted$" show &&
	xmap -C since show "$U7" >show &&
	grep "^status live$" show &&
	! grep "^match " show &&
	xmap -C since stats >stats &&
	grep "^nodes 1$" stats &&
	grep "^tombstones 1$" stats &&
	check_repo since
'

test_expect_success 'revert of a patch whose match superseded a node is refused (exit 1)' '
	sup_pair matched &&
	repo_snapshot matched before &&
	test_must_fail --code=1 xmap -C matched revert HEAD >out 2>err &&
	test_must_be_empty out &&
	test_line_count = 1 err &&
	grep "^error: commit $(git -C matched rev-parse --short=12 HEAD) deleted or superseded 1 node(s); deleted nodes never come back" err &&
	test_repo_unchanged matched before
'

test_expect_success 'reverting the root commit is refused (exit 1)' '
	repo_snapshot repo before &&
	root=$(git -C repo rev-list --max-parents=0 HEAD) &&
	depth=$(($(git -C repo rev-list --count HEAD) - 1)) &&
	for rev in $root main~$depth "HEAD~$depth"; do
		test_must_fail --code=1 xmap -C repo revert $rev >out 2>err &&
		test_must_be_empty out &&
		test_line_count = 1 err &&
		grep "^error: cannot revert the root commit" err || return 1
	done &&
	test_repo_unchanged repo before
'

test_done
