#!/usr/bin/env bash
test_description='invalid input is refused with exit 1 and one error line naming FILE:LINE,
and nothing is written; unknown revisions and non-repositories exit 128; usage errors 129'
. "$(dirname "$0")/test-lib.sh"

U1=$(uuid 1) U2=$(uuid 2) U3=$(uuid 3) U4=$(uuid 4) U5=$(uuid 5) U6=$(uuid 6) U9=$(uuid 99)
U7=$(uuid 7) U8=$(uuid 8)

# refused LINE PATTERN: recording bad.jsonl exits 1, prints nothing on stdout and exactly one
# line on stderr, "error: BAD:LINE: ..." matching PATTERN, and changes nothing in repo.
refused() {
	repo_snapshot repo "$TRASH/before" &&
		test_must_fail --code=1 xmap -C repo record --nodes "$TRASH/bad.jsonl" >out 2>err &&
		test_must_be_empty out &&
		test_line_count = 1 err &&
		grep "^error: $TRASH/bad.jsonl:$1: " err &&
		grep -e "$2" err &&
		test_repo_unchanged repo "$TRASH/before" &&
		# the same from stdin names <stdin>
		test_must_fail --code=1 xmap -C repo record --nodes - <bad.jsonl >out 2>err &&
		test_line_count = 1 err &&
		grep "^error: <stdin>:$1: " err &&
		test_repo_unchanged repo "$TRASH/before"
}

# A good line, so that every refusal below also shows that a patch is all or nothing.
good() { # I
	printf '{"id":"%s","descriptors":{"kind":"orb","bytes":4,"data":"AAECAw=="},"keypoints":[[1,2]]}\n' "$(uuid "$1")"
}

test_expect_success 'setup: a map with live nodes, edges and a tombstone' '
	xmap init repo >/dev/null &&
	make_nodes 3 --edges >base.jsonl &&
	xmap -C repo record --nodes "$TRASH/base.jsonl" >/dev/null &&
	printf "{\"id\":\"%s\",\"edges\":[{\"to\":\"%s\"}]}\n" "$U4" "$U3" >four.jsonl &&
	xmap -C repo record --nodes "$TRASH/four.jsonl" >/dev/null &&
	xmap -C repo delete "$U4" >/dev/null &&
	xmap -C repo stats >stats &&
	grep "^nodes 3$" stats &&
	grep "^tombstones 1$" stats
'

test_expect_success 'malformed JSON' '
	{ good 5 && echo "{\"id\": \"$U6\", "; } >bad.jsonl &&
	refused 2 "JSON"
'

test_expect_success 'a line that is not a JSON object' '
	{ good 5 && echo "[1, 2]"; } >bad.jsonl &&
	refused 2 "must be a JSON object"
'

test_expect_success 'trailing content after the object' '
	{ good 5 && echo "{\"id\": \"$U6\"} {}"; } >bad.jsonl &&
	refused 2 "trailing content"
'

test_expect_success 'a line with none of id, delete, tombstone, visit or match' '
	echo "{\"t\": 1}" >bad.jsonl &&
	refused 1 "needs .id., .delete., .tombstone., .visit. or .match.$"
'

test_expect_success 'a line with two of id, delete, tombstone, visit and match' '
	echo "{\"id\": \"$U6\", \"match\": [\"$U1\", \"$U2\"]}" >bad.jsonl &&
	refused 1 "has only one of .id., .delete., .tombstone., .visit. and .match." &&
	echo "{\"visit\": \"$U1\", \"delete\": \"$U2\"}" >bad.jsonl &&
	refused 1 "has only one of .id., .delete., .tombstone., .visit. and .match."
'

test_expect_success 'bad UUID in id' '
	{ good 5 && good 6 && echo "{\"id\": \"xyz\"}"; } >bad.jsonl &&
	refused 3 "bad uuid .xyz."
'

test_expect_success 'bad UUIDs of other shapes' '
	for id in 00000000-0000-4000-8000-00000000000g 000000000000-4000-8000-0000000000001 \
		00000000-0000-4000-8000-0000000000011 "{$U5}" ""; do
		echo "{\"id\": \"$id\"}" >bad.jsonl &&
		refused 1 "bad uuid" || return 1
	done
