#!/usr/bin/env bash
test_description='xmap clone, remote, fetch, pull and push over local paths, file:// and a
real git daemon on 127.0.0.1; hostile peers are refused and leave the repository untouched'
. "$(dirname "$0")/test-lib.sh"

# The daemon this script starts is stopped however the script ends.
daemon_stop() {
	test -f "$TRASH/daemon.pid" && kill "$(cat "$TRASH/daemon.pid")" 2>/dev/null
	rm -f "$TRASH/daemon.pid"
}
trap 'daemon_stop; test_at_exit_' EXIT

# snapshot REPO FILE: every ref and every object file of REPO: what a refused fetch must keep.
snapshot() {
	{ git -C "$1" for-each-ref --format="%(refname) %(objectname)" && objects_list "$1"; } >"$2"
}

# peer_commit PEER TREE: a commit of TREE on top of PEER's main, made with git plumbing.
peer_commit() {
	c=$(git_commit_tree "$1" "$2" -p main -m hostile) &&
	git -C "$1" update-ref refs/heads/main "$c"
}

test_expect_success 'setup: robot a records a foray' '
	xmap init --agent robot1 a.xmap >/dev/null &&
	make_nodes 5 a0000000 --edges --agent=robot1 >f1.jsonl &&
	xmap -C a.xmap record --nodes "$TRASH/f1.jsonl" >/dev/null
'

test_expect_success 'clone a local path: the same history and state, origin recorded absolute' '
	xmap clone -q a.xmap b.xmap &&
	test "$(git -C b.xmap rev-parse main)" = "$(git -C a.xmap rev-parse main)" &&
	test "$(xmap -C b.xmap state)" = "$(xmap -C a.xmap state)" &&
	xmap -C b.xmap remote list >remotes &&
	echo "origin $TRASH/a.xmap" >expect &&
	test_cmp expect remotes &&
	git -C b.xmap fsck --strict --no-progress &&
	! ls b.xmap | grep xmap-incoming
'

test_expect_success 'clone --json reports what came over the wire' '
	xmap clone --json "file://$TRASH/a.xmap" c.xmap >out &&
	test_json_valid out &&
	test "$(json_get out "j[\"commits\"]")" = 2 &&
	test "$(json_get out "j[\"objects\"]")" -gt 0 &&
	test "$(json_get out "j[\"bytes\"]")" -gt 0
'

test_expect_success 'remote add, list, remove' '
	xmap -C a.xmap remote add b ../b.xmap &&
	xmap -C a.xmap remote add c "file://$TRASH/c.xmap" &&
	xmap -C a.xmap remote list >out &&
	printf "b %s\nc %s\n" "$TRASH/b.xmap" "file://$TRASH/c.xmap" >expect &&
	test_cmp expect out &&
	git -C a.xmap config remote.b.fetch >fetch &&
	echo "+refs/heads/*:refs/remotes/b/*" >expect &&
	test_cmp expect fetch &&
	test_must_fail --code=1 xmap -C a.xmap remote add b ../b.xmap 2>err &&
	grep "already exists" err &&
	xmap -C a.xmap remote remove c &&
	test_must_fail --code=1 xmap -C a.xmap remote remove c 2>err &&
	grep "no such remote" err
'

