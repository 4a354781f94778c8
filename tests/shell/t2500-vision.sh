#!/usr/bin/env bash
test_description='camera frames end to end: a street world, two forays of one street, record
--frames by Experience-Based Navigation (new nodes only where the robot cannot localise),
localise with ground truth, two robots trading frame-made maps under Γ_M with the localiser,
maps of another vocabulary refused, and bad input refused with nothing written'
. "$(dirname "$0")/test-lib.sh"

VISP=/usr/share/visp-images-data/ViSP-images

# foray_args DIR: the options of record/localise that read the foray DIR written by `xmap world
# foray` (absolute, so that they hold under -C; the trash directory has no spaces).
foray_args() {
	printf -- '--frames %s --depth %s --calib %s --odometry %s' \
		"$TRASH/$1/frames" "$TRASH/$1/depth" "$TRASH/$1/calib.yml" "$TRASH/$1/odometry.txt"
}

test_path_is_missing_() {
	if test -e "$1"; then
		echo "'$1' exists" >&2
		return 1
	fi
}

# added_count FILE: N of the "F frames: L localised (P%), N experiences added" line.
added_count() {
	sed -n 's/^[0-9]* frames: [0-9]* localised ([0-9.]*%), \([0-9]*\) experiences added$/\1/p' "$1"
}
localised_count() {
	sed -n 's/^[0-9]* frames: \([0-9]*\) localised ([0-9.]*%), [0-9]* experiences added$/\1/p' "$1"
}

test_expect_success 'setup: a world of two short streets and two forays of one of them' '
	for f in Klimt/Klimt.ppm mbt-depth/castel/chateau.ppm; do
		test -f "$VISP/$f" || {
			echo "missing $VISP/$f: install visp-images-data (scripts/install-deps.sh)" >&2
			return 1
		}
	done &&
	printf "ALPHA 4 40\nBETA 3 30\n" >catalogue &&
	xmap world make --out world --catalogue catalogue >out &&
	grep "^made world .world.: 2 streets, 70 m, " out &&
	xmap world foray -q --world world --street ALPHA --seed 1 --out f1 >out &&
	grep "^wrote foray .f1.: [0-9]* frames of ALPHA under day (seed 1)$" out &&
	xmap world foray -q --world world --street ALPHA --seed 2 --condition overcast --out f2 >out &&
	grep "^wrote foray .f2.: [0-9]* frames of ALPHA under overcast (seed 2)$" out &&
	for f in frames/000000.png depth/000000.png calib.yml odometry.txt truth.txt labels.txt; do
		test -s f1/$f && test -s f2/$f || return 1
	done
'

test_expect_success 'record --frames adds experiences, with products, cameras and truth' '
	xmap init --agent robot-a map >/dev/null &&
	xmap -C map record $(foray_args f1) --labels "$TRASH/f1/labels.txt" \
		--truth "$TRASH/f1/truth.txt" -m "ALPHA day" >out1 2>err &&
	test_must_be_empty err &&
	frames=$(ls f1/frames | wc -l) &&
	grep "^$frames frames: 0 localised (0.0%), [0-9]* experiences added$" out1 &&
	added=$(added_count out1) &&
	test "$added" -gt 0 && test "$added" -lt "$frames" &&
	grep "^recorded [0-9a-f]\{12\} state [0-9a-f]\{12\}: $added inserted, 0 deleted$" out1 &&
	test "$(git -C map log -1 --format=%s)" = "ALPHA day" &&
	git -C map fsck --strict &&
	xmap -C map fsck >fsck &&
	echo "components 1" >expect &&
	test_cmp expect fsck &&
	xmap -C map export >map.jsonl &&
	python3 - "$added" map.jsonl <<-\EOF
	import json, re, sys
	nodes = [j for j in map(json.loads, open(sys.argv[2])) if "id" in j]
	assert len(nodes) == int(sys.argv[1]), len(nodes)
	for n in nodes:
	    assert re.fullmatch(r"ALPHA/0[0-3]", n["product"]), n["product"]
	    q = n["quality"]
	    assert q["camera_fx"] == 500 and q["camera_fy"] == 500, q
	    assert "camera_guessed" not in q, q
	    assert all("truth_" + k in q for k in ("tx", "ty", "tz", "qw", "qx", "qy", "qz")), q
	    assert n["agent"] == "robot-a" and n["descriptors"]["bytes"] == 32
	    assert len(n["keypoints"]) >= 30 and len(n["landmarks"]) > 0
	# Every node but the first is tied to where the robot was before it.
	assert sum(1 for n in nodes if n.get("edges")) == len(nodes) - 1, nodes
	EOF