'

test_expect_success 'bad UUID in an edge target' '
	{ good 5 && echo "{\"id\": \"$U6\", \"edges\": [{\"to\": \"nope\"}]}"; } >bad.jsonl &&
	refused 2 "bad uuid .nope."
'

test_expect_success 'a uuid that is a number' '
	echo "{\"id\": 12}" >bad.jsonl &&
	refused 1 "must be a string"
'

test_expect_success 'duplicate id in one patch' '
	{ good 5 && good 6 && good 5; } >bad.jsonl &&
	refused 3 "duplicate id $U5 (first on line 1)"
'

test_expect_success 'inserting and deleting one id in one patch is a duplicate' '
	{ echo "{\"delete\": \"$U1\"}" && good 1; } >bad.jsonl &&
	refused 2 "duplicate id $U1"
'

test_expect_success 'duplicate field in one object' '
	echo "{\"id\": \"$U5\", \"t\": 1, \"t\": 2}" >bad.jsonl &&
	refused 1 "duplicate field .t."
'

test_expect_success 'a time that overflows to infinity (1e999)' '
	{ good 5 && echo "{\"id\": \"$U6\", \"t\": 1e999}"; } >bad.jsonl &&
	refused 2 "t must be a number"
'

test_expect_success 'NaN as a string' '
	echo "{\"id\": \"$U6\", \"t\": \"NaN\"}" >bad.jsonl &&
	refused 1 "t must be a number" &&
	echo "{\"id\": \"$U6\", \"quality\": {\"q\": \"NaN\"}}" >bad.jsonl &&
	refused 1 "quality.q must be a number"
'

test_expect_success 'an edge translation that overflows to infinity' '
	echo "{\"id\": \"$U6\", \"edges\": [{\"to\": \"$U1\", \"translation\": [1e999, 0, 0]}]}" >bad.jsonl &&
	refused 1 "translation must be a number" &&
	echo "{\"id\": \"$U6\", \"edges\": [{\"to\": \"$U1\", \"translation\": [-1e999, 0, 0]}]}" >bad.jsonl &&
	refused 1 "translation must be a number"
'

test_expect_success 'a non-unit rotation' '
	{ good 5 && echo "{\"id\": \"$U6\", \"edges\": [{\"to\": \"$U1\", \"rotation\": [1, 1, 0, 0]}]}"; } >bad.jsonl &&
	refused 2 "rotation is not a unit quaternion" &&
	echo "{\"id\": \"$U6\", \"edges\": [{\"to\": \"$U1\", \"rotation\": [0, 0, 0, 0]}]}" >bad.jsonl &&
	refused 1 "rotation is not a unit quaternion"
'

test_expect_success 'a rotation or translation of the wrong length' '
	echo "{\"id\": \"$U6\", \"edges\": [{\"to\": \"$U1\", \"rotation\": [1, 0, 0]}]}" >bad.jsonl &&
	refused 1 "rotation must have 4 numbers" &&
	echo "{\"id\": \"$U6\", \"edges\": [{\"to\": \"$U1\", \"translation\": [1, 0, 0, 0]}]}" >bad.jsonl &&
	refused 1 "translation must have 3 numbers"
'

test_expect_success 'an edge to a node that does not exist' '
	{ good 5 && echo "{\"id\": \"$U6\", \"edges\": [{\"to\": \"$U9\"}]}"; } >bad.jsonl &&
	refused 2 "edge to missing node $U9"
'

test_expect_success 'an edge from a node to itself' '
	echo "{\"id\": \"$U6\", \"edges\": [{\"to\": \"$U6\"}]}" >bad.jsonl &&
	refused 1 "to itself"
'

test_expect_success 'an unknown edge kind' '
	echo "{\"id\": \"$U6\", \"edges\": [{\"to\": \"$U1\", \"kind\": \"teleport\"}]}" >bad.jsonl &&
	refused 1 "unknown edge kind .teleport."
'

test_expect_success 'descriptor data whose size does not match bytes' '
	{ good 5 && echo "{\"id\": \"$U6\", \"descriptors\": {\"kind\": \"orb\", \"bytes\": 3, \"data\": \"AAECAw==\"}}"; } >bad.jsonl &&
	refused 2 "descriptors.data is 4 bytes, not a multiple of bytes=3"