test_expect_success 'fetch brings only the new patch; pull merges it; both converge' '
	make_nodes 3 b0000000 --agent=robot2 >f2.jsonl &&
	xmap -C b.xmap record --nodes "$TRASH/f2.jsonl" >/dev/null &&
	xmap -C a.xmap fetch --json b >out &&
	test "$(json_get out "j[\"commits\"]")" = 1 &&
	test "$(git -C a.xmap rev-parse refs/remotes/b/main)" = "$(git -C b.xmap rev-parse main)" &&
	make_nodes 2 c0000000 --agent=robot1 >f3.jsonl &&
	xmap -C a.xmap record --nodes "$TRASH/f3.jsonl" >/dev/null &&
	xmap -C a.xmap pull -q b >out &&
	grep "^merged .*: 3 inserted, 0 deleted; 0 pairs matched, 0 superseded\$" out &&
	git -C a.xmap log -1 --format=%B >msg &&
	grep "^Merge b/main\$" msg && grep "^Xmap-Policy: match\$" msg &&
	xmap -C b.xmap pull -q origin >out &&
	grep "^fast-forward" out &&
	test "$(xmap -C a.xmap state)" = "$(xmap -C b.xmap state)" &&
	xmap -C a.xmap pull -q b >out &&
	echo "Already up to date." >expect &&
	test_cmp expect out
'

test_expect_success 'push fast-forwards a bare peer and refuses one that moved on' '
	make_nodes 1 d0000000 >f4.jsonl &&
	xmap -C b.xmap record --nodes "$TRASH/f4.jsonl" >/dev/null &&
	xmap -C b.xmap push -q origin &&
	test "$(git -C a.xmap rev-parse main)" = "$(git -C b.xmap rev-parse main)" &&
	make_nodes 1 e0000000 >f5.jsonl &&
	make_nodes 1 e0000000 --start=2 >f6.jsonl &&
	xmap -C a.xmap record --nodes "$TRASH/f5.jsonl" >/dev/null &&
	xmap -C b.xmap record --nodes "$TRASH/f6.jsonl" >/dev/null &&
	before=$(git -C a.xmap rev-parse main) &&
	test_must_fail --code=1 xmap -C b.xmap push -q origin 2>err &&
	grep "has moved on: fetch, merge and push again" err &&
	test "$(git -C a.xmap rev-parse main)" = "$before"
'

test_expect_success 'a real git daemon on 127.0.0.1 serves clone, fetch and (when enabled) push' '
	port=$(python3 -c "import socket; s=socket.socket(); s.bind((\"127.0.0.1\", 0)); print(s.getsockname()[1])") &&
	git init -q --bare central.git &&
	xmap clone -q a.xmap central.xmap &&
	git daemon --reuseaddr --base-path="$TRASH" --export-all --enable=receive-pack \
		--listen=127.0.0.1 --port=$port --pid-file="$TRASH/daemon.pid" --detach &&
	for i in 1 2 3 4 5 6 7 8 9 10; do
		git ls-remote "git://127.0.0.1:$port/central.xmap" >/dev/null 2>&1 && break
		sleep 0.2
	done &&
	xmap clone -q "git://127.0.0.1:$port/central.xmap" d.xmap &&
	test "$(xmap -C d.xmap state)" = "$(xmap -C central.xmap state)" &&
	make_nodes 2 f0000000 >f7.jsonl &&
	xmap -C d.xmap record --nodes "$TRASH/f7.jsonl" >/dev/null &&
	xmap -C d.xmap push -q origin &&
	test "$(git -C central.xmap rev-parse main)" = "$(git -C d.xmap rev-parse main)" &&
	xmap -C b.xmap remote add central "git://127.0.0.1:$port/central.xmap" &&
	xmap -C b.xmap pull -q --policy union central >out &&
	grep "^merged [0-9a-f]\{12\} state [0-9a-f]\{12\}: 3 inserted, 0 deleted\$" out &&
	git -C b.xmap log -1 --format=%B >msg &&
	grep "^Merge central/main\$" msg && grep "^Xmap-Policy: union\$" msg &&
	xmap -C b.xmap fsck >/dev/null &&
	daemon_stop
'

