#!/usr/bin/env bash
test_description='xmap diff: inserted, deleted and superseded nodes between two revisions,
sorted by UUID, in both directions, with --stat and --json and git revision syntax'
. "$(dirname "$0")/test-lib.sh"

# Ids whose order as text differs from the order they are recorded in.
A=$(uuid 1 f0000000) B=$(uuid 2 0a000000) C=$(uuid 3 c0000000) D=$(uuid 4 00000000)
E=$(uuid 5 e0000000) F=$(uuid 6 10000000) S=$(uuid 7 b0000000)

node() { # ID
	printf '{"id":"%s","t":1}\n' "$1"
}

test_expect_success 'setup: an insert patch, then a patch that deletes and inserts' '
	xmap init repo >/dev/null &&
	{ node $A && node $B && node $C && node $D; } >p1.jsonl &&
	xmap -C repo record --nodes "$TRASH/p1.jsonl" >/dev/null &&
	{ node $E && echo "{\"delete\":\"$C\"}" && node $F && echo "{\"delete\":\"$A\"}"; } >p2.jsonl &&
	xmap -C repo record --nodes "$TRASH/p2.jsonl" >/dev/null &&
	ROOT=$(git -C repo rev-parse HEAD~2) &&
	P1=$(git -C repo rev-parse HEAD~1) &&
	P2=$(git -C repo rev-parse HEAD)
'

test_expect_success 'diff HEAD~1 HEAD: inserted then deleted, each sorted by UUID' '
	xmap -C repo diff HEAD~1 HEAD >actual &&
	cat >expect <<-EOF &&
	+ $F
	+ $E
	- $C
	- $A
	EOF
	test_cmp expect actual
'

test_expect_success 'the reversed direction swaps inserted and deleted' '
	xmap -C repo diff HEAD HEAD~1 >actual &&
	cat >expect <<-EOF &&
	+ $C
	+ $A
	- $F
	- $E
	EOF
	test_cmp expect actual
'

test_expect_success 'diff from the root lists every live node, sorted' '
	xmap -C repo diff HEAD~2 HEAD~1 >actual &&
	printf "+ %s\n" $D $B $C $A >expect &&
	test_cmp expect actual &&
	xmap -C repo diff HEAD~2 HEAD >actual &&
	printf "+ %s\n" $D $B $F $E >expect &&
	test_cmp expect actual &&
	xmap -C repo diff HEAD HEAD~2 >actual &&
	printf -- "- %s\n" $D $B $F $E >expect &&
	test_cmp expect actual
'

test_expect_success 'revisions in git syntax all name the same commits' '
	xmap -C repo diff HEAD~1 HEAD >expect &&
	short1=$(git -C repo rev-parse --short $P1) &&
	for pair in "$P1 $P2" "HEAD^ main" "$short1 refs/heads/main" "main~1 HEAD" "HEAD~ HEAD@{0}"; do
		xmap -C repo diff $pair >actual &&
		test_cmp expect actual || return 1
	done
'

test_expect_success 'diff of a revision with itself is empty' '
	xmap -C repo diff HEAD main >actual &&
	test_must_be_empty actual &&
	xmap -C repo diff --stat HEAD HEAD >actual &&
	echo "0 inserted, 0 deleted, 0 superseded" >expect &&
	test_cmp expect actual &&
	xmap -C repo diff --json HEAD HEAD >actual &&
	echo "{\"deleted\":[],\"inserted\":[],\"superseded\":[]}" >expect &&
	test_cmp expect actual
'

test_expect_success 'diff --stat counts each group' '
	xmap -C repo diff --stat HEAD~1 HEAD >actual &&
	echo "2 inserted, 2 deleted, 0 superseded" >expect &&
	test_cmp expect actual &&
	xmap -C repo diff --stat $ROOT HEAD >actual &&
	echo "4 inserted, 0 deleted, 0 superseded" >expect &&
	test_cmp expect actual
'

test_expect_success 'diff --json' '
	xmap -C repo diff --json HEAD~1 HEAD >out &&
	test_json_valid out &&
	python3 - out "$F" "$E" "$C" "$A" <<-\EOF
	import json, sys
	j = json.load(open(sys.argv[1]))
	f, e, c, a = sys.argv[2:]
	assert j == {"inserted": [f, e], "deleted": [c, a], "superseded": []}, j
	EOF
'

test_expect_success 'diff --json wins over --stat' '
	xmap -C repo diff --json HEAD~1 HEAD >expect &&
	xmap -C repo diff --stat --json HEAD~1 HEAD >actual &&
	test_cmp expect actual
'

