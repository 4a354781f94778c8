#!/usr/bin/env bash
test_description='xmap log (default, --oneline, -n, --json), xmap show of a commit and of a
node (live, deleted, superseded, with matches and path memory, --json), xmap state and xmap
stats'
. "$(dirname "$0")/test-lib.sh"

U1=$(uuid 1) U2=$(uuid 2) U3=$(uuid 3) U4=$(uuid 4) U6=$(uuid 6) U7=$(uuid 7) U8=$(uuid 8)

# The Date: line as git prints it for REV, to check xmap against git.
git_date() { # REPO REV
	git -C "$1" log -1 --format=%cd --date=default "$2"
}

test_expect_success 'setup: a record, a delete and a record by another robot, with pinned dates' '
	xmap init --agent robot-1 repo >/dev/null &&
	make_nodes 2 --edges >two.jsonl &&
	xmap -C repo record -m "first survey" --nodes "$TRASH/two.jsonl" >/dev/null &&
	GIT_COMMITTER_DATE="@1700086400 +0200" xmap -C repo delete "$U1" >/dev/null &&
	make_nodes 1 --start=5 >five.jsonl &&
	GIT_COMMITTER_DATE="@1700172800 -0530" xmap -C repo record --agent robot-2 \
		-m "$(printf "second survey\n\nlights off\nrobot parked")" --nodes "$TRASH/five.jsonl" >/dev/null &&
	C0=$(git -C repo rev-parse HEAD~3) &&
	C1=$(git -C repo rev-parse HEAD~2) &&
	C2=$(git -C repo rev-parse HEAD~1) &&
	C3=$(git -C repo rev-parse HEAD) &&
	S1=$(git -C repo rev-parse HEAD~2^{tree}) &&
	S2=$(git -C repo rev-parse HEAD~1^{tree})
'

test_expect_success 'log prints every patch, newest first, in the default format' '
	xmap -C repo log >actual &&
	cat >expect <<-EOF &&
	commit $C3
	Agent:  robot-2
	Date:   $(git_date repo $C3)

	    second survey

	    lights off
	    robot parked

	    1 inserted, 0 deleted

	commit $C2
	Agent:  robot-1
	Date:   $(git_date repo $C2)

	    delete 1 node

	    0 inserted, 1 deleted

	commit $C1
	Agent:  robot-1
	Date:   $(git_date repo $C1)

	    first survey

	    2 inserted, 0 deleted

	commit $C0
	Agent:  xmap
	Date:   Thu Jan 1 00:00:00 1970 +0000

	    init
	EOF
	test_cmp expect actual
'

test_expect_success 'log dates are what the environment pinned, with their offsets' '
	xmap -C repo log >log &&
	grep "^Date:   Tue Nov 14 22:13:20 2023 +0000$" log &&
	grep "^Date:   Thu Nov 16 00:13:20 2023 +0200$" log &&
	grep "^Date:   Thu Nov 16 16:43:20 2023 -0530$" log
'

test_expect_success 'log --oneline' '
	xmap -C repo log --oneline >actual &&
	cat >expect <<-EOF &&
	$(git -C repo rev-parse --short=12 $C3) second survey
	$(git -C repo rev-parse --short=12 $C2) delete 1 node
	$(git -C repo rev-parse --short=12 $C1) first survey
	$(git -C repo rev-parse --short=12 $C0) init
	EOF
	test_cmp expect actual &&
	git -C repo log --format="%h %s" --abbrev=12 >git-oneline &&
	test_cmp git-oneline actual
'

test_expect_success 'log -n N and --max-count N limit the output' '
	xmap -C repo log --oneline -n 2 >actual &&
	xmap -C repo log --oneline >all &&
	head -n 2 all >expect &&
	test_cmp expect actual &&
	xmap -C repo log --oneline --max-count 1 >actual &&
	head -n 1 all >expect &&
	test_cmp expect actual &&
	xmap -C repo log -n 1 >actual &&
	xmap -C repo log >full &&
	head -n 10 full >expect &&
	test_cmp expect actual &&
	xmap -C repo log -n 0 >actual &&
	test_must_be_empty actual
'

