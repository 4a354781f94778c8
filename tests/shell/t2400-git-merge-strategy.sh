#!/usr/bin/env bash
test_description='git merge -s xmap and git pull -s xmap in a work-tree clone: the merge git
commits has the state xmap merge and xmap pull give, the index and work tree hold it, and a
merge the strategy cannot make changes nothing'
. "$(dirname "$0")/test-lib.sh"

# git finds git-merge-xmap on PATH; the build puts it beside xmap.
PATH=$(dirname "$XMAP"):$PATH
export PATH

# work_clone URL DIR: a git clone with a work tree, an identity for git's merge commits, and
# pull.rebase=false (git 2.27+ will not pull divergent branches without being told how).
work_clone() {
	git clone --quiet "$1" "$2" &&
		git -C "$2" config user.name "W Orker" &&
		git -C "$2" config user.email worker@example.com &&
		git -C "$2" config pull.rebase false
}

# test_work_tree_is_head DIR: the index and the work tree hold exactly HEAD's tree.
test_work_tree_is_head() {
	git -C "$1" status --porcelain --untracked-files=all >status &&
		test_must_be_empty status &&
		git -C "$1" diff-index --quiet --cached HEAD -- &&
		test "$(git -C "$1" write-tree)" = "$(git -C "$1" rev-parse HEAD^{tree})"
}

# work_snapshot DIR FILE: what a refused merge must leave as it was.
work_snapshot() {
	{
		echo "HEAD $(git -C "$1" rev-parse HEAD)" &&
			git -C "$1" ls-files --stage &&
			git -C "$1" status --porcelain --untracked-files=all &&
			(cd "$1" && find . -path ./.git -prune -o -type f -print | LC_ALL=C sort)
	} >"$2"
}

test_expect_success 'setup: a central repository, robots with divergent patches' '
	test -x "$(dirname "$XMAP")/git-merge-xmap" &&
	xmap init --agent robot1 r1.xmap >/dev/null &&
	make_nodes 4 a0000000 --edges --agent=robot1 >common.jsonl &&
	xmap -C r1.xmap record --nodes "$TRASH/common.jsonl" -m common >/dev/null &&
	git clone --quiet --bare r1.xmap central.git &&
	xmap clone -q central.git r2.xmap &&
	git -C r2.xmap config xmap.agent robot2 &&
	xmap clone -q central.git r3.xmap &&
	git -C r3.xmap config xmap.agent robot3 &&
	make_nodes 3 b0000000 --agent=robot1 >a1.jsonl &&
	{ cat a1.jsonl && echo "{\"delete\":\"$(uuid 1 a0000000)\"}"; } >r1-patch.jsonl &&
	xmap -C r1.xmap record --nodes "$TRASH/r1-patch.jsonl" -m "robot1 foray" >/dev/null &&
	xmap -C r1.xmap remote add origin "$TRASH/central.git" &&
	xmap -C r1.xmap push -q origin &&
	make_nodes 2 c0000000 --agent=robot2 >c.jsonl &&
	{ cat c.jsonl && echo "{\"delete\":\"$(uuid 2 a0000000)\"}"; } >r2-patch.jsonl &&
	xmap -C r2.xmap record --nodes "$TRASH/r2-patch.jsonl" -m "robot2 foray" >/dev/null &&
	make_nodes 2 d0000000 --agent=robot3 >r3-patch.jsonl &&
	xmap -C r3.xmap record --nodes "$TRASH/r3-patch.jsonl" -m "robot3 foray" >/dev/null
'

test_expect_success 'git-merge-xmap -h prints usage and exits 0' '
	git-merge-xmap -h >out 2>err &&
	test_must_be_empty err &&
	grep "^usage: git-merge-xmap " out
'