'

test_expect_success 'descriptor bytes out of range, and empty data' '
	echo "{\"id\": \"$U6\", \"descriptors\": {\"bytes\": 0, \"data\": \"AAECAw==\"}}" >bad.jsonl &&
	refused 1 "descriptors.bytes must be an integer" &&
	echo "{\"id\": \"$U6\", \"descriptors\": {\"bytes\": 4, \"data\": \"\"}}" >bad.jsonl &&
	refused 1 "descriptors.data is empty"
'

test_expect_success 'keypoints that do not match the descriptors' '
	echo "{\"id\": \"$U6\", \"descriptors\": {\"bytes\": 4, \"data\": \"AAECAw==\"}, \"keypoints\": [[1, 2], [3, 4]]}" >bad.jsonl &&
	refused 1 "2 keypoints for 1 descriptors"
'

test_expect_success 'bad base64' '
	{ good 5 && echo "{\"id\": \"$U6\", \"descriptors\": {\"bytes\": 4, \"data\": \"!!!!\"}}"; } >bad.jsonl &&
	refused 2 "not valid base64" &&
	echo "{\"id\": \"$U6\", \"descriptors\": {\"bytes\": 4, \"data\": \"AAECAw=\"}}" >bad.jsonl &&
	refused 1 "not valid base64"
'

test_expect_success 'an unknown field' '
	{ good 5 && echo "{\"id\": \"$U6\", \"colour\": \"red\"}"; } >bad.jsonl &&
	refused 2 "unknown field .colour." &&
	echo "{\"id\": \"$U6\", \"edges\": [{\"to\": \"$U1\", \"weight\": 1}]}" >bad.jsonl &&
	refused 1 "unknown edge field .weight." &&
	echo "{\"id\": \"$U6\", \"descriptors\": {\"bytes\": 4, \"data\": \"AAECAw==\", \"x\": 1}}" >bad.jsonl &&
	refused 1 "unknown descriptors field .x."
'

test_expect_success 'a delete line with other fields' '
	echo "{\"delete\": \"$U1\", \"t\": 1}" >bad.jsonl &&
	refused 1 "a delete line has only .delete."
'

test_expect_success 're-inserting an existing id' '
	{ good 5 && good 2; } >bad.jsonl &&
	refused 2 "node $U2 already exists"
'

test_expect_success 're-inserting a deleted id' '
	{ good 5 && good 6 && good 4; } >bad.jsonl &&
	refused 3 "node $U4 was deleted"
'

test_expect_success 'deleting a node that does not exist' '
	{ good 5 && echo "{\"delete\": \"$U9\"}"; } >bad.jsonl &&
	refused 2 "no node $U9 to delete$"
'

test_expect_success 'deleting a node that is already deleted' '
	echo "{\"delete\": \"$U4\"}" >bad.jsonl &&
	refused 1 "no node $U4 to delete (it is already deleted)$"
'

test_expect_success 'a tombstone line for a live node' '
	echo "{\"tombstone\": \"$U1\"}" >bad.jsonl &&
	refused 1 "node $U1 is live"
'

test_expect_success 'a tombstone line for an id that already has one' '
	echo "{\"tombstone\": \"$U4\"}" >bad.jsonl &&
	refused 1 "node $U4 already has a tombstone"
'

# Supersessions are derived from the localiser's matches (match lines, merges), never recorded.
test_expect_success 'a supersession tombstone line is refused: supersessions are decided by merges' '
	msg="node $U6: supersessions are decided by merges (xmap merge --policy match), not recorded$" &&
	echo "{\"tombstone\": \"$U6\", \"superseded_by\": \"$U1\"}" >bad.jsonl &&
	refused 1 "$msg" &&
	{ good 5 && echo "{\"tombstone\": \"$U6\", \"superseded_by\": \"$U5\", \"translation\": [1, 0, 0], \"rotation\": [1, 0, 0, 0]}"; } >bad.jsonl &&
	refused 2 "$msg" &&
	echo "{\"tombstone\": \"$U6\", \"superseded_by\": \"$U9\"}" >bad.jsonl &&
	refused 1 "$msg" &&
	echo "{\"tombstone\": \"$U1\", \"superseded_by\": \"$U2\"}" >bad.jsonl &&
	refused 1 "node $U1: supersessions are decided by merges (xmap merge --policy match), not recorded$" &&
	echo "{\"tombstone\": \"$U4\", \"superseded_by\": \"$U2\"}" >bad.jsonl &&
	refused 1 "node $U4: supersessions are decided by merges (xmap merge --policy match), not recorded$"