test_expect_success 'log REV starts at REV' '
	xmap -C repo log --oneline HEAD~2 >actual &&
	xmap -C repo log --oneline >all &&
	tail -n 2 all >expect &&
	test_cmp expect actual &&
	xmap -C repo log --oneline $C1 >actual &&
	test_cmp expect actual &&
	xmap -C repo log --oneline main >actual &&
	test_cmp all actual
'

test_expect_success 'log --json is one array of the documented objects' '
	xmap -C repo log --json >out &&
	test_json_valid out &&
	test_line_count = 1 out &&
	python3 - out "$C0" "$C1" "$C2" "$C3" <<-\EOF
	import json, subprocess, sys
	log = json.load(open(sys.argv[1]))
	c0, c1, c2, c3 = sys.argv[2:]
	assert [e["commit"] for e in log] == [c3, c2, c1, c0], log
	for e in log:
	    assert sorted(e) == ["agent", "commit", "deleted", "inserted", "message", "parents",
	                         "state", "time"], e
	    git = lambda f: subprocess.check_output(
	        ["git", "-C", "repo", "log", "-1", "--format=" + f, e["commit"]], text=True)
	    assert e["state"] == git("%T").strip()
	    assert e["parents"] == git("%P").split()
	    assert e["time"] == int(git("%ct"))
	    assert e["message"] == git("%B")[:-1], (e["message"], git("%B"))
	assert [e["agent"] for e in log] == ["robot-2", "robot-1", "robot-1", "xmap"]
	assert [e["inserted"] for e in log] == [1, 0, 2, 0]
	assert [e["deleted"] for e in log] == [0, 1, 0, 0]
	assert log[3]["parents"] == [] and log[3]["time"] == 0 and log[3]["message"] == "init\n"
	assert log[2]["message"] == "first survey\n\nXmap-Agent: robot-1\nXmap-Inserted: 2\nXmap-Deleted: 0\n"
	EOF
'

test_expect_success 'log --json -n 1' '
	xmap -C repo log --json -n 1 >out &&
	test "$(json_get out "len(j)")" = 1 &&
	test "$(json_get out "j[0][\"commit\"]")" = $C3
'

test_expect_success 'log --json wins over --oneline' '
	xmap -C repo log --json >expect &&
	xmap -C repo log --oneline --json >actual &&
	test_cmp expect actual
'

test_expect_success 'show REV prints the log entry then the node diff' '
	xmap -C repo show HEAD~2 >actual &&
	cat >expect <<-EOF &&
	commit $C1
	Agent:  robot-1
	Date:   Tue Nov 14 22:13:20 2023 +0000

	    first survey

	    2 inserted, 0 deleted

	+ $U1
	+ $U2
	EOF
	test_cmp expect actual &&
	xmap -C repo show $C2 >actual &&
	cat >expect <<-EOF &&
	commit $C2
	Agent:  robot-1
	Date:   Thu Nov 16 00:13:20 2023 +0200

	    delete 1 node

	    0 inserted, 1 deleted

	- $U1
	EOF
	test_cmp expect actual
'

test_expect_success 'show of the root commit has an empty diff' '
	xmap -C repo show $C0 >actual &&
	cat >expect <<-EOF &&
	commit $C0
	Agent:  xmap
	Date:   Thu Jan 1 00:00:00 1970 +0000

	    init

	EOF
	test_cmp expect actual
'

test_expect_success 'show --json of a commit is its log object plus the diff' '
	xmap -C repo show --json $C2 >out &&
	test_json_valid out &&
	xmap -C repo log --json -n 1 $C2 >log &&
	python3 - out log "$U1" <<-\EOF
	import json, sys
	show = json.load(open(sys.argv[1]))
	log = json.load(open(sys.argv[2]))[0]
	diff = show.pop("diff")
	assert show == log, (show, log)
	assert diff == {"inserted": [], "deleted": [sys.argv[3]], "superseded": []}, diff
	EOF
'

test_expect_success 'show UUID of a live node prints its fields' '
	xmap -C repo show "$U2" >actual &&
	cat >expect <<-EOF &&
	id $U2
	status live
	agent robot-1
	t 2.5
	product cam-2
	quality.score 0.2
	descriptors orb 4x1
	keypoints 1
	landmarks 1
	edge odometry $U1 t=[1,0,0] q=[1,0,0,0]
	EOF
	test_cmp expect actual
'