'

test_expect_success 'the same foray, time and agent record the same patch' '
	xmap init --agent robot-a again >/dev/null &&
	xmap -C again record $(foray_args f1) --labels "$TRASH/f1/labels.txt" \
		--truth "$TRASH/f1/truth.txt" -m "ALPHA day" >out &&
	test "$(xmap -C again state)" = "$(xmap -C map state)"
'

test_expect_success 'a second drive of the street localises and adds fewer experiences' '
	xmap -C map record $(foray_args f2) --labels "$TRASH/f2/labels.txt" \
		--truth "$TRASH/f2/truth.txt" >out2 &&
	localised=$(localised_count out2) && added2=$(added_count out2) && added1=$(added_count out1) &&
	test "$localised" -gt 0 &&
	test "$added2" -lt "$added1" &&
	xmap -C map fsck >/dev/null &&
	git -C map fsck --strict &&
	xmap -C map export >map2.jsonl &&
	grep "^{\"visit\":" map2.jsonl >visits &&
	test -s visits &&
	grep "\"agent\":\"robot-a\"" visits
'

test_expect_success 'localise the second drive against the first: rate and no false localisation' '
	repo_snapshot map before &&
	xmap -C map localise $(foray_args f2) --truth "$TRASH/f2/truth.txt" --rev HEAD~1 >out 2>err &&
	test_must_be_empty err &&
	frames=$(ls f2/frames | wc -l) &&
	sed -n "s/^$frames frames, \([0-9]*\) localised ([0-9.]*%) against [0-9]* nodes, [0-9.]* ms a frame$/\1/p" out >n &&
	test -s n && test "$(cat n)" -ge $((frames / 2)) &&
	grep "^false localisations: 0 of [0-9]* judged (more than 2 m or 10 degrees off)$" out &&
	grep "^drop-outs: [0-9]*, longest [0-9.]* m$" out &&
	test_line_count = $((frames + 3)) out &&
	test_repo_unchanged map before
'

test_expect_success 'localise --json: one line, the summary and every frame' '
	xmap -C map localise $(foray_args f2) --truth "$TRASH/f2/truth.txt" --rev HEAD~1 --json >json &&
	test_json_valid json &&
	test_line_count = 1 json &&
	frames=$(ls f2/frames | wc -l) &&
	python3 - "$frames" json <<-\EOF
	import json, sys
	j = json.load(open(sys.argv[2]))
	want = {"dropouts", "false_localisations", "frames", "frames_judged", "localised", "map_nodes",
	        "max_dropout", "mean_ms", "per_frame", "success_rate"}
	assert set(j) == want, sorted(j)
	n = int(sys.argv[1])
	assert j["frames"] == n and len(j["per_frame"]) == n, j["frames"]
	assert j["localised"] == sum(f["localised"] for f in j["per_frame"])
	assert abs(j["success_rate"] - j["localised"] / n) < 1e-12
	assert j["false_localisations"] == 0, [f["frame"] for f in j["per_frame"] if f.get("false")]
	assert j["frames_judged"] == j["localised"]
	assert j["max_dropout"] == max(j["dropouts"])
	for f in j["per_frame"]:
	    base = {"candidates", "dropout", "features", "frame", "localised", "ms"}
	    if f["localised"]:
	        base |= {"geometry", "inliers", "metric", "node", "pose", "score", "error_deg", "error_m", "false"}
	        assert f["inliers"] >= 30 and f["geometry"] == "pnp" and f["metric"], f
	        assert len(f["pose"]["rotation"]) == 4 and len(f["pose"]["translation"]) == 3
	    assert set(f) == base, (f["frame"], sorted(f))
	EOF
