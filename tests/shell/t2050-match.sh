#!/usr/bin/env bash
test_description='Γ_M end to end through the CLI with real descriptors: two robots record other
views of the same places; pull (the default policy, match) supersedes the lesser view of each
place and no view of another place, converges in both directions, over a git daemon too, and
among three robots in any order; --policy union keeps every view; under --choice memory the
survivor follows the visits recorded after the merge'
. "$(dirname "$0")/test-lib.sh"

# The daemon this script starts is stopped however the script ends.
daemon_stop() {
	test -f "$TRASH/daemon.pid" && kill "$(cat "$TRASH/daemon.pid")" 2>/dev/null
	rm -f "$TRASH/daemon.pid"
}
trap 'daemon_stop; test_at_exit_' EXIT

# The view of place P by robot1 (a.xmap) is uuid P a0000000, by robot2 (b.xmap) uuid P
# b0000000; c0000000 are their common history.
for p in 1 2 3 4 5 6; do eval "A$p=\$(uuid $p a0000000)"; done
for p in 1 2 3 4 7 8 101; do eval "B$p=\$(uuid $p b0000000)"; done
C21=$(uuid 21 c0000000)

# views FILE PREFIX AGENT [--after UUID] SPEC... [-- FILE PREFIX AGENT ...]: writes to each
# FILE one node per SPEC, PLACE:OFFSET:INLIERS[:L], with id uuid PLACE PREFIX (views.py,
# written by the first test; one python for many files, since python is slow to start).
views() {
	python3 "$TRASH/views.py" "$@"
}

# vo FILE: the quality.vo_inliers line of an xmap show
vo() {
	sed -n "s/^quality\.vo_inliers //p" "$1"
}