test_expect_success 'diff agrees with git about which node blobs changed' '
	git -C repo diff --name-status HEAD~1 HEAD -- nodes >changes &&
	sed -n "s|^A	nodes/.*/||p" changes | sort >git-added &&
	sed -n "s|^D	nodes/.*/||p" changes | sort >git-removed &&
	xmap -C repo diff HEAD~1 HEAD >xdiff &&
	sed -n "s/^+ //p" xdiff >xmap-added &&
	sed -n "s/^- //p" xdiff >xmap-removed &&
	test_cmp git-added xmap-added &&
	test_cmp git-removed xmap-removed
'

# B and S are matched (one place); S ranks higher (vo_inliers 20 against none), so on the side
# branch B is superseded by S. B's content is the same blob as on main.
test_expect_success 'setup: a side branch where a node is superseded' '
	git -C repo update-ref refs/heads/side $ROOT &&
	git -C repo symbolic-ref HEAD refs/heads/side &&
	{ echo "{\"id\":\"$S\",\"t\":1,\"quality\":{\"vo_inliers\":20}}" && node $D && node $B &&
	  echo "{\"match\":[\"$B\",\"$S\"],\"score\":0.5,\"inliers\":12,\"translation\":[1,0,0]}" &&
	  echo "{\"tombstone\":\"$E\"}"; } >side.jsonl &&
	xmap -C repo record --nodes "$TRASH/side.jsonl" >/dev/null &&
	git -C repo symbolic-ref HEAD refs/heads/main &&
	test "$(git -C repo rev-parse HEAD)" = $P2 &&
	xmap -C repo fsck side >/dev/null &&
	bpath=$(git -C repo ls-tree -r --name-only main nodes | grep "/$B$") &&
	test "$(git -C repo rev-parse side:superseded/${bpath#nodes/})" = "$(git -C repo rev-parse main:$bpath)" &&
	git -C repo ls-tree -r --name-only side nodes >live &&
	! grep "/$B$" live
'

test_expect_success 'a node superseded by the patch that recorded it is not inserted' '
	xmap -C repo diff $ROOT side >actual &&
	printf "+ %s\n" $D $S >expect &&
	test_cmp expect actual
'

test_expect_success 'diff names a node superseded in REV2 with its survivor' '
	xmap -C repo diff main side >actual &&
	cat >expect <<-EOF &&
	+ $S
	- $F
	- $E
	~ $B $S
	EOF
	test_cmp expect actual &&
	xmap -C repo diff --stat main side >actual &&
	echo "1 inserted, 2 deleted, 1 superseded" >expect &&
	test_cmp expect actual &&
	xmap -C repo diff --json main side >out &&
	python3 - out "$S" "$F" "$E" "$B" <<-\EOF
	import json, sys
	j = json.load(open(sys.argv[1]))
	s, f, e, b = sys.argv[2:]
	assert j == {"inserted": [s], "deleted": [f, e], "superseded": [{"node": b, "by": s}]}, j
	EOF
'

test_expect_success 'in the other direction the survivor is deleted and the others inserted' '
	xmap -C repo diff side main >actual &&
	cat >expect <<-EOF &&
	+ $B
	+ $F
	+ $E
	- $S
	EOF
	test_cmp expect actual
'

test_expect_success 'show of a commit uses the same diff against its first parent' '
	xmap -C repo show side >out &&
	sed -n "/^[-+~] /p" out >actual &&
	xmap -C repo diff side~1 side >expect &&
	test_cmp expect actual &&
	xmap -C repo show main >out &&
	sed -n "/^[-+~] /p" out >actual &&
	xmap -C repo diff main~1 main >expect &&
	test_cmp expect actual
'

test_expect_success 'show of a commit that supersedes a live node names it with its survivor' '
	git -C repo update-ref refs/heads/side2 $P2 &&
	git -C repo symbolic-ref HEAD refs/heads/side2 &&
	{ echo "{\"id\":\"$S\",\"t\":1,\"quality\":{\"vo_inliers\":20}}" &&
	  echo "{\"match\":[\"$B\",\"$S\"],\"score\":0.5,\"inliers\":12}"; } >side2.jsonl &&
	xmap -C repo record --nodes "$TRASH/side2.jsonl" >/dev/null &&
	git -C repo symbolic-ref HEAD refs/heads/main &&
	printf "+ %s\n~ %s %s\n" $S $B $S >expect &&
	xmap -C repo diff side2~1 side2 >actual &&
	test_cmp expect actual &&
	xmap -C repo show side2 >out &&
	sed -n "/^[-+~] /p" out >actual &&
	test_cmp expect actual &&
	xmap -C repo show --json side2 >out &&
	test "$(json_get out "j[\"diff\"][\"superseded\"]")" = "[{\"by\": \"$S\", \"node\": \"$B\"}]"
'

test_done