'

test_expect_success 'localise --plot writes a PNG of the drop-outs' '
	command -v gnuplot || { echo "gnuplot not found: install gnuplot-nox" >&2; return 1; } &&
	xmap -C map localise $(foray_args f2) --rev HEAD~1 --plot "$TRASH/dropouts.png" >out &&
	python3 -c "import sys; d = open(sys.argv[1], \"rb\").read(); assert d[:8] == b\"\\x89PNG\\r\\n\\x1a\\n\" and len(d) > 1000" dropouts.png &&
	ls -a >files &&
	! grep "dropouts.png.tmp\|^\.dropouts" files
'

test_expect_success 'two robots record other drives and pull each other: one state both ways' '
	xmap init base >/dev/null &&
	xmap clone -q base a && xmap clone -q base b &&
	xmap -C a record --agent robot-a $(foray_args f1) --labels "$TRASH/f1/labels.txt" >/dev/null &&
	xmap -C b record --agent robot-b $(foray_args f2) --labels "$TRASH/f2/labels.txt" >/dev/null &&
	cp -R a a2 && cp -R b b2 &&
	xmap -C a pull -q "$TRASH/b" >merge-a &&
	xmap -C b2 pull -q "$TRASH/a2" >merge-b &&
	grep "^merged [0-9a-f]\{12\} state [0-9a-f]\{12\}: [0-9]* inserted, 0 deleted; [1-9][0-9]* pairs matched, [1-9][0-9]* superseded$" merge-a &&
	grep "^merged " merge-b &&
	test "$(xmap -C a state)" = "$(xmap -C b2 state)" &&
	xmap -C a fsck >/dev/null && xmap -C b2 fsck >/dev/null &&
	git -C a fsck --strict
'

test_expect_success 'xmap vocab train writes a vocabulary named by its blob id' '
	xmap vocab train "$VISP/Klimt/Klimt.ppm" "$VISP/mbt-depth/castel/chateau.ppm" --k 4 --levels 3 \
		-o other.xvoc >out &&
	grep "^frames 2$" out && grep "^k 4$" out && grep "^levels 3$" out &&
	grep "^oid $(git hash-object other.xvoc)$" out &&
	xmap vocab show other.xvoc >show &&
	grep "^oid $(git hash-object other.xvoc)$" show
'

test_expect_success 'init --vocabulary FILE stores it and names it in the format' '
	xmap init --vocabulary other.xvoc other >/dev/null &&
	{ printf "xmap-format 1\nfanout 2\nchoice inliers\n" &&
		printf "features orb features=1000 scale=1.2 levels=8 fast=12 edge=19\nvocabulary %s\n" \
			"$(git hash-object other.xvoc)"; } >expect &&
	git -C other cat-file blob HEAD:format >actual &&
	test_cmp expect actual &&
	test "$(git -C other rev-parse HEAD:vocabulary)" = "$(git hash-object other.xvoc)" &&
	test "$(git -C other rev-parse HEAD)" != "$(git -C map rev-list --max-parents=0 HEAD)" &&
	xmap -C other fsck >/dev/null
'

test_expect_success 'pulling between maps of different vocabularies is refused, nothing written' '
	repo_snapshot other other-before &&
	repo_snapshot a a-before &&
	test_must_fail --code=1 xmap -C other pull "$TRASH/a" 2>err &&
	grep "^error: refusing commit [0-9a-f]\{12\}: .format. ([0-9a-f]\{12\}): made with another place vocabulary ([0-9a-f]\{12\} here, [0-9a-f]\{12\} there): maps made with different vocabularies cannot be merged$" err &&
	test_repo_unchanged other other-before &&
	test_must_fail --code=1 xmap -C a pull "$TRASH/other" 2>err &&
	grep "made with another place vocabulary" err &&
	test_repo_unchanged a a-before