test_expect_success 'setup: a generator of views of places' '
	cat >views.py <<-\EOF
	# A place is a strip of 144 ORB-like features: random 32-byte descriptors, keypoints in
	# the image of the place and 3D points; place P >= 100 shares 10 features (40..49) with
	# place P-100, too few to be the same place. A view PLACE:OFFSET:INLIERS[:L] holds the
	# 64 features from OFFSET on, shuffled, with 4 bits of each descriptor flipped, keypoints
	# moved by a small 2D similarity (with 0.5 px of noise), and with :L the landmarks moved
	# by a rigid transform; INLIERS is its quality.vo_inliers. Each view has an odometry edge
	# to the one before it in its file (the first to --after UUID, if given). The generators
	# are seeded from the place and from the view, so the data is fixed.
	import base64, json, math, random, sys, zlib

	def place(p):
	    r = random.Random(7919 * p + 1)
	    f = [(bytes(r.getrandbits(8) for _ in range(32)), (r.uniform(0, 640), r.uniform(0, 480)),
	          (r.uniform(-10, 10), r.uniform(-3, 3), r.uniform(2, 30))) for _ in range(144)]
	    if p >= 100:
	        f[0:10] = place(p - 100)[40:50]
	    return f

	def view(prefix, agent, spec, prev):
	    s = spec.split(":")
	    p, offset, inliers = int(s[0]), int(s[1]), float(s[2])
	    feats = place(p)[offset:offset + 64]
	    r = random.Random(zlib.crc32((prefix + "/" + spec).encode()))
	    r.shuffle(feats)
	    scale, angle = r.uniform(0.9, 1.1), r.uniform(-0.2, 0.2)
	    c, sn = scale * math.cos(angle), scale * math.sin(angle)
	    tx, ty = r.uniform(-20, 20), r.uniform(-20, 20)
	    yaw = r.uniform(-0.3, 0.3)
	    cy, sy = math.cos(yaw), math.sin(yaw)
	    t = (r.uniform(-2, 2), r.uniform(-0.5, 0.5), r.uniform(-2, 2))
	    data, keypoints, landmarks = bytearray(), [], []
	    for d, (x, y), q in feats:
	        d = bytearray(d)
	        for _ in range(4):
	            b = r.randrange(256)
	            d[b // 8] ^= 1 << (b % 8)
	        data += d
	        keypoints.append([round(c * x - sn * y + tx + r.uniform(-0.5, 0.5), 2),
	                          round(sn * x + c * y + ty + r.uniform(-0.5, 0.5), 2)])
	        X, Y, Z = q[0] - t[0], q[1] - t[1], q[2] - t[2]
	        landmarks.append([round(cy * X - sy * Z, 3), round(Y, 3), round(sy * X + cy * Z, 3)])
	    node = {"id": "%s-0000-4000-8000-%012x" % (prefix, p), "agent": agent, "t": p + 0.5,
	            "quality": {"vo_inliers": inliers},
	            "descriptors": {"kind": "orb", "bytes": 32, "data": base64.b64encode(bytes(data)).decode()},
	            "keypoints": keypoints}
	    if s[3:] == ["L"]:
	        node["landmarks"] = landmarks
	    if prev:
	        node["edges"] = [{"to": prev, "kind": "odometry", "translation": [1, 0, 0]}]
	    return node

	groups, group = [], []
	for a in sys.argv[1:]:
	    if a == "--":
	        groups.append(group)
	        group = []
	    else:
	        group.append(a)
	groups.append(group)
	for g in groups:
	    out, prefix, agent, specs = g[0], g[1], g[2], g[3:]
	    prev = None
	    if specs[:1] == ["--after"]:
	        prev, specs = specs[1], specs[2:]
	    with open(out, "w") as f:
	        for spec in specs:
	            node = view(prefix, agent, spec, prev)
	            prev = node["id"]
	            f.write(json.dumps(node, separators=(",", ":")) + "\n")
	EOF
'

# Robot1 sees places 1..6, robot2 other windows of places 1..4 and places 7, 8 and 101, which
# shares 10 features with place 1. Survivors by vo_inliers: a1 (30 > 20), b2 (40 > 10), a3
# (50 > 30, matched by landmarks), b4 (25 = 25: the greater UUID).
test_expect_success 'setup: two robots with a common history record views of shared places' '
	views common.jsonl c0000000 robot1 20:0:5 21:0:5 \
		-- a.jsonl a0000000 robot1 --after "$C21" 1:0:30 2:0:10 3:0:50:L 4:0:25 5:0:60 6:0:70 \
		-- b.jsonl b0000000 robot2 --after "$C21" 1:32:20 2:32:40 3:40:30:L 4:40:25 7:0:80 8:0:90 101:0:99 &&
	test_line_count = 2 common.jsonl && test_line_count = 6 a.jsonl && test_line_count = 7 b.jsonl &&
	xmap init --agent robot1 a.xmap >/dev/null &&
	xmap -C a.xmap record --nodes "$TRASH/common.jsonl" -m common >/dev/null &&
	git clone --quiet --bare a.xmap b.xmap &&
	git -C b.xmap config xmap.agent robot2 &&
	xmap -C a.xmap record --nodes "$TRASH/a.jsonl" -m "robot1 foray" >/dev/null &&
	xmap -C b.xmap record --nodes "$TRASH/b.jsonl" -m "robot2 foray" >/dev/null &&
	xmap -C a.xmap show "$A3" >show &&
	grep "^descriptors orb 32x64\$" show &&
	grep "^keypoints 64\$" show && grep "^landmarks 64\$" show &&
	grep "^quality.vo_inliers 50\$" show &&
	xmap -C a.xmap show "$A1" >show &&
	grep "^landmarks 0\$" show &&
	grep "^edge odometry $C21 " show &&
	xmap -C a.xmap remote add b ../b.xmap &&
	for copy in a0 a1 a2; do cp -R a.xmap $copy.xmap || return 1; done &&
	cp -R b.xmap b0.xmap
'

test_expect_success 'pull (match by default) supersedes exactly the lesser view of each place' '
	xmap -C a.xmap pull -q b >out &&
	grep "^merged [0-9a-f]\{12\} state [0-9a-f]\{12\}: 7 inserted, 0 deleted; 4 pairs matched, 4 superseded\$" out &&
	git -C a.xmap log -1 --format=%B >msg &&
	grep "^Merge b/main\$" msg &&
	grep "^Xmap-Policy: match\$" msg &&
	grep "^Xmap-Matched: 4\$" msg && grep "^Xmap-Superseded: 4\$" msg &&
	grep "^supersede " msg | sort >actual &&
	sort >expect <<-EOF &&
	supersede $A2 by $B2
	supersede $A4 by $B4
	supersede $B1 by $A1
	supersede $B3 by $A3
	EOF
	test_cmp expect actual &&
	xmap -C a.xmap stats --json >stats &&
	test "$(json_get stats "[j[\"nodes\"], j[\"tombstones\"]]")" = "[11, 4]" &&
	git -C a.xmap ls-tree -r --name-only HEAD superseded >paths &&
	sed "s|.*/||" paths | sort >actual &&
	printf "%s\n" $A2 $A4 $B1 $B3 | sort >expect &&
	test_cmp expect actual &&
	xmap -C a.xmap export >export.jsonl &&
	python3 - export.jsonl >losers <<-\EOF &&
	# The rule, from the exported content and matches: the lesser of each pair by
	# (vo_inliers, UUID).
	import json, sys
	lines = [json.loads(l) for l in open(sys.argv[1])]
	nodes = {l["id"]: l for l in lines if "id" in l}
	pairs = [l["match"] for l in lines if "match" in l]
	assert len(pairs) == 4, pairs
	for a, b in sorted(pairs):
	    print(min((nodes[n]["quality"]["vo_inliers"], n) for n in (a, b))[1])
	EOF
	sort losers >expect &&
	test_cmp expect actual
'

test_expect_success 'the survivor of each pair ranks higher: more vo_inliers, else the greater UUID' '
	for pair in "$A1 $B1" "$B2 $A2" "$A3 $B3" "$B4 $A4"
	do
		set -- $pair &&
		xmap -C a.xmap show "$1" >live &&
		grep "^status live\$" live &&
		xmap -C a.xmap show "$2" >gone &&
		grep "^status superseded\$" gone &&
		grep "^superseded-by $1 " gone &&
		test "$(vo live)" -ge "$(vo gone)" || return 1
	done &&
	test "$(vo live)" = 25 && test "$(vo gone)" = 25
'

test_expect_success 'xmap show of the merge commit lists the match and supersede lines; --json gives them' '
	xmap -C a.xmap show HEAD >show &&
	grep "^Merge: " show &&
	grep "^    match [0-9a-f-]\{36\} [0-9a-f-]\{36\} score 0\.[0-9]\{4\} inliers [0-9]*\$" show >matches &&
	test_line_count = 4 matches &&
	for p in 1 2 3 4
	do
		grep "^    match $(uuid $p a0000000) $(uuid $p b0000000) score " matches || return 1
	done &&
	grep "^    supersede $A2 by $B2\$" show &&
	grep "^    supersede $A4 by $B4\$" show &&
	grep "^    supersede $B1 by $A1\$" show &&
	grep "^    supersede $B3 by $A3\$" show &&
	grep "^~ $A2 $B2\$" show &&
	grep "^~ $A4 $B4\$" show &&
	grep "^+ $B7\$" show &&
	! grep "^+ $B1\$" show &&
	xmap -C a.xmap show --json HEAD >json &&
	python3 - json "$A1 $A2 $A3 $A4" "$A2 $B2 $A4 $B4 $B1 $A1 $B3 $A3" <<-\EOF
	import json, sys
	j = json.load(open(sys.argv[1]))
	m = j["merge"]
	assert m["policy"] == "match", m
	assert sorted(x["ours"] for x in m["matches"]) == sorted(sys.argv[2].split()), m["matches"]
	assert all(x["ours"][8:] == x["theirs"][8:] for x in m["matches"]), m["matches"]
	assert all(x["inliers"] >= 15 and 0 < x["score"] <= 1 for x in m["matches"]), m["matches"]
	s = sys.argv[3].split()
	assert sorted((x["node"], x["by"]) for x in m["superseded"]) == sorted(zip(s[0::2], s[1::2])), m["superseded"]
	assert m["revived"] == [], m
	assert sorted(x["node"] for x in j["diff"]["superseded"]) == sorted(s[0:4:2]), j["diff"]
	EOF
'

test_expect_success 'xmap show UUID of a superseded view says superseded-by, its survivor lists the match' '
	xmap -C a.xmap show "$A2" >show &&
	grep "^status superseded\$" show &&
	grep "^superseded-by $B2 t=\[0,0,0\] q=\[1,0,0,0\]\$" show &&
	grep "^quality.vo_inliers 10\$" show &&
	grep "^match $B2 score 0\.[0-9]\{4\} inliers [0-9]*\$" show &&
	xmap -C a.xmap show "$B2" >show &&
	grep "^status live\$" show &&
	grep "^match $A2 score " show &&
	xmap -C a.xmap show "$A5" >show &&
	grep "^status live\$" show &&
	! grep "^match " show &&
	xmap -C a.xmap show --json "$B3" >json &&
	python3 - json "$A3" <<-\EOF
	# Matched by landmarks: the pose of b3 in a3 is observed, not the identity.
	import json, sys
	j = json.load(open(sys.argv[1]))
	assert j["status"] == "superseded" and j["superseded_by"] == sys.argv[2], j
	assert j["superseded_pose"]["translation"] != [0, 0, 0], j["superseded_pose"]
	assert [m["node"] for m in j["matches"]] == [sys.argv[2]], j["matches"]
	EOF
'

test_expect_success 'views of different places are never matched, near places neither' '
	xmap -C a1.xmap fetch -q b &&
	xmap -C a1.xmap merge --json b/main >json &&
	python3 - json <<-\EOF &&
	# Place 101 shares 10 features with place 1: a candidate that geometry rejects.
	import json, sys
	j = json.load(open(sys.argv[1]))
	assert (j["compared"], j["matched"], len(j["matches"])) == (13, 4, 4), j
	assert j["candidates"] > 4, j
	assert all(m["ours"][8:] == m["theirs"][8:] for m in j["matches"]), j["matches"]
	EOF
	test "$(git -C a1.xmap rev-parse HEAD^{tree})" = "$(xmap -C a.xmap state)" &&
	for id in $A5 $A6 $B7 $B8 $B101
	do
		xmap -C a1.xmap show "$id" >show &&
		grep "^status live\$" show &&
		! grep "^match " show || return 1
	done
'

test_expect_success 'B pulls A over a git daemon: the same state; fsck passes on both' '
	port=$(python3 -c "import socket; s=socket.socket(); s.bind((\"127.0.0.1\", 0)); print(s.getsockname()[1])") &&
	xmap -C b.xmap remote add a "git://127.0.0.1:$port/a0.xmap" &&
	git daemon --reuseaddr --base-path="$TRASH" --export-all \
		--listen=127.0.0.1 --port=$port --pid-file="$TRASH/daemon.pid" --detach &&
	for i in 1 2 3 4 5 6 7 8 9 10; do
		git ls-remote "git://127.0.0.1:$port/a0.xmap" >/dev/null 2>&1 && break
		sleep 0.2
	done &&
	{ xmap -C b.xmap pull -q a >out; pulled=$?; daemon_stop; test $pulled = 0; } &&
	grep "^merged [0-9a-f]\{12\} state [0-9a-f]\{12\}: 6 inserted, 0 deleted; 4 pairs matched, 4 superseded\$" out &&
	test "$(xmap -C b.xmap state)" = "$(xmap -C a.xmap state)" &&
	test "$(git -C b.xmap rev-parse HEAD)" != "$(git -C a.xmap rev-parse HEAD)" &&
	git -C b.xmap log -1 --format=%B >msg &&
	grep "^Merge a/main\$" msg &&
	grep "^supersede " msg >actual &&
	git -C a.xmap log -1 --format=%B >msg &&
	grep "^supersede " msg >expect &&
	test_cmp expect actual &&
	for r in a b
	do
		xmap -C $r.xmap fsck >fsck &&
		echo "components 1" >expect &&
		test_cmp expect fsck &&
		git -C $r.xmap fsck --strict --no-progress || return 1
	done
'

test_expect_success 'pulling again changes nothing; the criss-cross of the two merges keeps the state' '
	before_a=$(git -C a.xmap rev-parse HEAD) && before_b=$(git -C b.xmap rev-parse HEAD) &&
	state=$(xmap -C a.xmap state) &&
	short=$(printf %.12s "$state") &&
	echo "Already up to date." >expect &&
	xmap -C a.xmap pull -q ../b0.xmap >out &&
	test_cmp expect out &&
	xmap -C b.xmap pull -q ../a0.xmap >out &&
	test_cmp expect out &&
	test "$(git -C a.xmap rev-parse HEAD)" = "$before_a" &&
	test "$(git -C b.xmap rev-parse HEAD)" = "$before_b" &&
	xmap -C a.xmap pull -q b >out &&
	grep "^merged [0-9a-f]\{12\} state $short: 0 inserted, 0 deleted\$" out &&
	test "$(xmap -C a.xmap state)" = "$state" &&
	xmap -C b.xmap pull -q ../a.xmap >out &&
	grep "^fast-forward to [0-9a-f]\{12\} state $short\$" out &&
	xmap -C a.xmap pull -q b >out &&
	test_cmp expect out &&
	xmap -C a.xmap fsck >/dev/null
'

test_expect_success '--policy union keeps both views of every place live' '
	xmap -C a2.xmap pull -q --policy union ../b0.xmap >out &&
	grep "^merged [0-9a-f]\{12\} state [0-9a-f]\{12\}: 7 inserted, 0 deleted\$" out &&
	git -C a2.xmap log -1 --format=%B >msg &&
	grep "^Xmap-Policy: union\$" msg &&
	! grep "^match " msg && ! grep "^supersede " msg &&
	xmap -C a2.xmap stats --json >stats &&
	test "$(json_get stats "[j[\"nodes\"], j[\"tombstones\"]]")" = "[15, 0]" &&
	for id in $A1 $A2 $A3 $A4 $B1 $B2 $B3 $B4
	do
		xmap -C a2.xmap show "$id" >show &&
		grep "^status live\$" show &&
		! grep "^match " show || return 1
	done &&
	test "$(xmap -C a2.xmap state)" != "$(xmap -C a.xmap state)" &&
	xmap -C a2.xmap fsck >fsck &&
	echo "components 1" >expect &&
	test_cmp expect fsck
'

# Three robots from one root: place 30 seen by p (50), q (40) and r (30) at offsets 0, 40
# and 80 of its strip, so p~q and q~r but not p~r; place 31 by all three, overlapping enough
# that every pair matches, q best; places 32..34 by one robot each.
P30=$(uuid 30 d0000000) Q30=$(uuid 30 e0000000) R30=$(uuid 30 f0000000)
P31=$(uuid 31 d0000000) Q31=$(uuid 31 e0000000) R31=$(uuid 31 f0000000)

test_expect_success 'setup: three robots with views of shared places' '
	views p.jsonl d0000000 robot-p 30:0:50 31:0:10 32:0:1 \
		-- q.jsonl e0000000 robot-q 30:40:40 31:16:90 33:0:1 \
		-- r.jsonl f0000000 robot-r 30:80:30 31:32:20:L 34:0:1 &&
	xmap init --agent robot-p p.xmap >/dev/null &&
	git clone --quiet --bare p.xmap q.xmap && git -C q.xmap config xmap.agent robot-q &&
	git clone --quiet --bare p.xmap r.xmap && git -C r.xmap config xmap.agent robot-r &&
	for r in p q r
	do
		xmap -C $r.xmap record --nodes "$TRASH/$r.jsonl" >/dev/null &&
		cp -R $r.xmap $r-2.xmap || return 1
	done
'

test_expect_success 'a 3-robot exchange in two different orders converges to one state id' '
	xmap -C p.xmap pull -q ../q.xmap >out &&
	grep "; 2 pairs matched, 2 superseded\$" out &&
	xmap -C p.xmap pull -q ../r.xmap >out &&
	grep "; 3 pairs matched, " out &&
	xmap -C q.xmap pull -q ../p.xmap >/dev/null &&
	xmap -C r.xmap pull -q ../p.xmap >/dev/null &&
	xmap -C r-2.xmap pull -q ../q-2.xmap >out &&
	grep "; 2 pairs matched, 2 superseded\$" out &&
	xmap -C r-2.xmap pull -q ../p-2.xmap >/dev/null &&
	xmap -C p-2.xmap pull -q ../r-2.xmap >/dev/null &&
	xmap -C q-2.xmap pull -q ../r-2.xmap >/dev/null &&
	for r in p q r p-2 q-2 r-2
	do
		xmap -C $r.xmap state || return 1
	done >states &&
	sort -u states >distinct &&
	test_line_count = 1 distinct &&
	test "$(git -C p.xmap rev-parse HEAD)" != "$(git -C r-2.xmap rev-parse HEAD)" &&
	xmap -C p.xmap fsck >/dev/null && xmap -C r-2.xmap fsck >/dev/null &&
	xmap -C p.xmap show "$P30" >show &&
	grep "^status live\$" show &&
	xmap -C p.xmap show "$Q30" >show &&
	grep "^superseded-by $P30 " show &&
	xmap -C r-2.xmap show "$R30" >show &&
	grep "^superseded-by $Q30 " show &&
	grep "^match " show >matches &&
	test_line_count = 1 matches &&
	grep "^match $Q30 " matches &&
	xmap -C q-2.xmap show "$P31" >show &&
	grep "^superseded-by $Q31 " show &&
	xmap -C q-2.xmap show "$R31" >show &&
	grep "^superseded-by $Q31 " show &&
	xmap -C q-2.xmap stats --json >stats &&
	test "$(json_get stats "[j[\"nodes\"], j[\"tombstones\"]]")" = "[5, 4]"
'

# Under --choice memory the survivor is the view visited most; views never visited tie, and
# the greater UUID (robot-n's) wins, whatever vo_inliers says.
M40=$(uuid 40 d0000000) N40=$(uuid 40 e0000000)

test_expect_success 'setup: two robots whose fleet chooses by path memory' '
	xmap init --choice memory --agent robot-m m.xmap >/dev/null &&
	{ printf "xmap-format 1\nfanout 2\nchoice memory\n" && format_tail; } >expect &&
	git -C m.xmap show main:format >actual &&
	test_cmp expect actual &&
	git clone --quiet --bare m.xmap n.xmap && git -C n.xmap config xmap.agent robot-n &&
	views m.jsonl d0000000 robot-m 40:0:90 41:0:1 -- n.jsonl e0000000 robot-n 40:32:10 42:0:1 &&
	xmap -C m.xmap record --nodes "$TRASH/m.jsonl" >/dev/null &&
	xmap -C n.xmap record --nodes "$TRASH/n.jsonl" >/dev/null &&
	cp -R n.xmap n0.xmap
'

test_expect_success 'with --choice memory, a merge or pull with another --choice is refused' '
	git -C m.xmap fetch --quiet "$TRASH/n.xmap" main:refs/remotes/n/main &&
	repo_snapshot m.xmap before &&
	test_must_fail --code=1 xmap -C m.xmap merge --choice inliers n/main >out 2>err &&
	test_must_be_empty out &&
	echo "error: this map chooses by memory (fixed when it was made); a fleet must use one choice policy" >expect &&
	test_cmp expect err &&
	test_repo_unchanged m.xmap before &&
	rm -f m.xmap/FETCH_HEAD &&
	test_must_fail --code=1 xmap -C m.xmap pull -q --choice appearance ../n.xmap >out 2>err &&
	test_must_be_empty out &&
	test_cmp expect err &&
	test_repo_unchanged m.xmap before &&
	! test -e m.xmap/FETCH_HEAD
'

test_expect_success 'with --choice memory, visits recorded after the merge flip the survivor' '
	xmap -C m.xmap pull -q --choice memory ../n.xmap >out &&
	grep "; 1 pairs matched, 1 superseded\$" out &&
	xmap -C m.xmap show "$M40" >show &&
	grep "^superseded-by $N40 " show &&
	echo "{\"visit\":\"$M40\",\"count\":3}" >visit.jsonl &&
	xmap -C m.xmap record --nodes "$TRASH/visit.jsonl" >/dev/null &&
	xmap -C m.xmap show "$M40" >show &&
	grep "^status live\$" show &&
	grep "^memory robot-m 3\$" show &&
	xmap -C m.xmap show "$N40" >show &&
	grep "^status superseded\$" show &&
	grep "^superseded-by $M40 " show &&
	xmap -C m.xmap fsck >/dev/null &&
	printf "{\"visit\":\"%s\",\"count\":2}\n{\"visit\":\"%s\",\"count\":2,\"agent\":\"robot-9\"}\n" "$N40" "$N40" >visit.jsonl &&
	xmap -C n.xmap record --nodes "$TRASH/visit.jsonl" >/dev/null &&
	xmap -C m.xmap pull -q ../n.xmap >flip.out &&
	git -C m.xmap log -1 --format=%B >msg &&
	grep "^supersede $M40 by $N40\$" msg &&
	grep "^revive $N40\$" msg &&
	grep "^Xmap-Superseded: 1\$" msg &&
	xmap -C m.xmap show "$N40" >show &&
	grep "^status live\$" show &&
	grep "^memory robot-9 2\$" show && grep "^memory robot-n 2\$" show &&
	xmap -C m.xmap show "$M40" >show &&
	grep "^superseded-by $N40 " show &&
	xmap -C m.xmap fsck >/dev/null &&
	xmap -C n.xmap pull -q ../m.xmap >/dev/null &&
	test "$(xmap -C n.xmap state)" = "$(xmap -C m.xmap state)" &&
	xmap -C n.xmap fsck >/dev/null
'

# The localiser did not run (neither side brought content the other lacked), but path memory
# re-ranked a matched pair: the line says what was decided (xmap-merge(1)).
test_expect_success 'with --choice memory, the merge line of a flip names its decisions' '
	grep "^merged [0-9a-f]\{12\} state [0-9a-f]\{12\}: 0 inserted, 0 deleted; 0 pairs matched, 1 superseded, 1 revived\$" flip.out
'

test_expect_success 'with --choice memory, a robot that merges later gets the same survivor' '
	xmap -C n0.xmap pull -q ../m.xmap >out &&
	grep "^fast-forward " out &&
	test "$(xmap -C n0.xmap state)" = "$(xmap -C m.xmap state)" &&
	xmap -C n0.xmap show "$M40" >show &&
	grep "^superseded-by $N40 " show &&
	xmap -C n0.xmap fsck >/dev/null
'

test_done