test_expect_success 'show UUID of a node with only edges' '
	printf "{\"id\":\"%s\",\"edges\":[{\"to\":\"%s\",\"kind\":\"merge\",\"translation\":[0.5,-2,3],\"rotation\":[0,0,0,1]},{\"to\":\"%s\",\"kind\":\"localisation\"}]}\n" \
		"$U3" "$U1" "$U2" >three.jsonl &&
	xmap -C repo record --nodes "$TRASH/three.jsonl" >/dev/null &&
	xmap -C repo show "$U3" >actual &&
	cat >expect <<-EOF &&
	id $U3
	status live
	agent robot-1
	keypoints 0
	landmarks 0
	edge merge $U1 t=[0.5,-2,3] q=[0,0,0,1]
	edge localisation $U2 t=[0,0,0] q=[1,0,0,0]
	EOF
	test_cmp expect actual
'

# U2's one edge is to U1, deleted since: it drops out of the live map.
test_expect_success 'show UUID --json of a live node is its JSON line plus status and live edges' '
	xmap -C repo show --json "$U2" >out &&
	test_json_valid out &&
	xmap -C repo export >export.jsonl &&
	grep "\"id\":\"$U2\"" export.jsonl >line &&
	python3 - out line <<-\EOF
	import json, sys
	show = json.load(open(sys.argv[1]))
	line = json.load(open(sys.argv[2]))
	assert show.pop("status") == "live"
	assert show.pop("live_edges") == [], show
	assert show == line, (show, line)
	EOF
'

test_expect_success 'show UUID of a deleted node, and --json' '
	xmap -C repo delete "$U3" >/dev/null &&
	xmap -C repo show "$U3" >actual &&
	printf "id %s\nstatus deleted\n" "$U3" >expect &&
	test_cmp expect actual &&
	xmap -C repo show --json "$U3" >out &&
	test_json_valid out &&
	python3 -c "