'

test_expect_success 'superseded_edges is not a field any more' '
	echo "{\"tombstone\": \"$U6\", \"superseded_edges\": [{\"to\": \"$U1\"}]}" >bad.jsonl &&
	refused 1 "unknown field .superseded_edges."
'

test_expect_success 'a match line without score or inliers, or with them out of range' '
	m="\"match\": [\"$U1\", \"$U2\"]" &&
	echo "{$m, \"score\": 0.5}" >bad.jsonl &&
	refused 1 "a match line needs .score. and .inliers." &&
	echo "{$m, \"inliers\": 12}" >bad.jsonl &&
	refused 1 "a match line needs .score. and .inliers." &&
	for score in 1.5 -0.25 1.001; do
		{ good 5 && echo "{$m, \"score\": $score, \"inliers\": 12}"; } >bad.jsonl &&
		refused 2 "match: .score. must be in \[0, 1\]$" || return 1
	done &&
	echo "{$m, \"score\": 1e999, \"inliers\": 12}" >bad.jsonl &&
	refused 1 ".score. must be a number" &&
	echo "{$m, \"score\": \"0.5\", \"inliers\": 12}" >bad.jsonl &&
	refused 1 ".score. must be a number" &&
	for inliers in -1 1.5 4294967296 "\"7\""; do
		echo "{$m, \"score\": 0.5, \"inliers\": $inliers}" >bad.jsonl &&
		refused 1 ".inliers. must be an integer from 0 to 2^32-1" || return 1
	done
'

test_expect_success 'a match line that does not name two other nodes' '
	echo "{\"match\": [\"$U1\"], \"score\": 0.5, \"inliers\": 12}" >bad.jsonl &&
	refused 1 ".match. must be an array of two node ids" &&
	echo "{\"match\": [\"$U1\", \"$U2\", \"$U3\"], \"score\": 0.5, \"inliers\": 12}" >bad.jsonl &&
	refused 1 ".match. must be an array of two node ids" &&
	echo "{\"match\": \"$U1\", \"score\": 0.5, \"inliers\": 12}" >bad.jsonl &&
	refused 1 ".match. must be an array of two node ids" &&
	echo "{\"match\": [\"$U1\", \"nope\"], \"score\": 0.5, \"inliers\": 12}" >bad.jsonl &&
	refused 1 "bad uuid .nope." &&
	echo "{\"match\": [\"$U1\", \"$U1\"], \"score\": 0.5, \"inliers\": 12}" >bad.jsonl &&
	refused 1 "a node cannot match itself"
'

test_expect_success 'a match line with node fields, or a bad pose' '
	m="\"match\": [\"$U1\", \"$U2\"], \"score\": 0.5, \"inliers\": 12" &&
	for extra in "\"t\": 1" "\"agent\": \"robot\"" "\"superseded_by\": \"$U2\"" "\"edges\": []"; do
		echo "{$m, $extra}" >bad.jsonl &&
		refused 1 "a match line has only .match., .score., .inliers., .translation. and .rotation." || return 1
	done &&
	echo "{$m, \"rotation\": [1, 1, 0, 0]}" >bad.jsonl &&
	refused 1 "match: rotation is not a unit quaternion" &&
	echo "{$m, \"translation\": [1, 0]}" >bad.jsonl &&
	refused 1 "translation must have 3 numbers" &&
	echo "{$m, \"translation\": [1e999, 0, 0]}" >bad.jsonl &&
	refused 1 "translation must be a number"
'

