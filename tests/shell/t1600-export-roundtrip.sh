#!/usr/bin/env bash
test_description='xmap export: JSON lines that record into a new repository give the same
state id (tombstones, edges into deleted nodes, matches, superseded nodes, path memory,
every field), -o, REV, and
the Graphviz dot output'
. "$(dirname "$0")/test-lib.sh"

U1=$(uuid 1) U2=$(uuid 2) U3=$(uuid 3) U4=$(uuid 4) U5=$(uuid 5) U6=$(uuid 6)
U7=$(uuid 7) U8=$(uuid 8) U9=$(uuid 9)

# roundtrip REPO [REV] [INIT-OPTIONS...]: exports REPO at REV (default HEAD), records it into
# a new repository made with INIT-OPTIONS, and checks the state ids are equal and the
# new repository exports the same bytes.
roundtrip() {
	rt_repo=$1
	rt_rev=${2:-HEAD}
	shift
	test $# -gt 0 && shift
	rm -rf "$TRASH/rt.xmap" &&
		xmap -C "$rt_repo" export "$rt_rev" >"$TRASH/rt.jsonl" &&
		xmap init "$@" "$TRASH/rt.xmap" >/dev/null &&
		xmap -C "$TRASH/rt.xmap" record --nodes "$TRASH/rt.jsonl" >/dev/null &&
		xmap -C "$rt_repo" state "$rt_rev" >"$TRASH/rt.expect" &&
		xmap -C "$TRASH/rt.xmap" state >"$TRASH/rt.actual" &&
		test_cmp "$TRASH/rt.expect" "$TRASH/rt.actual" &&
		xmap -C "$TRASH/rt.xmap" export >"$TRASH/rt.again" &&
		test_cmp "$TRASH/rt.jsonl" "$TRASH/rt.again" &&
		xmap -C "$TRASH/rt.xmap" fsck >/dev/null &&
		git -C "$TRASH/rt.xmap" fsck --strict --no-progress
}

test_expect_success 'setup: a chain of nodes' '
	xmap init repo >/dev/null &&
	make_nodes 5 --edges >five.jsonl &&
	xmap -C repo record --nodes "$TRASH/five.jsonl" >/dev/null
'

test_expect_success 'export writes one JSON object per live node, sorted by UUID' '
	xmap -C repo export >out &&
	test_line_count = 5 out &&
	while read -r line; do
		printf "%s\n" "$line" | test_json_valid || return 1
	done <out &&
	sed "s/^{\"id\":\"\([^\"]*\)\".*/\1/" out >ids &&
	printf "%s\n" $U1 $U2 $U3 $U4 $U5 >expect &&
	test_cmp expect ids
'

test_expect_success 'export keeps every field of the input' '
	xmap -C repo export >out &&
	python3 - five.jsonl out <<-\EOF
	import json, sys
	given = [json.loads(l) for l in open(sys.argv[1])]
	got = [json.loads(l) for l in open(sys.argv[2])]
	for g, o in zip(given, got):
	    assert o.pop("agent") == "anonymous"
	    for e in o.get("edges", []):
	        assert e.pop("kind") == "odometry"
	    for e in g.get("edges", []):
	        e.pop("kind")
	    assert g == o, (g, o)
	EOF
'

test_expect_success 'a live map round-trips to the same state id' '
	roundtrip repo
'

test_expect_success 'a map with tombstones and edges into deleted nodes round-trips' '
	xmap -C repo delete "$U2" "$U4" >/dev/null &&
	printf "{\"id\":\"%s\",\"edges\":[{\"to\":\"%s\",\"kind\":\"merge\"},{\"to\":\"%s\",\"kind\":\"localisation\"}]}\n" \
		"$U6" "$U2" "$U5" >six.jsonl &&
	xmap -C repo record --nodes "$TRASH/six.jsonl" >/dev/null &&
	xmap -C repo export >out &&
	grep -c "^{\"id\":" out >live &&
	echo 4 >expect &&
	test_cmp expect live &&
	tail -n 2 out >tombs &&
	printf "{\"tombstone\":\"%s\"}\n" "$U2" "$U4" >expect &&
	test_cmp expect tombs &&
	roundtrip repo