test_expect_success 'git merge -s xmap commits the state xmap merge makes' '
	work_clone central.git work &&
	git -C work fetch --quiet "$TRASH/r2.xmap" main:refs/remotes/r2/main &&
	git clone --quiet --bare central.git x1.xmap &&
	git -C x1.xmap fetch --quiet "$TRASH/r2.xmap" main:refs/remotes/r2/main &&
	xmap -C x1.xmap merge r2/main >xmap-out &&
	grep "^merged .*: 2 inserted, 1 deleted; 0 pairs matched, 0 superseded\$" xmap-out &&
	before=$(git -C work rev-parse HEAD) &&
	git -C work merge --no-edit -s xmap r2/main >out &&
	grep "^xmap match: state [0-9a-f]\{12\}: 2 inserted, 1 deleted\$" out &&
	test "$(git -C work rev-parse HEAD^{tree})" = "$(xmap -C x1.xmap state)" &&
	test "$(git -C work rev-parse HEAD^1)" = "$before" &&
	test "$(git -C work rev-parse HEAD^2)" = "$(git -C r2.xmap rev-parse main)" &&
	test_work_tree_is_head work &&
	xmap -C work fsck >/dev/null &&
	git -C work fsck --strict --no-progress
'

test_expect_success 'the work tree holds the merged nodes as files' '
	git -C work ls-tree -r --name-only HEAD >tree-paths &&
	(cd work && find . -path ./.git -prune -o -type f -print) >found &&
	sed "s|^\./||" found | LC_ALL=C sort >files &&
	LC_ALL=C sort tree-paths >expect &&
	test_cmp expect files &&
	grep "^nodes/.*/$(uuid 1 c0000000)\$" files &&
	grep "^tombstones/.*/$(uuid 2 a0000000)\$" files &&
	! grep "^nodes/.*/$(uuid 2 a0000000)\$" files
'

test_expect_success 'git pull -s xmap REMOTE BRANCH gives the state xmap pull gives' '
	work_clone central.git work2 &&
	xmap clone -q central.git x2.xmap &&
	xmap -C x2.xmap pull -q "$TRASH/r2.xmap" >/dev/null &&
	git -C work2 pull --quiet --no-edit -s xmap "$TRASH/r2.xmap" main >out &&
	grep "^xmap match: " out &&
	test "$(git -C work2 rev-parse HEAD^{tree})" = "$(xmap -C x2.xmap state)" &&
	test "$(git -C work2 rev-parse HEAD^{tree})" = "$(git -C work rev-parse HEAD^{tree})" &&
	test_work_tree_is_head work2 &&
	xmap -C work2 fsck >/dev/null &&
	git -C work2 fsck --strict --no-progress
'

test_expect_success 'with pull.twohead xmap a plain git pull merges with xmap' '
	work_clone central.git work3 &&
	git -C work3 config pull.twohead xmap &&
	xmap clone -q central.git x3.xmap &&
	git -C work3 pull --quiet --no-edit -s xmap "$TRASH/r3.xmap" main >/dev/null &&
	xmap -C x3.xmap pull -q "$TRASH/r3.xmap" >/dev/null &&
	test "$(git -C work3 rev-parse HEAD^{tree})" = "$(xmap -C x3.xmap state)" &&
	xmap -C r2.xmap pull -q origin >/dev/null &&
	xmap -C r2.xmap push -q origin &&
	git -C work3 pull --no-edit >out &&
	grep "^xmap match: state [0-9a-f]\{12\}: 2 inserted, 1 deleted\$" out &&
	xmap -C x3.xmap pull -q origin >/dev/null &&
	test "$(git -C work3 rev-parse HEAD^{tree})" = "$(xmap -C x3.xmap state)" &&
	test "$(git -C work3 rev-list --count --merges HEAD)" = 3 &&
	test_work_tree_is_head work3 &&
	xmap -C work3 fsck >/dev/null &&
	git -C work3 fsck --strict --no-progress
'