test_expect_success 'a match with a node the state does not hold, or a deleted one' '
	m="\"score\": 0.5, \"inliers\": 12" &&
	{ good 5 && echo "{\"match\": [\"$U1\", \"$U9\"], $m}"; } >bad.jsonl &&
	refused 2 "no node $U9 to match$" &&
	echo "{\"match\": [\"$U4\", \"$U1\"], $m}" >bad.jsonl &&
	refused 1 "no node $U4 to match (it is deleted)$"
'

# The deletion's tombstone is still in the write batch when the match or visit is checked.
test_expect_success 'a match or visit of a node the same patch deletes' '
	{ echo "{\"delete\": \"$U3\"}" && echo "{\"match\": [\"$U1\", \"$U3\"], \"score\": 0.5, \"inliers\": 12}"; } >bad.jsonl &&
	refused 2 "no node $U3 to match (it is deleted)$" &&
	{ echo "{\"visit\": \"$U3\"}" && echo "{\"delete\": \"$U3\"}"; } >bad.jsonl &&
	refused 1 "no node $U3 to visit (it is deleted)$"
'

test_expect_success 'a visit line with a bad count, node fields or a bad agent' '
	for count in 0 -1 1.5 1099511627777 "\"2\""; do
		echo "{\"visit\": \"$U1\", \"count\": $count}" >bad.jsonl &&
		refused 1 ".count. must be an integer from 1 to 2^40" || return 1
	done &&
	echo "{\"visit\": \"$U1\", \"t\": 1}" >bad.jsonl &&
	refused 1 "a visit line has only .visit., .count. and .agent." &&
	echo "{\"visit\": \"$U1\", \"agent\": \"two words\"}" >bad.jsonl &&
	refused 1 "bad agent name .two words." &&
	echo "{\"id\": \"$U6\", \"count\": 2}" >bad.jsonl &&
	refused 1 ".count. belongs on a .visit. line" &&
	echo "{\"id\": \"$U6\", \"inliers\": 2}" >bad.jsonl &&
	refused 1 ".score. and .inliers. belong on a .match. line"
'

test_expect_success 'a visit of a node the state does not hold, or a deleted one' '
	{ good 5 && echo "{\"visit\": \"$U9\", \"count\": 2}"; } >bad.jsonl &&
	refused 2 "no node $U9 to visit$" &&
	echo "{\"visit\": \"$U4\"}" >bad.jsonl &&
	refused 1 "no node $U4 to visit (it is deleted)$"
'

test_expect_success 'setup: U7 superseded by U8 through a match line' '
	cat >sup.jsonl <<-EOF &&
	{"id":"$U7","quality":{"vo_inliers":10}}
	{"id":"$U8","quality":{"vo_inliers":20}}
	{"match":["$U7","$U8"],"score":0.5,"inliers":12}
	EOF
	xmap -C repo record --nodes "$TRASH/sup.jsonl" >/dev/null &&
	xmap -C repo show "$U7" >show &&
	grep "^status superseded$" show &&
	grep "^superseded-by $U8 " show
'

test_expect_success 'a superseded node cannot be recorded again, nor given a tombstone line' '
	{ good 5 && good 7; } >bad.jsonl &&
	refused 2 "node $U7 already exists (superseded by $U8)$" &&
	echo "{\"tombstone\": \"$U7\"}" >bad.jsonl &&
	refused 1 "node $U7 already has a tombstone$" &&
	echo "{\"tombstone\": \"$U7\", \"superseded_by\": \"$U8\"}" >bad.jsonl &&
	refused 1 "node $U7: supersessions are decided by merges"
'

test_expect_success 'base64 with non-zero unused bits' '
	echo "{\"id\": \"$U6\", \"descriptors\": {\"bytes\": 4, \"data\": \"AAECAx==\"}}" >bad.jsonl &&
	refused 1 "not valid base64"
'