'

test_expect_success 'an older revision round-trips to its own state id' '
	roundtrip repo HEAD~1 &&
	roundtrip repo HEAD~2 &&
	roundtrip repo main~1
'

# Supersessions are not recorded: export writes the localiser's matches, the superseded
# nodes' content and path memory, and record re-derives the same supersessions from them.
test_expect_success 'setup: views of one place matched, a lesser view superseded' '
	xmap init sup >/dev/null &&
	cat >sup.jsonl <<-EOF &&
	{"id":"$U1","quality":{"vo_inliers":10},"edges":[{"to":"$U3","translation":[1,0,0]}]}
	{"id":"$U2","quality":{"vo_inliers":20}}
	{"id":"$U3","quality":{"vo_inliers":5}}
	{"id":"$U4","edges":[{"to":"$U1","translation":[0,1,0]}]}
	{"id":"$U5","quality":{"vo_inliers":1}}
	{"match":["$U1","$U2"],"score":0.5,"inliers":20,"translation":[0.5,0,0]}
	{"match":["$U3","$U5"],"score":0.25,"inliers":17,"translation":[0,0,2],"rotation":[0.5,0.5,0.5,0.5]}
	{"visit":"$U3","count":3}
	{"visit":"$U3","count":2,"agent":"robot2"}
	EOF
	xmap -C sup record --nodes "$TRASH/sup.jsonl" >/dev/null &&
	xmap -C sup fsck >/dev/null &&
	xmap -C sup show "$U1" >show &&
	grep "^status superseded$" show &&
	grep "^superseded-by $U2 t=\[-0.5,0,0\] q=\[1,0,0,0\]$" show &&
	xmap -C sup show "$U5" >show &&
	grep "^superseded-by $U3 " show
'

test_expect_success 'export writes superseded content, matches once per pair, memory per agent' '
	xmap -C sup export >out &&
	grep -c "^{\"id\":" out >n && echo 5 >expect && test_cmp expect n &&
	grep "^{\"match\":" out >matches &&
	test_line_count = 2 matches &&
	grep "^{\"match\":\[\"$U1\",\"$U2\"\],\"score\":0.5,\"inliers\":20,\"translation\":\[0.5,0,0\]" matches &&
	grep "^{\"match\":\[\"$U3\",\"$U5\"\],\"score\":0.25,\"inliers\":17," matches &&
	grep "^{\"visit\":" out >visits &&
	cat >expect <<-EOF &&
	{"visit":"$U3","agent":"anonymous","count":3}
	{"visit":"$U3","agent":"robot2","count":2}
	EOF
	test_cmp expect visits &&
	! grep "superseded_by" out &&
	roundtrip sup
'

test_expect_success 'a superseded node can be deleted; its survivor stays, and it round-trips' '
	xmap -C sup delete "$U5" >/dev/null &&
	xmap -C sup show "$U5" >show &&
	grep "^status deleted$" show &&
	xmap -C sup export >out &&
	grep "^{\"tombstone\":\"$U5\"}$" out &&
	! grep "$U5\",\"score\|\"$U5\"\],\"score" out &&
	xmap -C sup fsck >/dev/null &&
	roundtrip sup
'

test_expect_success 'a supersession whose survivor was deleted later round-trips' '
	xmap -C sup delete "$U2" >/dev/null &&
	xmap -C sup show "$U1" >show &&
	grep "^status live$" show &&
	xmap -C sup export >out &&
	! grep "^{\"match\":" out &&
	roundtrip sup
'

test_expect_success 'the memory choice re-derives a survivor from the exported visits' '
	xmap init --choice memory mem >/dev/null &&
	cat >mem.jsonl <<-EOF &&
	{"id":"$U1"}
	{"id":"$U2"}
	{"match":["$U1","$U2"],"score":0.5,"inliers":20}
	{"visit":"$U1","count":4}
	EOF
	xmap -C mem record --nodes "$TRASH/mem.jsonl" >/dev/null &&
	xmap -C mem show "$U2" >show &&
	grep "^superseded-by $U1 " show &&
	roundtrip mem HEAD --choice memory &&
	xmap -C mem export >out &&
	rm -rf other && xmap init other >/dev/null &&
	xmap -C other record --nodes "$TRASH/out" >/dev/null &&
	test "$(xmap -C other state)" != "$(xmap -C mem state)" &&
	xmap -C other show "$U1" >show &&
	grep "^superseded-by $U2 " show