test_expect_success 'the trees do not depend on who merged: robots that saw all agree' '
	xmap -C x1.xmap pull -q "$TRASH/r3.xmap" >/dev/null &&
	git -C work pull --quiet --no-edit -s xmap "$TRASH/r3.xmap" main >/dev/null &&
	test "$(git -C work rev-parse HEAD^{tree})" = "$(xmap -C x1.xmap state)" &&
	test "$(git -C work rev-parse HEAD^{tree})" = "$(git -C work3 rev-parse HEAD^{tree})"
'

test_expect_success 'git merge --no-ff -s xmap of a descendant records its state' '
	work_clone r1.xmap work4 &&
	git -C work4 reset --quiet --hard HEAD~1 &&
	git -C work4 merge --quiet --no-edit --no-ff -s xmap origin/main &&
	test "$(git -C work4 rev-list --count --merges HEAD)" = 1 &&
	test "$(git -C work4 rev-parse HEAD^{tree})" = "$(xmap -C r1.xmap state)" &&
	test_work_tree_is_head work4
'

test_expect_success 'a node with different content on the two sides: nothing changes' '
	printf "{\"id\":\"%s\",\"t\":1}\n" "$(uuid 9 e0000000)" >x1.jsonl &&
	printf "{\"id\":\"%s\",\"t\":2}\n" "$(uuid 9 e0000000)" >x2.jsonl &&
	git clone --quiet --bare central.git p.xmap &&
	git clone --quiet --bare central.git q.xmap &&
	xmap -C p.xmap record --nodes "$TRASH/x1.jsonl" >/dev/null &&
	xmap -C q.xmap record --nodes "$TRASH/x2.jsonl" >/dev/null &&
	work_clone p.xmap work5 &&
	git -C work5 fetch --quiet "$TRASH/q.xmap" main:refs/remotes/q/main &&
	work_snapshot work5 before &&
	test_must_fail --code=2 git -C work5 merge --no-edit -s xmap q/main >out 2>err &&
	grep "^git-merge-xmap: node $(uuid 9 e0000000) has different content in the two maps\$" err &&
	grep "^Merge with strategy xmap failed" err &&
	work_snapshot work5 after &&
	test_cmp before after &&
	test_must_fail git -C work5 rev-parse -q --verify MERGE_HEAD &&
	test_must_fail git -C work5 pull --no-edit -s xmap "$TRASH/q.xmap" main 2>err &&
	grep "^git-merge-xmap: node .* has different content" err &&
	work_snapshot work5 after &&
	test_cmp before after
'

test_expect_success 'staged changes are refused before the merge writes anything' '
	work_clone central.git work6 &&
	git -C work6 fetch --quiet "$TRASH/r3.xmap" main:refs/remotes/r3/main &&
	echo stray >work6/stray &&
	git -C work6 add stray &&
	work_snapshot work6 before &&
	ls work6/.git/objects/pack >packs-before &&
	test_must_fail --code=2 git -C work6 merge --no-edit -s xmap r3/main 2>err &&
	grep "^git-merge-xmap: your index does not match HEAD" err &&
	grep "^stray\$" err &&
	work_snapshot work6 after &&
	test_cmp before after &&
	ls work6/.git/objects/pack >packs-after &&
	test_cmp packs-before packs-after
'

test_expect_success 'a local change to a file the merge rewrites is refused' '
	work_clone central.git work7 &&
	git -C work7 fetch --quiet "$TRASH/r3.xmap" main:refs/remotes/r3/main &&
	echo scribble >>work7/summary &&
	work_snapshot work7 before &&
	test_must_fail --code=2 git -C work7 merge --no-edit -s xmap r3/main 2>err &&
	grep "^git-merge-xmap: git read-tree could not update" err &&
	work_snapshot work7 after &&
	test_cmp before after
'

