#!/usr/bin/env bash
test_description='a corpus of malicious repositories (make-malicious-corpus.py): every one is
refused by fetch and by pull, the error names the commit and the object, and the robot'"'"'s
repository is byte for byte what it was'
. "$(dirname "$0")/test-lib.sh"

# Every file of the repository with its bytes' hash, but the writer lock (xmap(1), WRITERS),
# whose content is the pid of its last holder.
bytes_snapshot() {
	(cd "$1" && find . -type f ! -name xmap-writer -print0 | LC_ALL=C sort -z | xargs -0 sha1sum) >"$2"
}

test_expect_success 'setup: an honest robot with a deletion, and the corpus built on it' '
	xmap init --agent robot1 base.xmap >/dev/null &&
	make_nodes 4 a0000000 --edges --agent=robot1 >base.jsonl &&
	xmap -C base.xmap record --nodes "$TRASH/base.jsonl" >/dev/null &&
	printf "{\"delete\":\"%s\"}\n" "$(uuid 4 a0000000)" >del.jsonl &&
	xmap -C base.xmap record --nodes "$TRASH/del.jsonl" >/dev/null &&
	xmap clone -q base.xmap robot.xmap &&
	python3 "$XMAP_SOURCE_DIR/tests/shell/make-malicious-corpus.py" "$TRASH/base.xmap" "$TRASH/corpus" >count &&
	test "$(cat count)" -ge 20 &&
	test_line_count = "$(cat count)" corpus/cases.tsv
'

test_expect_success 'every malicious repository is refused by fetch and by pull; nothing changes' '
	: >refused &&
	while IFS="	" read -r name expect what; do
		bytes_snapshot robot.xmap before &&
		bad=$(git -C corpus/$name.git rev-parse --short=12 main) &&
		for cmd in fetch pull; do
			test_must_fail --code=1 xmap -C robot.xmap $cmd -q "$TRASH/corpus/$name.git" 2>err ||
				{ echo "$name ($what): $cmd was not refused"; cat err; return 1; }
			grep -q "^error: refusing commit $bad: .*[0-9a-f]\{12\}.*$expect" err ||
				{ echo "$name ($what): $cmd said"; cat err; echo "want: $expect"; return 1; }
			bytes_snapshot robot.xmap after &&
			test_cmp before after || { echo "$name: $cmd changed the repository"; return 1; }
		done &&
		printf "%s\t%s\n" "$name" "$(sed -n "s/^error: //p" err)" >>refused || return 1
	done <corpus/cases.tsv &&
	say "# $(wc -l <refused) malicious repositories, each refused by fetch and by pull, repository unchanged" &&
	sed "s/^/#   /" refused >&5 &&
	git -C robot.xmap fsck --strict --no-progress &&
	xmap -C robot.xmap fsck >/dev/null
'

test_expect_success 'the honest peer under the corpus is still taken' '
	xmap -C robot.xmap pull -q "$TRASH/base.xmap" &&
	xmap -C robot.xmap fsck >/dev/null
'

test_done