test_expect_success 'a covariance that is not symmetric, or has a negative diagonal' '
	sym="1,0.5,0,0,0,0, 0,1,0,0,0,0, 0,0,1,0,0,0, 0,0,0,1,0,0, 0,0,0,0,1,0, 0,0,0,0,0,1" &&
	echo "{\"id\": \"$U6\", \"edges\": [{\"to\": \"$U1\", \"covariance\": [$sym]}]}" >bad.jsonl &&
	refused 1 "covariance is not symmetric" &&
	neg="-1,0,0,0,0,0, 0,1,0,0,0,0, 0,0,1,0,0,0, 0,0,0,1,0,0, 0,0,0,0,1,0, 0,0,0,0,0,1" &&
	echo "{\"id\": \"$U6\", \"edges\": [{\"to\": \"$U1\", \"covariance\": [$neg]}]}" >bad.jsonl &&
	refused 1 "covariance diagonal is negative" &&
	echo "{\"id\": \"$U6\", \"edges\": [{\"to\": \"$U1\", \"covariance\": [1, 2]}]}" >bad.jsonl &&
	refused 1 "covariance must have 36 numbers"
'

test_expect_success 'keypoints and landmarks that overflow f32' '
	d="\"descriptors\": {\"bytes\": 4, \"data\": \"AAECAw==\"}" &&
	echo "{\"id\": \"$U6\", $d, \"keypoints\": [[1e39, 0]]}" >bad.jsonl &&
	refused 1 "keypoint is not finite" &&
	echo "{\"id\": \"$U6\", $d, \"keypoints\": [[1, 0]], \"landmarks\": [[0, -1e39, 0]]}" >bad.jsonl &&
	refused 1 "landmark is not finite"
'

test_expect_success 'landmarks that do not fit the keypoints' '
	d="\"descriptors\": {\"bytes\": 2, \"data\": \"AAECAw==\"}, \"keypoints\": [[1, 0], [2, 0]]" &&
	echo "{\"id\": \"$U6\", $d, \"landmarks\": [[1, 0, 0], [2, 0, 0]], \"landmark_index\": [1, 0]}" >bad.jsonl &&
	refused 1 "not strictly increasing" &&
	echo "{\"id\": \"$U6\", $d, \"landmarks\": [[1, 0, 0]]}" >bad.jsonl &&
	refused 1 "1 landmarks for 2 keypoints" &&
	echo "{\"id\": \"$U6\", $d, \"landmarks\": [[1, 0, 0]], \"landmark_index\": [0, 1]}" >bad.jsonl &&
	refused 1 "2 landmark_index entries for 1 landmarks"
'

test_expect_success 'bad names: quality key, product, node agent' '
	echo "{\"id\": \"$U6\", \"quality\": {\"Bad\": 1}}" >bad.jsonl &&
	refused 1 "bad quality key .Bad." &&
	echo "{\"id\": \"$U6\", \"product\": \"a\\u0001b\"}" >bad.jsonl &&
	refused 1 "bad product label" &&
	echo "{\"id\": \"$U6\", \"agent\": \"two words\"}" >bad.jsonl &&
	refused 1 "bad agent name .two words."
'

test_expect_success 'the error names the right line after many good ones' '
	{ for i in $(seq 10 40); do good $i || return 1; done && echo "{\"id\": \"bad\"}"; } >bad.jsonl &&
	refused 32 "bad uuid .bad."
'

test_expect_success 'empty input is refused (exit 1), naming the file' '
	repo_snapshot repo before &&
	: >empty.jsonl &&
	test_must_fail --code=1 xmap -C repo record --nodes "$TRASH/empty.jsonl" >out 2>err &&
	test_must_be_empty out &&
	test_line_count = 1 err &&
	grep "^error: $TRASH/empty.jsonl: nothing to record$" err &&
	printf "\n   \n\t\n" >blank.jsonl &&
	test_must_fail --code=1 xmap -C repo record --nodes "$TRASH/blank.jsonl" 2>err &&
	test_line_count = 1 err &&
	grep "^error: $TRASH/blank.jsonl: nothing to record$" err &&
	test_must_fail --code=1 xmap -C repo record --nodes - </dev/null 2>err &&
	test_line_count = 1 err &&
	grep "^error: <stdin>: nothing to record$" err &&
	test_repo_unchanged repo before
'

