#!/usr/bin/env bash
test_description='xmap fsck: clean on good repositories (components N), and each kind of
corrupt state, built with plain git plumbing, gives exit 1 and its problem id'
. "$(dirname "$0")/test-lib.sh"

U1=$(uuid 1) U2=$(uuid 2) U3=$(uuid 3) U9=$(uuid 9)
U20=$(uuid 20) U21=$(uuid 21)

# build_tree REPO LIST: writes with git mktree the nested trees described by LIST, lines of
# "MODE OID PATH", and prints the oid of the root tree.
build_tree() {
	local repo=$1 list=$2 dir
	{
		while read -r mode oid path; do
			case $path in
			*/*) ;;
			*) printf "%s blob %s\t%s\n" "$mode" "$oid" "$path" ;;
			esac
		done <"$list"
		for dir in $(sed -n "s|^[0-9]* [0-9a-f]* \([^/]*\)/.*|\1|p" "$list" | sort -u); do
			sed -n "s|^\([0-9]* [0-9a-f]*\) $dir/|\1 |p" "$list" >"$list.$dir" &&
				printf "040000 tree %s\t%s\n" "$(build_tree "$repo" "$list.$dir")" "$dir" || return 1
		done
	} >"$list.mktree" &&
		git -C "$repo" mktree <"$list.mktree"
}

# bad_state LIST: a commit of the tree LIST on top of HEAD, at refs/heads/bad (HEAD stays).
bad_state() {
	tree=$(build_tree repo "$1") &&
		commit=$(git_commit_tree repo -p HEAD -m corrupt "$tree") &&
		git -C repo update-ref refs/heads/bad "$commit"
}

# the "MODE OID PATH" lines of a revision's state
state_list() { # REPO REV
	git -C "$1" ls-tree -r "$2" >"$TRASH/ls-tree.out" &&
		sed "s/ blob \([0-9a-f]*\)	/ \1 /" "$TRASH/ls-tree.out"
}

# copy_blob FROM OBJECT TO: writes the blob OBJECT of repository FROM into TO, prints its oid
copy_blob() {
	git -C "$1" cat-file blob "$2" >"$TRASH/blob.copy" &&
		git -C "$3" hash-object -w "$TRASH/blob.copy"
}

# fsck_finds ID OBJECT: fsck of refs/heads/bad exits 1 and reports ID for OBJECT.
fsck_finds() {
	test_must_fail --code=1 xmap -C repo fsck bad >out 2>err &&
		test_must_be_empty err &&
		grep "^$1 $2: " out &&
		tail -n 1 out | grep "^components [0-9]*$" &&
		test_must_fail --code=1 xmap -C repo fsck --json bad >json &&
		test "$(json_get json "j[\"ok\"]")" = false &&
		json_get json "[p[\"id\"] + \" \" + p[\"object\"] for p in j[\"problems\"]]" >ids &&
		grep "\"$1 $2\"" ids
}

# blob_path REPO REV UUID KIND: where REV keeps UUID under nodes/ or tombstones/
blob_path() {
	git -C "$1" ls-tree -r --name-only "$2" "$4" >"$TRASH/paths.out" &&
		grep "/$3\$" "$TRASH/paths.out"
}

test_expect_success 'fsck of an empty repository is clean: components 0' '
	xmap init repo >/dev/null &&
	xmap -C repo fsck >out 2>err &&
	echo "components 0" >expect &&
	test_cmp expect out &&
	test_must_be_empty err &&
	xmap -C repo fsck --json >out &&
	echo "{\"components\":0,\"ok\":true,\"problems\":[]}" >expect &&
	test_cmp expect out
'

test_expect_success 'setup: U2 -> U1 and a lone U3' '
	printf "{\"id\":\"%s\"}\n{\"id\":\"%s\",\"edges\":[{\"to\":\"%s\"}]}\n{\"id\":\"%s\"}\n" \
		"$U1" "$U2" "$U1" "$U3" >base.jsonl &&
	xmap -C repo record --nodes "$TRASH/base.jsonl" >/dev/null &&
	state_list repo HEAD >base.list &&
	P1=$(blob_path repo HEAD $U1 nodes) &&
	P2=$(blob_path repo HEAD $U2 nodes) &&
	P3=$(blob_path repo HEAD $U3 nodes) &&
	O1=$(git -C repo rev-parse HEAD:$P1) &&
	O2=$(git -C repo rev-parse HEAD:$P2) &&
	O3=$(git -C repo rev-parse HEAD:$P3)
'

test_expect_success 'fsck of a good map is clean and counts its components' '
	xmap -C repo fsck >out &&
	echo "components 2" >expect &&
	test_cmp expect out &&
	xmap -C repo fsck --json >out &&
	echo "{\"components\":2,\"ok\":true,\"problems\":[]}" >expect &&
	test_cmp expect out
'

test_expect_success 'fsck REV checks that revision' '
	xmap -C repo fsck HEAD~1 >out &&
	echo "components 0" >expect &&
	test_cmp expect out
'

test_expect_success 'components join through an edge and split when it goes' '
	make_nodes 4 a0000000 --edges >chain.jsonl &&
	xmap -C repo record --nodes "$TRASH/chain.jsonl" >/dev/null &&
	xmap -C repo fsck >out &&
	echo "components 3" >expect &&
	test_cmp expect out &&
	printf "{\"id\":\"%s\",\"edges\":[{\"to\":\"%s\"},{\"to\":\"%s\"}]}\n" \
		"$U9" "$U3" "$(uuid 4 a0000000)" >join.jsonl &&
	xmap -C repo record --nodes "$TRASH/join.jsonl" >/dev/null &&
	xmap -C repo fsck >out &&
	echo "components 2" >expect &&
	test_cmp expect out &&
	xmap -C repo delete "$U9" >/dev/null &&
	xmap -C repo fsck >out &&
	echo "components 3" >expect &&
	test_cmp expect out &&
	xmap -C repo delete $(for i in 1 2 3 4; do uuid $i a0000000 && echo; done) >/dev/null &&
	xmap -C repo fsck >out &&
	echo "components 2" >expect &&
	test_cmp expect out
'

test_expect_success 'a map with tombstones and edges into deleted nodes is clean' '
	xmap init tomb >/dev/null &&
	make_nodes 3 --edges >t.jsonl &&
	xmap -C tomb record --nodes "$TRASH/t.jsonl" >/dev/null &&
	xmap -C tomb delete "$U2" >/dev/null &&
	xmap -C tomb fsck >out &&
	echo "components 2" >expect &&
	test_cmp expect out
'

test_expect_success 'an edge into a superseded node joins the survivor' '
	printf "{\"id\":\"%s\"}\n{\"tombstone\":\"%s\",\"superseded_by\":\"%s\"}\n{\"id\":\"%s\",\"edges\":[{\"to\":\"%s\"}]}\n" \
		"$U20" "$U21" "$U20" "$U9" "$U21" >sup.jsonl &&
	xmap -C tomb record --nodes "$TRASH/sup.jsonl" >/dev/null &&
	xmap -C tomb fsck >out &&
	echo "components 3" >expect &&
	test_cmp expect out
'

test_expect_success 'the crafted-state helper rebuilds the real state exactly' '
	tree=$(build_tree repo base.list) &&
	test "$tree" = "$(git -C repo rev-parse HEAD~4^{tree})" &&
	git -C repo update-ref refs/heads/base HEAD~4 &&
	xmap -C repo fsck base >out &&
	echo "components 2" >expect &&
	test_cmp expect out
'

test_expect_success 'a node blob of garbage: bad-blob' '
	garbage=$(echo "not a node" | git -C repo hash-object -w --stdin) &&
	sed "s|^100644 $O2 |100644 $garbage |" base.list >list &&
	bad_state list &&
	fsck_finds bad-blob "$P2"
'

test_expect_success 'a node at the wrong fan-out path: path-mismatch' '
	wrong=nodes/00/00/$U1 &&
	test "$wrong" != "$P1" &&
	sed "s|$P1\$|$wrong|" base.list >list &&
	bad_state list &&
	fsck_finds path-mismatch "$wrong" &&
	grep "^path-mismatch $wrong: belongs at '"'"'$P1'"'"'$" out
'

test_expect_success 'a node blob at the path of another id: path-mismatch' '
	sed "s|^100644 $O3 |100644 $O1 |" base.list >list &&
	bad_state list &&
	fsck_finds path-mismatch "$P3" &&
	grep "blob holds node $U1" out
'

test_expect_success 'a stray entry at the root: bad-path' '
	readme=$(echo "hello" | git -C repo hash-object -w --stdin) &&
	{ cat base.list && echo "100644 $readme README"; } >list &&
	bad_state list &&
	fsck_finds bad-path README &&
	cat >expect <<-\EOF &&
	bad-path README: not part of an xmap state
	components 2
	EOF
	test_cmp expect out
'

test_expect_success 'a non-fan-out directory or a non-canonical name: bad-path' '
	dir3=${P3%/*} &&
	for name in "{$U3}" "${U3%-*}" "$U3.node" "${U3%?}A"; do
		sed "s|$P3\$|$dir3/$name|" base.list >list &&
		bad_state list &&
		fsck_finds bad-path "$dir3/$name" &&
		grep "^bad-path $dir3/$name: not a canonical UUID$" out || return 1
	done &&
	sed "s|$P3\$|nodes/zz/${P3#nodes/*/}|" base.list >list &&
	bad_state list &&
	fsck_finds bad-path "nodes/zz"
'

test_expect_success 'a wrong summary: bad-summary' '
	bytes=$(git -C repo cat-file -s $O1) &&
	bytes=$((bytes + $(git -C repo cat-file -s $O2) + $(git -C repo cat-file -s $O3))) &&
	summary=$(printf "nodes 4\nedges 1\ntombstones 0\nbytes %s\n" $bytes | git -C repo hash-object -w --stdin) &&
	sed "s|^\(100644\) [0-9a-f]* summary\$|\1 $summary summary|" base.list >list &&
	bad_state list &&
	fsck_finds bad-summary summary &&
	cat >expect <<-EOF &&
	bad-summary summary: says 4 nodes, 1 edges, 0 tombstones, $bytes bytes; the state holds 3, 1, 0, $bytes
	components 2
	EOF
	test_cmp expect out
'

test_expect_success 'a malformed summary: bad-summary' '
	summary=$(printf "nodes 3\nedges 1\n" | git -C repo hash-object -w --stdin) &&
	sed "s|^\(100644\) [0-9a-f]* summary\$|\1 $summary summary|" base.list >list &&
	bad_state list &&
	fsck_finds bad-summary summary
'

test_expect_success 'setup: a second repository to make real blobs in' '
	xmap init donor >/dev/null &&
	printf "{\"id\":\"%s\"}\n{\"id\":\"%s\"}\n{\"id\":\"%s\",\"edges\":[{\"to\":\"%s\"}]}\n" \
		"$U1" "$U9" "$U3" "$U9" >donor.jsonl &&
	xmap -C donor record --nodes "$TRASH/donor.jsonl" >/dev/null &&
	xmap -C donor delete "$U1" >/dev/null
'

test_expect_success 'a node both live and tombstoned: live-and-tombstoned' '
	tpath=$(blob_path donor HEAD $U1 tombstones) &&
	tomb=$(copy_blob donor HEAD:$tpath repo) &&
	test "$tomb" = "$(git -C donor rev-parse HEAD:$tpath)" &&
	{ cat base.list && echo "100644 $tomb $tpath"; } >list &&
	bad_state list &&
	fsck_finds live-and-tombstoned "$tpath"
'

test_expect_success 'an edge to an unknown id: dangling-edge' '
	npath=$(blob_path donor HEAD $U3 nodes) &&
	test "$npath" = "$P3" &&
	node=$(copy_blob donor HEAD:$npath repo) &&
	sed "s|^100644 $O3 |100644 $node |" base.list >list &&
	bad_state list &&
	fsck_finds dangling-edge "$P3" &&
	grep "^dangling-edge $P3: edge to $U9, which is neither live nor tombstoned$" out
'

test_expect_success 'a node blob with mode 100755 in a subtree: bad-mode' '
	sed "s|^100644 \($O1 \)|100755 \1|" base.list >list &&
	bad_state list &&
	git -C repo ls-tree -r bad >tree &&
	grep "^100755 blob $O1	$P1\$" tree &&
	fsck_finds bad-mode "$P1" &&
	grep "^bad-mode $P1: mode 100755, want 100644$" out
'

test_expect_success 'a format file of another fan-out: bad-format' '
	format=$(printf "xmap-format 1\nfanout 3\n" | git -C repo hash-object -w --stdin) &&
	sed "s|^\(100644\) [0-9a-f]* format\$|\1 $format format|" base.list >list &&
	bad_state list &&
	fsck_finds bad-format format
'

test_expect_success 'a supersession cycle: supersession-cycle' '
	xmap init cyc1 >/dev/null &&
	xmap init cyc2 >/dev/null &&
	printf "{\"tombstone\":\"%s\",\"superseded_by\":\"%s\"}\n{\"tombstone\":\"%s\"}\n" "$U20" "$U21" "$U21" >c1.jsonl &&
	printf "{\"tombstone\":\"%s\",\"superseded_by\":\"%s\"}\n{\"tombstone\":\"%s\"}\n" "$U21" "$U20" "$U20" >c2.jsonl &&
	xmap -C cyc1 record --nodes "$TRASH/c1.jsonl" >/dev/null &&
	xmap -C cyc2 record --nodes "$TRASH/c2.jsonl" >/dev/null &&
	p20=$(blob_path cyc1 HEAD $U20 tombstones) &&
	p21=$(blob_path cyc2 HEAD $U21 tombstones) &&
	t20=$(copy_blob cyc1 HEAD:$p20 repo) &&
	t21=$(copy_blob cyc2 HEAD:$p21 repo) &&
	{ cat base.list && echo "100644 $t20 $p20" && echo "100644 $t21 $p21"; } >list &&
	bad_state list &&
	fsck_finds supersession-cycle "$p20" &&
	grep "^supersession-cycle $p21: " out
'

test_expect_success 'fsck without REV checks HEAD' '
	readme=$(echo "hello" | git -C repo hash-object -w --stdin) &&
	{ cat base.list && echo "100644 $readme README"; } >list &&
	bad_state list &&
	good=$(git -C repo rev-parse HEAD) &&
	git -C repo update-ref refs/heads/main bad &&
	test_must_fail --code=1 xmap -C repo fsck >out &&
	grep "^bad-path README: " out &&
	git -C repo update-ref refs/heads/main $good &&
	xmap -C repo fsck
'

test_expect_success 'the corrupt states are still valid git: git fsck --strict passes' '
	git -C repo fsck --strict --no-progress --no-dangling
'

test_done