test_expect_success 'a peer named by path sets only FETCH_HEAD' '
	make_nodes 1 ee000000 >f8.jsonl &&
	xmap -C b.xmap record --nodes "$TRASH/f8.jsonl" >/dev/null &&
	xmap -C a.xmap fetch -q "$TRASH/b.xmap" &&
	test "$(git -C a.xmap rev-parse FETCH_HEAD)" = "$(git -C b.xmap rev-parse main)" &&
	test_must_fail git -C a.xmap rev-parse --verify -q "refs/remotes/$TRASH/b.xmap/main" &&
	xmap -C a.xmap pull -q ../b.xmap >out &&
	grep -e "^merged " -e "^fast-forward " out &&
	test "$(xmap -C a.xmap diff main FETCH_HEAD --stat)" = "0 inserted, 0 deleted, 0 superseded"
'

test_expect_success 'clone refuses a DIR that exists, and leaves it alone' '
	mkdir keep && echo precious >keep/file &&
	test_must_fail --code=128 xmap clone -q a.xmap keep 2>err &&
	grep "already exists" err &&
	test "$(cat keep/file)" = precious
'

test_expect_success 'setup: a peer to corrupt' '
	xmap clone -q a.xmap evil.xmap &&
	xmap -C a.xmap remote add evil ../evil.xmap &&
	node=$(git -C evil.xmap ls-tree -r main -- nodes | head -n 1) &&
	NODE_PATH=${node#*	} && NODE_BLOB=$(echo "$node" | cut -d" " -f3 | cut -f1) &&
	git -C evil.xmap branch good main
'

# refused WHAT: a.xmap's fetch from evil is refused (exit 1) naming WHAT, nothing changes.
refused() {
	snapshot a.xmap before &&
	test_must_fail --code=1 xmap -C a.xmap fetch -q evil 2>err &&
	grep "^error: refusing commit [0-9a-f]\{12\}: .*$1" err &&
	snapshot a.xmap after &&
	test_cmp before after &&
	! ls a.xmap | grep xmap-incoming
}

test_expect_success 'a tree with a ".." entry is refused' '
	git -C evil.xmap update-ref refs/heads/main good &&
	blob=$(echo junk | git -C evil.xmap hash-object -w --stdin) &&
	tree=$( { git -C evil.xmap ls-tree main && printf "100644 blob %s\t..\n" $blob; } | git -C evil.xmap mktree) &&
	peer_commit evil.xmap $tree &&
	refused "not part of an xmap state"
'

# replace_blob PATH BLOB: evil's main gets a commit with PATH pointing at BLOB.
replace_blob() {
	GIT_INDEX_FILE="$TRASH/evil.index" git -C evil.xmap read-tree good &&
	GIT_INDEX_FILE="$TRASH/evil.index" git -C evil.xmap update-index --add --cacheinfo "100644,$2,$1" &&
	tree=$(GIT_INDEX_FILE="$TRASH/evil.index" git -C evil.xmap write-tree) &&
	git -C evil.xmap update-ref refs/heads/main good &&
	peer_commit evil.xmap $tree
}

test_expect_success 'a node blob with a NaN pose is refused' '
	git -C evil.xmap cat-file blob $NODE_BLOB >node.bin &&
	python3 -c "
import struct, sys
b = bytearray(open(\"node.bin\", \"rb\").read())
b[-56:-48] = struct.pack(\"<d\", float(\"nan\"))
open(\"nan.bin\", \"wb\").write(b)" &&
	blob=$(git -C evil.xmap hash-object -w "$TRASH/nan.bin") &&
	replace_blob "$NODE_PATH" $blob &&
	refused "bad pose"
'

test_expect_success 'a truncated node blob is refused' '
	head -c 30 node.bin >short.bin &&
	blob=$(git -C evil.xmap hash-object -w "$TRASH/short.bin") &&
	replace_blob "$NODE_PATH" $blob &&
	refused "truncated"
'

test_expect_success 'an edge to a node the state does not hold is a frontier: accepted' '
	printf "{\"id\":\"%s\",\"edges\":[{\"to\":\"%s\"}]}\n" "$(uuid 1 ab000000)" "$(uuid 1 a0000000)" >edge.jsonl &&
	xmap init scratch.xmap >/dev/null &&
	printf "{\"id\":\"%s\"}\n" "$(uuid 1 a0000000)" | xmap -C scratch.xmap record --nodes - >/dev/null &&
	xmap -C scratch.xmap record --nodes "$TRASH/edge.jsonl" >/dev/null &&
	line=$(git -C scratch.xmap ls-tree -r main -- nodes | grep "$(uuid 1 ab000000)") &&
	git -C scratch.xmap cat-file blob $(echo "$line" | cut -d" " -f3 | cut -f1) >edge.bin &&
	python3 -c "
b = bytearray(open(\"edge.bin\", \"rb\").read())
i = b.find(bytes.fromhex(\"a0000000000040008000000000000001\"))
b[i:i+4] = bytes.fromhex(\"deadbeef\")
open(\"edge2.bin\", \"wb\").write(b)" &&
	blob=$(git -C evil.xmap hash-object -w "$TRASH/edge2.bin") &&
	# A new node with one edge: the summary grows by a node, an edge and the blob.
	git -C evil.xmap cat-file blob good:summary >summary &&
	python3 -c "
import os
s = dict(l.split() for l in open(\"summary\"))
s[\"nodes\"] = str(int(s[\"nodes\"]) + 1)
s[\"edges\"] = str(int(s[\"edges\"]) + 1)
s[\"bytes\"] = str(int(s[\"bytes\"]) + os.path.getsize(\"edge2.bin\"))
open(\"summary2\", \"w\").write(\"\".join(k + \" \" + s[k] + \"\\n\" for k in (\"nodes\", \"edges\", \"tombstones\", \"bytes\")))" &&
	sblob=$(git -C evil.xmap hash-object -w "$TRASH/summary2") &&
	GIT_INDEX_FILE="$TRASH/evil.index" git -C evil.xmap read-tree good &&
	GIT_INDEX_FILE="$TRASH/evil.index" git -C evil.xmap update-index --add --cacheinfo "100644,$blob,${line#*	}" &&
	GIT_INDEX_FILE="$TRASH/evil.index" git -C evil.xmap update-index --cacheinfo "100644,$sblob,summary" &&
	tree=$(GIT_INDEX_FILE="$TRASH/evil.index" git -C evil.xmap write-tree) &&
	git -C evil.xmap update-ref refs/heads/main good &&
	peer_commit evil.xmap $tree &&
	xmap -C a.xmap fetch -q evil &&
	xmap -C a.xmap fsck evil/main >out &&
	grep "^frontier 1$" out
'

test_expect_success 'a node stored under the wrong fan-out path is refused' '
	replace_blob "nodes/00/00/$(uuid 1 a0000000)" $NODE_BLOB &&
	refused "belongs at"
'

# The verifier does not take a blob on trust because the robot already holds it: under another
# kind of entry it is another claim.
test_expect_success 'a node blob the robot holds, placed as a match list, is refused' '
	replace_blob "matches/${NODE_PATH#nodes/}" $NODE_BLOB &&
	refused "not a version-1 match list"
'

test_expect_success 'a commit that takes a node out of the state without a tombstone is refused' '
	GIT_INDEX_FILE="$TRASH/evil.index" git -C evil.xmap read-tree good &&
	printf "0 0000000000000000000000000000000000000000\t%s\n" "$NODE_PATH" |
		GIT_INDEX_FILE="$TRASH/evil.index" git -C evil.xmap update-index --index-info &&
	tree=$(GIT_INDEX_FILE="$TRASH/evil.index" git -C evil.xmap write-tree) &&
	git -C evil.xmap update-ref refs/heads/main good &&
	peer_commit evil.xmap $tree &&
	refused "the node left the state without a tombstone"
'

test_expect_success 'after all that, an honest fetch from the same peer still works' '
	git -C evil.xmap update-ref refs/heads/main good &&
	xmap -C a.xmap fetch -q evil &&
	xmap -C a.xmap fsck >/dev/null
'

test_done