test_expect_success 'xmap delete refuses bad or missing ids (exit 1) and writes nothing' '
	repo_snapshot repo before &&
	for args in "xyz" "$U9" "$U4" "$U1 $U9" "$U1 $U1" "$U1 not-a-uuid"; do
		test_must_fail --code=1 xmap -C repo delete $args >out 2>err &&
		test_must_be_empty out &&
		test_line_count = 1 err &&
		grep "^error: " err &&
		test_repo_unchanged repo before || return 1
	done
'

test_expect_success 'unknown revisions exit 128 with one fatal line' '
	repo_snapshot repo before &&
	for rev in no-such-rev HEAD~99 0000000000000000000000000000000000000000 refs/heads/nope; do
		for cmd in "state $rev" "stats $rev" "log $rev" "show $rev" "diff $rev HEAD" \
			"diff HEAD $rev" "export $rev" "fsck $rev" "revert $rev"; do
			test_must_fail --code=128 xmap -C repo $cmd >out 2>err &&
			test_must_be_empty out &&
			test_line_count = 1 err &&
			grep "^fatal: " err || { echo "failed: $cmd"; return 1; }
		done
	done &&
	test_must_fail xmap -C repo state no-such-rev 2>err &&
	echo "fatal: unknown revision '"'"'no-such-rev'"'"'" >expect &&
	test_cmp expect err &&
	test_repo_unchanged repo before
'

test_expect_success 'a revision that is not a commit exits 128' '
	for cmd in "state HEAD:format" "log HEAD^{tree}" "diff HEAD:summary HEAD"; do
		test_must_fail --code=128 xmap -C repo $cmd 2>err &&
		grep "^fatal: " err || return 1
	done
'

test_expect_success 'show of an unknown node UUID exits 128' '
	test_must_fail --code=128 xmap -C repo show "$U9" >out 2>err &&
	test_must_be_empty out &&
	test_line_count = 1 err &&
	grep "^fatal: .*$U9" err
'

test_expect_success 'a directory that is not an xmap repository exits 128' '
	mkdir not-a-repo &&
	test_must_fail --code=128 xmap -C not-a-repo state 2>err &&
	test_line_count = 1 err &&
	grep "^fatal: not an xmap repository: " err &&
	git init -q --bare git-only.git &&
	tree=$(git -C git-only.git mktree </dev/null) &&
	commit=$(git_commit_tree git-only.git -m plain $tree) &&
	git -C git-only.git update-ref HEAD $commit &&
	test_must_fail --code=128 xmap -C git-only.git record --nodes "$TRASH/base.jsonl" 2>err &&
	test_line_count = 1 err &&
	grep "^fatal: not an xmap repository: " err &&
	test "$(git -C git-only.git rev-parse HEAD)" = $commit
'

test_expect_success 'a repository whose format file is garbage is not an xmap repository' '
	git init -q --bare odd.git &&
	blob=$(echo "xmap-format 9" | git -C odd.git hash-object -w --stdin) &&
	tree=$(printf "100644 blob %s\tformat\n" $blob | git -C odd.git mktree) &&
	commit=$(git_commit_tree odd.git -m odd $tree) &&
	git -C odd.git update-ref HEAD $commit &&
	test_must_fail --code=128 xmap -C odd.git stats 2>err &&
	grep "^fatal: not an xmap repository: " err
'

test_expect_success 'usage errors exit 129 and write nothing' '
	repo_snapshot repo before &&
	while read -r cmd; do
		test_must_fail --code=129 xmap -C repo $cmd >out 2>err &&
		test_must_be_empty out &&
		test -s err || { echo "failed: $cmd"; return 1; }
	done <<-EOF &&
	record
	record --nodes
	record --nodes $TRASH/base.jsonl --bogus
	record --no-such-option
	delete
	delete --bogus $U1
	revert
	revert HEAD --bogus
	log --bogus
	log -n abc
	log -n
	show
	show HEAD --bogus
	state --bogus
	state HEAD HEAD
	stats --bogus
	diff
	diff HEAD
	diff HEAD HEAD --bogus
	export --format svg
	export --bogus
	fsck --bogus
	init --bogus
	--bogus state
	EOF
	test_repo_unchanged repo before
'

test_expect_success 'a missing --nodes names the option' '
	test_must_fail --code=129 xmap -C repo record 2>err &&
	grep -e "--nodes" err
'

test_done