'

# --- bad input ------------------------------------------------------------------------------

test_expect_success 'setup: bad forays' '
	mkdir empty &&
	echo "not an image" >notes.txt &&
	grep -v "^000005.png " f1/odometry.txt >odo-missing.txt &&
	printf "000000.png 0 0 0 0 0 1\n" >odo-short.txt &&
	printf "# a comment\n000000.png 0 0 0 0 0 0 2\n" >odo-norm.txt &&
	printf "%%YAML:1.0\n---\nfocal: 500\n" >calib-none.yml &&
	printf "garbage: [\n" >calib-bad.yml &&
	mkdir small-depth &&
	python3 - f1/frames small-depth <<-\EOF
	# 16-bit depth PNGs of half the frames size, one per frame.
	import os, struct, sys, zlib
	def chunk(kind, data):
	    return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))
	w, h = 320, 240
	raw = b"".join(b"\0" + struct.pack(">H", 2000) * w for _ in range(h))
	png = (b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, 16, 0, 0, 0, 0)) +
	       chunk(b"IDAT", zlib.compress(raw)) + chunk(b"IEND", b""))
	for name in os.listdir(sys.argv[1]):
	    open(os.path.join(sys.argv[2], name), "wb").write(png)
	EOF
'

# refuse CODE PATTERN ARGS...: `xmap -C map record ARGS` exits CODE with PATTERN on stderr and
# writes nothing.
refuse() {
	rf_code=$1 rf_pattern=$2
	shift 2
	repo_snapshot map rf-before &&
		test_must_fail --code="$rf_code" xmap -C map record "$@" >rf-out 2>rf-err &&
		test_must_be_empty rf-out &&
		grep -e "$rf_pattern" rf-err &&
		test_repo_unchanged map rf-before
}

test_expect_success 'record: --nodes and --frames together, or neither, is a usage error' '
	make_nodes 1 >one.jsonl &&
	refuse 129 "give exactly one of --nodes FILE and --frames DIR|VIDEO" \
		--nodes "$TRASH/one.jsonl" --frames "$TRASH/f1/frames" &&
	refuse 129 "give exactly one of --nodes FILE and --frames DIR|VIDEO"
'

test_expect_success 'record: a missing frames directory is refused' '
	refuse 1 "^error: .$TRASH/nowhere. does not exist$" --frames "$TRASH/nowhere"
'

test_expect_success 'record: a directory without images is refused' '
	refuse 1 "^error: .$TRASH/empty. holds no images (PNG, JPEG, PGM/PPM)$" --frames "$TRASH/empty"
'

test_expect_success 'record: a file that is neither image nor video is refused' '
	refuse 1 "^error: .$TRASH/notes.txt. is neither an image nor a video OpenCV can read$" \
		--frames "$TRASH/notes.txt"
'

test_expect_success 'record: odometry without a line for a frame is refused' '
	refuse 1 "^error: .$TRASH/odo-missing.txt. has no line for frame .000005.png.$" \
		--frames "$TRASH/f1/frames" --odometry "$TRASH/odo-missing.txt"
'

test_expect_success 'record: a malformed odometry line is refused with its line number' '
	refuse 1 "^error: $TRASH/odo-short.txt:1: want .NAME tx ty tz qx qy qz qw.$" \
		--frames "$TRASH/f1/frames" --odometry "$TRASH/odo-short.txt"
'

test_expect_success 'record: a non-unit quaternion in the odometry is refused' '
	refuse 1 "^error: $TRASH/odo-norm.txt:2: the quaternion is not of unit length$" \
		--frames "$TRASH/f1/frames" --odometry "$TRASH/odo-norm.txt"
'

test_expect_success 'record: a bad calibration is refused' '
	refuse 1 "^error: calibration .$TRASH/calib-none.yml.: no 3x3 .camera_matrix.$" \
		--frames "$TRASH/f1/frames" --calib "$TRASH/calib-none.yml" &&
	refuse 1 "^error: calibration .$TRASH/calib-bad.yml. is not OpenCV YAML/XML" \
		--frames "$TRASH/f1/frames" --calib "$TRASH/calib-bad.yml"