test_expect_success 'the policy: -X policy, else XMAP_MERGE_POLICY, else xmap.policy' '
	work_clone central.git work8 &&
	git -C work8 fetch --quiet "$TRASH/r3.xmap" main:refs/remotes/r3/main &&
	git clone --quiet --bare central.git x4.xmap &&
	git -C x4.xmap fetch --quiet "$TRASH/r3.xmap" main:refs/remotes/r3/main &&
	xmap -C x4.xmap merge --policy union r3/main >/dev/null &&
	work_snapshot work8 before &&
	test_must_fail --code=2 git -C work8 merge --no-edit -s xmap -X policy=bogus r3/main 2>err &&
	grep "^git-merge-xmap: unknown merge policy .bogus.\$" err &&
	test_must_fail --code=2 git -C work8 merge --no-edit -s xmap -X theirs r3/main 2>err &&
	grep "^git-merge-xmap: unknown strategy option .-X theirs. (only -X policy=union|match)\$" err &&
	test_must_fail --code=2 env XMAP_MERGE_POLICY=bogus git -C work8 merge --no-edit -s xmap r3/main 2>err &&
	grep "^git-merge-xmap: unknown merge policy .bogus.\$" err &&
	test_must_fail --code=2 git -C work8 -c xmap.policy=bogus merge --no-edit -s xmap r3/main 2>err &&
	grep "^git-merge-xmap: unknown merge policy .bogus.\$" err &&
	git -C work8 config xmap.policy bogus &&
	test_must_fail --code=2 git -C work8 merge --no-edit -s xmap r3/main 2>err &&
	grep "^git-merge-xmap: unknown merge policy .bogus.\$" err &&
	work_snapshot work8 after &&
	test_cmp before after &&
	XMAP_MERGE_POLICY=bogus git -C work8 merge --no-edit -s xmap -X policy=union r3/main >out &&
	grep "^xmap union: " out &&
	git -C work8 reset --quiet --hard HEAD~1 &&
	XMAP_MERGE_POLICY=union git -C work8 merge --no-edit -s xmap r3/main >out &&
	grep "^xmap union: " out &&
	test "$(git -C work8 rev-parse HEAD^{tree})" = "$(xmap -C x4.xmap state)" &&
	git -C work8 reset --quiet --hard HEAD~1 &&
	git -C work8 config xmap.policy union &&
	git -C work8 merge --no-edit -s xmap r3/main >out &&
	grep "^xmap union: " out &&
	git -C work8 reset --quiet --hard HEAD~1 &&
	XMAP_MERGE_POLICY=match git -C work8 merge --no-edit -s xmap r3/main >out &&
	grep "^xmap match: " out &&
	git -C work8 reset --quiet --hard HEAD~1 &&
	git -C work8 config --unset xmap.policy &&
	git -C work8 merge --no-edit -s xmap r3/main >out &&
	grep "^xmap match: " out &&
	test_work_tree_is_head work8
'