'

test_expect_success 'export --format dot re-attaches a superseded node'"'"'s edges to its survivor' '
	xmap init drawn >/dev/null &&
	cat >dot.jsonl <<-EOF &&
	{"id":"$U1","quality":{"vo_inliers":10},"edges":[{"to":"$U3","translation":[1,0,0]}]}
	{"id":"$U2","quality":{"vo_inliers":20}}
	{"id":"$U3"}
	{"id":"$U4","edges":[{"to":"$U1","translation":[0,1,0]}]}
	{"match":["$U1","$U2"],"score":0.5,"inliers":20}
	EOF
	xmap -C drawn record --nodes "$TRASH/dot.jsonl" >/dev/null &&
	xmap -C drawn export --format dot >graph &&
	! grep "^  \"$U1\"" graph &&
	grep "^  \"$U2\" -> \"$U3\" \[label=\"odometry\",style=dashed\];$" graph &&
	grep "^  \"$U4\" -> \"$U2\" \[label=\"odometry\",style=dashed\];$" graph &&
	grep -c " -> " graph >edges && echo 2 >expect && test_cmp expect edges
'

test_expect_success 'every field, odd numbers and text round-trip' '
	xmap init rich >/dev/null &&
	cat >rich.jsonl <<-EOF &&
	{"id":"$U1","agent":"robot.A-1","t":0.1,"product":"cam \"front\" \\\\ é ✓","quality":{"z":0.3,"a_1":-0.0,"m":1e300,"tiny":5e-324},"descriptors":{"kind":"brief-32","bytes":2,"data":"AAECAwQF"},"keypoints":[[0.1,-0.0],[3.5,4],[1e-7,2]],"landmarks":[[1,2,3],[4.25,-5,6e10]],"landmark_index":[0,2]}
	{"id":"$U2","t":-12345.678,"edges":[{"to":"$U1","kind":"localisation","translation":[0.1,0.2,-0.0],"rotation":[0,0,-1,0],"covariance":[1,0.5,0,0,0,0, 0.5,2,0,0,0,0, 0,0,3,0,0,0, 0,0,0,4,0,0, 0,0,0,0,5,0, 0,0,0,0,0,6]},{"to":"$U1","kind":"merge","rotation":[0.7071067811865476,0,0.7071067811865476,0]}]}
	{"id":"$U3","descriptors":{"bytes":1024,"data":"$(head -c 2048 /dev/zero | tr "\0" "\377" | base64 -w 0)"},"keypoints":[[1,1],[2,2]],"landmarks":[[0,0,0],[1,1,1]]}
	EOF
	xmap -C rich record --nodes "$TRASH/rich.jsonl" >/dev/null &&
	xmap -C rich fsck >/dev/null &&
	roundtrip rich
'

test_expect_success 'export normalises what it is given: -0 and the quaternion sign' '
	xmap -C rich export >out &&
	grep "\"id\":\"$U2\"" out >line &&
	grep "\"translation\":\[0.1,0.2,0\],\"rotation\":\[0,0,1,0\]" line &&
	! grep -e "-0[],]" line
'

test_expect_success 'a larger map with many deletions round-trips, in every fan-out' '
	xmap init --fanout 1 big >/dev/null &&
	make_nodes 150 --edges >big.jsonl &&
	xmap -C big record --nodes "$TRASH/big.jsonl" >/dev/null &&
	xmap -C big delete $(for i in $(seq 3 7 150); do uuid $i && echo; done) >/dev/null &&
	make_nodes 20 a0000000 --edges >more.jsonl &&
	xmap -C big record --nodes "$TRASH/more.jsonl" >/dev/null &&
	roundtrip big HEAD --fanout 1 &&
	xmap -C big export >one.jsonl &&
	for f in 0 2 3; do
		rm -rf f$f && xmap init --fanout $f f$f >/dev/null &&
		xmap -C f$f record --nodes "$TRASH/one.jsonl" >/dev/null &&
		xmap -C f$f export >again &&
		test_cmp one.jsonl again || return 1
	done &&
	test "$(xmap -C f0 state)" != "$(xmap -C f3 state)"