import json, sys
j = json.load(open(\"out\"))
assert j == {\"id\": \"$U3\", \"status\": \"deleted\"}, j
"
'

# The pose of a match line is the greater id's pose in the smaller id's frame; a supersession
# record holds the superseded node's pose in its survivor's frame. So the record is the inverse
# of the match pose when the greater id survives, and the match pose itself when the smaller
# does. inverse(R, t) = (R^-1, -R^-1 t); q=[0.5,0.5,0.5,0.5] turns x to y, y to z, z to x, so
# for t=[1,2,3] the inverse is q=[0.5,-0.5,-0.5,-0.5], t=-[2,3,1].
inverse_pose() { # JSON-POSE: prints the inverse, as JSON
	python3 -c '
import json, sys
p = json.loads(sys.argv[1])
w, x, y, z = p["rotation"]
def mul(a, b):
    return (a[0]*b[0] - a[1]*b[1] - a[2]*b[2] - a[3]*b[3], a[0]*b[1] + a[1]*b[0] + a[2]*b[3] - a[3]*b[2],
            a[0]*b[2] - a[1]*b[3] + a[2]*b[0] + a[3]*b[1], a[0]*b[3] + a[1]*b[2] - a[2]*b[1] + a[3]*b[0])
c = (w, -x, -y, -z)
t = mul(mul(c, (0,) + tuple(p["translation"])), (w, x, y, z))[1:]
print(json.dumps({"translation": [-v + 0.0 for v in t], "rotation": list(c)}))
' "$1"
}

test_expect_success 'setup: U7 superseded by U8 and U6 by U4 through match lines, visits of U8' '
	cat >sup.jsonl <<-EOF &&
	{"id":"$U7","quality":{"vo_inliers":10}}
	{"id":"$U8","quality":{"vo_inliers":20}}
	{"id":"$U4","quality":{"vo_inliers":20}}
	{"id":"$U6","quality":{"vo_inliers":10}}
	{"match":["$U7","$U8"],"score":0.5,"inliers":12,"translation":[1,2,3],"rotation":[0.5,0.5,0.5,0.5]}
	{"match":["$U4","$U6"],"score":0.25,"inliers":9,"translation":[0.5,-2,3],"rotation":[0,0,0,1]}
	{"visit":"$U8","count":3}
	{"visit":"$U8","count":2,"agent":"robot-2"}
	EOF
	xmap -C repo record --nodes "$TRASH/sup.jsonl" >/dev/null &&
	xmap -C repo fsck >/dev/null
'

test_expect_success 'show UUID of a node superseded by a greater id: the inverse of the match pose' '
	xmap -C repo show "$U7" >actual &&
	cat >expect <<-EOF &&
	id $U7
	status superseded
	superseded-by $U8 t=[-2,-3,-1] q=[0.5,-0.5,-0.5,-0.5]
	agent robot-1
	quality.vo_inliers 10
	keypoints 0
	landmarks 0
	match $U8 score 0.5000 inliers 12
	EOF
	test_cmp expect actual &&
	xmap -C repo show --json "$U7" >out &&
	test_json_valid out &&
	test "$(json_get out "j[\"status\"]")" = superseded &&
	test "$(json_get out "j[\"superseded_by\"]")" = "$U8" &&
	inverse_pose "{\"translation\":[1,2,3],\"rotation\":[0.5,0.5,0.5,0.5]}" >pose &&
	python3 - pose out <<-\EOF &&
	import json, sys
	want = json.load(open(sys.argv[1]))
	got = json.load(open(sys.argv[2]))["superseded_pose"]
	for k in ("translation", "rotation"):
	    assert len(got[k]) == len(want[k]), (got, want)
	    assert all(abs(a - b) < 1e-12 for a, b in zip(got[k], want[k])), (got, want)
	EOF
	test "$(json_get out "j[\"matches\"]")" = "[{\"inliers\": 12, \"node\": \"$U8\", \"score\": 0.5}]"
'

test_expect_success 'show UUID of a node superseded by a smaller id: the match pose itself' '
	xmap -C repo show "$U6" >actual &&
	cat >expect <<-EOF &&
	id $U6
	status superseded
	superseded-by $U4 t=[0.5,-2,3] q=[0,0,0,1]
	agent robot-1
	quality.vo_inliers 10
	keypoints 0
	landmarks 0
	match $U4 score 0.2500 inliers 9
	EOF
	test_cmp expect actual &&
	xmap -C repo show --json "$U6" >out &&
	test "$(json_get out "j[\"superseded_by\"]")" = "$U4" &&
	test "$(json_get out "j[\"superseded_pose\"]")" = "{\"rotation\": [0, 0, 0, 1], \"translation\": [0.5, -2, 3]}"
'

test_expect_success 'show UUID --json of a superseded node holds its content as export writes it' '
	xmap -C repo show --json "$U7" >out &&
	xmap -C repo export >export.jsonl &&
	grep "\"id\":\"$U7\"" export.jsonl >line &&
	python3 - out line <<-\EOF
	import json, sys
	show = json.load(open(sys.argv[1]))
	line = json.load(open(sys.argv[2]))
	for k in ("status", "superseded_by", "superseded_pose", "matches"):
	    show.pop(k)
	assert show == line, (show, line)
	EOF
'

test_expect_success 'show UUID of a survivor lists its matches and its path memory per agent' '
	xmap -C repo show "$U8" >actual &&
	cat >expect <<-EOF &&
	id $U8
	status live
	agent robot-1
	quality.vo_inliers 20
	keypoints 0
	landmarks 0
	match $U7 score 0.5000 inliers 12
	memory robot-1 3
	memory robot-2 2
	EOF
	test_cmp expect actual &&
	xmap -C repo show --json "$U8" >out &&
	test "$(json_get out "j[\"status\"]")" = live &&
	test "$(json_get out "j[\"matches\"]")" = "[{\"inliers\": 12, \"node\": \"$U7\", \"score\": 0.5}]" &&
	test "$(json_get out "j[\"memory\"]")" = "{\"robot-1\": 3, \"robot-2\": 2}" &&
	xmap -C repo show "$U4" >show &&
	grep "^match $U6 score 0.2500 inliers 9$" show &&
	! grep "^memory " show
'

test_expect_success 'state prints the tree of a revision in full' '
	for rev in HEAD HEAD~1 HEAD~3 main $C1 $(git -C repo rev-parse --short $C2) refs/heads/main; do
		git -C repo rev-parse "$rev^{tree}" >expect &&
		xmap -C repo state "$rev" >actual &&
		test_cmp expect actual || return 1
	done &&
	xmap -C repo state >actual &&
	git -C repo rev-parse HEAD^{tree} >expect &&
	test_cmp expect actual
'

# nodes: U2, U5, U4, U8 (U3 has an edge but is deleted); tombstones: U1, U3 deleted, U6, U7
# superseded; bytes: node and tombstone blobs only, not superseded content, matches or memory.
test_expect_success 'stats prints the counts of the summary' '
	git -C repo ls-tree -r -l HEAD nodes tombstones >blobs &&
	bytes=$(awk "{ s += \$4 } END { print s }" blobs) &&
	git -C repo ls-tree -r -l HEAD superseded matches memory >others &&
	test_line_count = 7 others &&
	xmap -C repo stats >actual &&
	cat >expect <<-EOF &&
	state $(git -C repo rev-parse HEAD^{tree})
	nodes 4
	edges 1
	tombstones 4
	bytes $bytes
	EOF
	test_cmp expect actual
'

test_expect_success 'stats REV' '
	xmap -C repo stats $C1 >actual &&
	git -C repo ls-tree -r -l $C1 nodes >blobs &&
	bytes=$(awk "{ s += \$4 } END { print s }" blobs) &&
	cat >expect <<-EOF &&
	state $S1
	nodes 2
	edges 1
	tombstones 0
	bytes $bytes
	EOF
	test_cmp expect actual &&
	xmap -C repo stats $C2 >actual &&
	grep "^state $S2$" actual &&
	grep "^nodes 1$" actual &&
	grep "^edges 1$" actual &&
	grep "^tombstones 1$" actual
'

test_expect_success 'stats --json' '
	xmap -C repo stats --json >out &&
	test_json_valid out &&
	xmap -C repo stats >text &&
	python3 - out text <<-\EOF
	import json, sys
	j = json.load(open(sys.argv[1]))
	text = dict(l.split() for l in open(sys.argv[2]))
	assert sorted(j) == ["bytes", "edges", "nodes", "state", "tombstones"], j
	assert j["state"] == text["state"]
	for k in ("nodes", "edges", "tombstones", "bytes"):
	    assert j[k] == int(text[k]), k
	EOF
'

# The live map re-attaches a superseded node's out-edges to its survivor and follows edges into
# it, composing the poses: U1 is U2's view of one place, 0.5 m along x (the match pose).
test_expect_success 'show of a live node lists its live-map edges, poses composed' '
	xmap init live >/dev/null &&
	cat >live.jsonl <<-EOF &&
	{"id":"$U1","quality":{"vo_inliers":10},"edges":[{"to":"$U3","translation":[1,0,0]}]}
	{"id":"$U2","quality":{"vo_inliers":20}}
	{"id":"$U3"}
	{"id":"$U4","edges":[{"to":"$U1","translation":[0,1,0]}]}
	{"match":["$U1","$U2"],"score":0.5,"inliers":20,"translation":[0.5,0,0]}
	EOF
	xmap -C live record --nodes "$TRASH/live.jsonl" >/dev/null &&
	xmap -C live show "$U2" >show &&
	grep "^live-edge" show >actual &&
	echo "live-edge odometry $U3 t=[0.5,0,0] q=[1,0,0,0] from $U1 target $U3" >expect &&
	test_cmp expect actual &&
	xmap -C live show "$U4" >show &&
	grep "^edge odometry $U1 t=\[0,1,0\]" show &&
	grep "^live-edge" show >actual &&
	echo "live-edge odometry $U2 t=[0.5,1,0] q=[1,0,0,0] from $U4 target $U1" >expect &&
	test_cmp expect actual &&
	xmap -C live show "$U3" >show &&
	! grep "^live-edge" show &&
	xmap -C live show --json "$U2" >out &&
	python3 - out <<-EOF
	import json
	j = json.load(open("out"))
	assert j["live_edges"] == [{"to": "$U3", "kind": "odometry", "translation": [0.5, 0, 0],
	                            "rotation": [1, 0, 0, 0], "from": "$U1", "target": "$U3"}], j["live_edges"]
	EOF
'

test_expect_success 'show --json of a superseded node has no live edges' '
	xmap -C live show --json "$U1" >out &&
	python3 -c "import json; j = json.load(open(\"out\")); assert \"live_edges\" not in j, j"
'

test_done