test_expect_success 'the match policy does what xmap merge --policy match does' '
	python3 - <<-\EOF &&
	# Two views of one place, one per file: 64 of its 96 random 32-byte descriptors (32 in
	# common), 4 bits of each flipped, keypoints moved by a small 2D similarity; the second
	# view has more quality.vo_inliers. Seeded, so the data is fixed.
	import base64, json, random
	r = random.Random(2400)
	feats = [(bytes(r.getrandbits(8) for _ in range(32)), r.uniform(0, 640), r.uniform(0, 480)) for _ in range(96)]
	for n, (offset, inliers, dx) in enumerate([(0, 10, 5), (32, 20, -7)], 1):
	    data, keypoints = bytearray(), []
	    for d, x, y in feats[offset:offset + 64]:
	        d = bytearray(d)
	        for _ in range(4):
	            b = r.randrange(256)
	            d[b // 8] ^= 1 << (b % 8)
	        data += d
	        keypoints.append([round(0.98 * x - 0.05 * y + dx, 2), round(0.05 * x + 0.98 * y - dx, 2)])
	    node = {"id": "e1000000-0000-4000-8000-%012x" % n, "quality": {"vo_inliers": inliers},
	            "descriptors": {"kind": "orb", "bytes": 32, "data": base64.b64encode(bytes(data)).decode()},
	            "keypoints": keypoints}
	    open("view%d.jsonl" % n, "w").write(json.dumps(node) + "\n")
	EOF
	V1=$(uuid 1 e1000000) V2=$(uuid 2 e1000000) &&
	git clone --quiet --bare central.git m1.xmap &&
	git clone --quiet --bare central.git m2.xmap &&
	xmap -C m1.xmap record --nodes "$TRASH/view1.jsonl" >/dev/null &&
	xmap -C m2.xmap record --nodes "$TRASH/view2.jsonl" >/dev/null &&
	git clone --quiet --bare m1.xmap x5.xmap &&
	git -C x5.xmap fetch --quiet "$TRASH/m2.xmap" main:refs/remotes/m2/main &&
	xmap -C x5.xmap merge --policy match m2/main >xmap-out &&
	grep "^merged .*: 1 inserted, 0 deleted; 1 pairs matched, 1 superseded\$" xmap-out &&
	work_clone m1.xmap work10 &&
	git -C work10 fetch --quiet "$TRASH/m2.xmap" main:refs/remotes/m2/main &&
	git -C work10 merge --no-edit -s xmap -X policy=match m2/main >out &&
	grep "^xmap match: state [0-9a-f]\{12\}: 1 inserted, 0 deleted\$" out &&
	test "$(git -C work10 rev-parse HEAD^{tree})" = "$(xmap -C x5.xmap state)" &&
	test_work_tree_is_head work10 &&
	test -f work10/superseded/*/*/$V1 && test -f work10/tombstones/*/*/$V1 &&
	test -f work10/matches/*/*/$V2 && test -f work10/nodes/*/*/$V2 &&
	! test -f work10/nodes/*/*/$V1 &&
	xmap -C work10 show "$V1" >show &&
	grep "^superseded-by $V2 " show &&
	xmap -C work10 fsck >/dev/null &&
	git -C work10 fsck --strict --no-progress &&
	git -C work10 reset --quiet --hard HEAD~1 &&
	git -C work10 merge --no-edit -s xmap -X policy=union m2/main >out &&
	grep "^xmap union: state [0-9a-f]\{12\}: 1 inserted, 0 deleted\$" out &&
	test "$(git -C work10 rev-parse HEAD^{tree})" != "$(xmap -C x5.xmap state)" &&
	xmap -C work10 show "$V1" >show &&
	grep "^status live\$" show &&
	test_work_tree_is_head work10
'

test_expect_success 'an octopus and a map of another format are refused' '
	work_clone central.git work9 &&
	git clone --quiet --bare r3.xmap r4.xmap &&
	git -C r4.xmap update-ref refs/heads/main main~1 &&
	make_nodes 1 e0000000 --start=5 >r4-patch.jsonl &&
	xmap -C r4.xmap record --nodes "$TRASH/r4-patch.jsonl" >/dev/null &&
	git -C work9 fetch --quiet "$TRASH/r3.xmap" main:refs/remotes/r3/main &&
	git -C work9 fetch --quiet "$TRASH/r4.xmap" main:refs/remotes/r4/main &&
	xmap init --fanout 1 other.xmap >/dev/null &&
	make_nodes 1 f0000000 >o.jsonl &&
	xmap -C other.xmap record --nodes "$TRASH/o.jsonl" >/dev/null &&
	git -C work9 fetch --quiet "$TRASH/other.xmap" main:refs/remotes/other/main &&
	work_snapshot work9 before &&
	test_must_fail git -C work9 merge --no-edit -s xmap r3/main r4/main 2>err &&
	grep "^git-merge-xmap: cannot merge 2 heads at once" err &&
	test_must_fail git -C work9 merge --no-edit -s xmap other/main 2>err &&
	grep "refusing to merge unrelated histories" err &&
	test_must_fail --code=2 git -C work9 merge --no-edit -s xmap --allow-unrelated-histories other/main 2>err &&
	grep "^git-merge-xmap: .*shares no history with this map" err &&
	work_snapshot work9 after &&
	test_cmp before after
'

test_done