'

test_expect_success 'export of an empty map is empty' '
	xmap init empty >/dev/null &&
	xmap -C empty export >out &&
	test_must_be_empty out &&
	xmap -C repo export $(git -C repo rev-list --max-parents=0 HEAD) >out &&
	test_must_be_empty out
'

test_expect_success 'export -o FILE writes the same as stdout, and leaves no temporary file' '
	xmap -C repo export >expect &&
	xmap -C repo export -o "$TRASH/file.jsonl" >out &&
	test_must_be_empty out &&
	test_cmp expect file.jsonl &&
	! test -e file.jsonl.tmp &&
	xmap -C repo export --output "$TRASH/file2.jsonl" &&
	test_cmp expect file2.jsonl &&
	xmap -C repo export -o - >stdout &&
	test_cmp expect stdout
'

test_expect_success 'export -o replaces an existing file' '
	echo old >replace.jsonl &&
	xmap -C repo export -o "$TRASH/replace.jsonl" &&
	xmap -C repo export >expect &&
	test_cmp expect replace.jsonl
'

test_expect_success 'a failed export leaves no file behind' '
	test_must_fail xmap -C repo export no-such-rev -o "$TRASH/never.jsonl" 2>err &&
	! test -e never.jsonl &&
	! test -e never.jsonl.tmp &&
	test_must_fail --code=1 xmap -C repo export -o "$TRASH/no-such-dir/x.jsonl" 2>err &&
	test_line_count = 1 err &&
	grep "^error: unable to write .*no-such-dir/x.jsonl" err &&
	! test -e no-such-dir
'

# Edges of live nodes into deleted nodes are written too (as in the jsonl export), so
# Graphviz draws the deleted target as an implicit node.
test_expect_success 'export --format dot writes a digraph of the live map' '
	xmap -C repo export --format dot >dot &&
	head -n 1 dot >first &&
	echo "digraph xmap {" >expect &&
	test_cmp expect first &&
	tail -n 1 dot >last &&
	echo "}" >expect &&
	test_cmp expect last &&
	for id in $U1 $U3 $U5 $U6; do
		grep "^  \"$id\"" dot || return 1
	done &&
	! grep "^  \"$U2\" \[" dot &&
	! grep "^  \"$U2\";" dot &&
	! grep "^  \"$U2\" ->" dot &&
	grep "^  \"$U6\" -> \"$U2\" \[label=\"merge\"\];$" dot &&
	grep "^  \"$U6\" -> \"$U5\" \[label=\"localisation\"\];$" dot &&
	grep "^  \"$U3\" \[label=\"cam-0\"\];$" dot &&
	grep -c " -> " dot >edges &&
	xmap -C repo stats >stats &&
	sed -n "s/^edges //p" stats >expect &&
	test_cmp expect edges
'

test_expect_success 'export --format dot -o FILE, and of an older revision' '
	xmap -C repo export --format dot HEAD~2 -o "$TRASH/old.dot" &&
	head -n 1 old.dot | grep "^digraph" &&
	! grep "$U6" old.dot &&
	grep "^  \"$U2\"" old.dot
'

test_expect_success 'export --format jsonl is the default' '
	xmap -C repo export --format jsonl >actual &&
	xmap -C repo export >expect &&
	test_cmp expect actual
'

# BUG (see the report): -C PATH is "run as if started in PATH (as git)", so a relative
# -o FILE should land in PATH. xmap writes it relative to the directory it was started in.
test_expect_success 'a relative -o FILE is relative to -C PATH' '
	git clone -q repo work &&
	xmap -C work export -o relative.jsonl &&
	test -f work/relative.jsonl &&
	! test -e relative.jsonl
'

test_done