'

test_expect_success 'record: a depth image of the wrong size is refused' '
	refuse 1 "^error: depth image .$TRASH/small-depth/000000.png. is not the frame.s size$" \
		--frames "$TRASH/f1/frames" --depth "$TRASH/small-depth"
'

test_expect_success 'a map made with --vocabulary none cannot record frames or localise' '
	xmap init --vocabulary none blind >/dev/null &&
	printf "xmap-format 1\nfanout 2\nchoice inliers\n" >expect &&
	git -C blind cat-file blob HEAD:format >actual &&
	test_cmp expect actual &&
	test_must_fail git -C blind rev-parse --verify -q HEAD:vocabulary &&
	repo_snapshot blind before &&
	test_must_fail --code=1 xmap -C blind record $(foray_args f1) 2>err &&
	grep "^error: this map has no place vocabulary (it was made with xmap init --vocabulary none): it cannot see; record JSON with --nodes$" err &&
	test_must_fail --code=1 xmap -C blind localise $(foray_args f1) >out 2>err &&
	grep "^error: this map has no place vocabulary" err &&
	test_repo_unchanged blind before &&
	xmap -C blind record --nodes "$TRASH/one.jsonl" >/dev/null
'

test_expect_success 'init --vocabulary with a corrupt or missing file is refused, nothing made' '
	head -c 1000 other.xvoc >truncated.xvoc &&
	test_must_fail --code=1 xmap init --vocabulary truncated.xvoc v1 2>err &&
	grep "^error: truncated.xvoc: vocabulary: truncated" err &&
	test_path_is_missing_ v1 &&
	echo junk >junk.xvoc &&
	test_must_fail --code=1 xmap init --vocabulary junk.xvoc v2 2>err &&
	grep "^error: junk.xvoc: vocabulary: not an xmap vocabulary" err &&
	test_path_is_missing_ v2 &&
	test_must_fail --code=1 xmap init --vocabulary no-such.xvoc v3 2>err &&
	grep "^error: cannot read .no-such.xvoc.: No such file or directory$" err &&
	test_path_is_missing_ v3
'

test_expect_success 'xmap vocab train: bad input is refused and writes nothing' '
	test_must_fail --code=1 xmap vocab train no-such.png -o v.xvoc 2>err &&
	grep "^error: .no-such.png. does not exist$" err &&
	test_must_fail --code=1 xmap vocab train notes.txt -o v.xvoc 2>err &&
	grep "^error: .notes.txt. is neither an image nor a video OpenCV can read$" err &&
	test_must_fail --code=1 xmap vocab train "$VISP/Klimt/Klimt.ppm" --k 1 -o v.xvoc 2>err &&
	grep "^error: vocabulary: k must be in 2..256, not 1$" err &&
	test_must_fail --code=1 xmap vocab train "$VISP/Klimt/Klimt.ppm" -o no-dir/v.xvoc 2>err &&
	grep "^error: unable to write .no-dir/v.xvoc.: No such file or directory$" err &&
	test_must_fail --code=129 xmap vocab train -o v.xvoc 2>err &&
	test_must_fail --code=1 xmap vocab show junk.xvoc 2>err &&
	grep "^error: junk.xvoc: vocabulary: not an xmap vocabulary" err &&
	test_path_is_missing_ v.xvoc &&
	ls -a >files && ! grep "^v.xvoc" files
'

test_expect_success 'xmap world foray: an unknown street is refused, nothing written' '
	test_must_fail --code=1 xmap world foray --world world --street NOWHERE --out fz 2>err &&
	grep "^error: unknown street .NOWHERE. (known: ALPHA, BETA)$" err &&
	test_path_is_missing_ fz &&
	test_must_fail --code=1 xmap world foray --world no-world --street ALPHA --out fz 2>err &&
	grep "^error: no world at .no-world. (no world.json)$" err &&
	test_path_is_missing_ fz
'

test_done
