#!/usr/bin/env bash
test_description='xmap fsck: clean on good repositories (components N), and each kind of
corrupt state, built with plain git plumbing, gives exit 1 and its problem id (including the
Γ_M entries: superseded content, matches, path memory, and the survivor rule)'
. "$(dirname "$0")/test-lib.sh"

U1=$(uuid 1) U2=$(uuid 2) U3=$(uuid 3) U9=$(uuid 9)
U20=$(uuid 20) U21=$(uuid 21) U22=$(uuid 22) U23=$(uuid 23)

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

# blob_path REPO REV UUID KIND: where REV keeps UUID under KIND (nodes, tombstones, superseded,
# matches or memory)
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
	echo "{\"components\":0,\"frontier_edges\":0,\"ok\":true,\"problems\":[]}" >expect &&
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
	echo "{\"components\":2,\"frontier_edges\":0,\"ok\":true,\"problems\":[]}" >expect &&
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

# U20 and U21 show one place and U20 ranks higher, so U21 is superseded by U20.
test_expect_success 'an edge into a superseded node joins the survivor' '
	cat >sup.jsonl <<-EOF &&
	{"id":"$U20","quality":{"vo_inliers":20}}
	{"id":"$U21","quality":{"vo_inliers":10}}
	{"id":"$U9","edges":[{"to":"$U21"}]}
	{"match":["$U20","$U21"],"score":0.5,"inliers":12}
	EOF
	xmap -C tomb record --nodes "$TRASH/sup.jsonl" >/dev/null &&
	xmap -C tomb show "$U21" >show &&
	grep "^superseded-by $U20 " show &&
	xmap -C tomb fsck >out &&
	echo "components 3" >expect &&
	test_cmp expect out
'

test_expect_success 'the edges of a superseded node join its survivor' '
	echo "{\"id\":\"$U22\",\"quality\":{\"vo_inliers\":20}}" >u22.jsonl &&
	xmap -C tomb record --nodes "$TRASH/u22.jsonl" >/dev/null &&
	xmap -C tomb fsck >out &&
	echo "components 4" >expect &&
	test_cmp expect out &&
	cat >u23.jsonl <<-EOF &&
	{"id":"$U23","quality":{"vo_inliers":10},"edges":[{"to":"$U1"}]}
	{"match":["$U22","$U23"],"score":0.5,"inliers":12}
	EOF
	xmap -C tomb record --nodes "$TRASH/u23.jsonl" >/dev/null &&
	xmap -C tomb show "$U23" >show &&
	grep "^superseded-by $U22 " show &&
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

test_expect_success 'an edge to an unknown id is a frontier, not a problem' '
	npath=$(blob_path donor HEAD $U3 nodes) &&
	test "$npath" = "$P3" &&
	node=$(copy_blob donor HEAD:$npath repo) &&
	sed "s|^100644 $O3 |100644 $node |" base.list >list &&
	bad_state list &&
	test_must_fail --code=1 xmap -C repo fsck bad >out &&
	grep "^frontier 1$" out &&
	# The donor node has an edge the lone node had not: the summary no longer adds up, and
	# that is the only problem.
	grep -v "^frontier \|^components " out >problems &&
	grep "^bad-summary summary: " problems &&
	test_line_count = 1 problems &&
	test_must_fail --code=1 xmap -C repo fsck --json bad >out.json &&
	grep "\"frontier_edges\":1" out.json
'

test_expect_success 'a node blob with mode 100755 in a subtree: bad-mode' '
	sed "s|^100644 \($O1 \)|100755 \1|" base.list >list &&
	bad_state list &&
	git -C repo ls-tree -r bad >tree &&
	grep "^100755 blob $O1	$P1\$" tree &&
	fsck_finds bad-mode "$P1" &&
	grep "^bad-mode $P1: mode 100755, want 100644$" out
'

test_expect_success 'a format file of another fan-out or choice policy: bad-format' '
	for f in "fanout 3\nchoice inliers" "fanout 2\nchoice memory" "fanout 2\nchoice appearance"; do
		format=$(printf "xmap-format 1\n$f\n" | git -C repo hash-object -w --stdin) &&
		sed "s|^\(100644\) [0-9a-f]* format\$|\1 $format format|" base.list >list &&
		bad_state list &&
		fsck_finds bad-format format &&
		grep "^bad-format format: differs from the repository.s format$" out || return 1
	done
'

test_expect_success 'a format file without the choice line: bad-format' '
	format=$(printf "xmap-format 1\nfanout 2\n" | git -C repo hash-object -w --stdin) &&
	sed "s|^\(100644\) [0-9a-f]* format\$|\1 $format format|" base.list >list &&
	bad_state list &&
	fsck_finds bad-format format &&
	grep "^bad-format format: malformed xmap format file$" out
'

# matched_pair REPO V20 V21: a new repository where U20 (vo_inliers V20) and U21 (V21) match
matched_pair() {
	xmap init "$1" >/dev/null &&
		cat >"$TRASH/pair.jsonl" <<-EOF &&
		{"id":"$U20","quality":{"vo_inliers":$2}}
		{"id":"$U21","quality":{"vo_inliers":$3}}
		{"match":["$U20","$U21"],"score":0.5,"inliers":12}
		EOF
		xmap -C "$1" record --nodes "$TRASH/pair.jsonl" >/dev/null
}

# Record cannot write a cycle (supersessions follow the γ order): take U20's record from a
# repository where U21 ranks higher and U21's from one where U20 does.
test_expect_success 'a supersession cycle: supersession-cycle' '
	matched_pair cyc1 1 2 &&
	matched_pair cyc2 2 1 &&
	xmap -C cyc1 show "$U20" >show &&
	grep "^superseded-by $U21 " show &&
	xmap -C cyc2 show "$U21" >show &&
	grep "^superseded-by $U20 " show &&
	p20=$(blob_path cyc1 HEAD $U20 tombstones) &&
	p21=$(blob_path cyc2 HEAD $U21 tombstones) &&
	t20=$(copy_blob cyc1 HEAD:$p20 repo) &&
	t21=$(copy_blob cyc2 HEAD:$p21 repo) &&
	{ cat base.list && echo "100644 $t20 $p20" && echo "100644 $t21 $p21"; } >list &&
	bad_state list &&
	fsck_finds supersession-cycle "$p20" &&
	grep "^supersession-cycle $p21: " out
'

# import_list FROM REV: the state of FROM at REV as "MODE OID PATH" lines, its blobs copied
# into repo.
import_list() {
	state_list "$1" "$2" >"$TRASH/import.ls" &&
		while read -r mode oid path; do
			copy_blob "$1" "$oid" repo >/dev/null || return 1
		done <"$TRASH/import.ls" &&
		cat "$TRASH/import.ls"
}

# swap LIST PATH OID: LIST with the blob at PATH replaced by OID
swap() {
	sed "s|^\([0-9]*\) [0-9a-f]* $2\$|\1 $3 $2|" "$1"
}

# A real Γ_M state: U1 (vo_inliers 10) superseded by U2 (vo_inliers 20), their matches, and U9
# with path memory. fsck checks that the state is what the rule derives from it.
test_expect_success 'setup: a repository with matches, a supersession and path memory' '
	xmap init gm >/dev/null &&
	cat >gm.jsonl <<-EOF &&
	{"id":"$U1","quality":{"vo_inliers":10}}
	{"id":"$U2","quality":{"vo_inliers":20}}
	{"id":"$U9"}
	{"match":["$U1","$U2"],"score":0.5,"inliers":12}
	{"visit":"$U9","count":3}
	EOF
	xmap -C gm record --nodes "$TRASH/gm.jsonl" >/dev/null &&
	xmap -C gm fsck >out &&
	echo "components 2" >expect &&
	test_cmp expect out &&
	M1=$(blob_path gm HEAD $U1 matches) &&
	M2=$(blob_path gm HEAD $U2 matches) &&
	T1=$(blob_path gm HEAD $U1 tombstones) &&
	S1=$(blob_path gm HEAD $U1 superseded) &&
	N2=$(blob_path gm HEAD $U2 nodes) &&
	Y9=$(blob_path gm HEAD $U9 memory) &&
	import_list gm HEAD >gm.list &&
	test_line_count = 10 gm.list &&
	bad_state gm.list &&
	xmap -C repo fsck bad >out &&
	test_cmp expect out
'

test_expect_success 'superseded content without a supersession record: bad-superseded' '
	p9=$(blob_path donor HEAD $U9 nodes) &&
	n9=$(copy_blob donor HEAD:$p9 repo) &&
	{ cat base.list && echo "100644 $n9 superseded/${p9#nodes/}"; } >list &&
	bad_state list &&
	fsck_finds bad-superseded "superseded/${p9#nodes/}" &&
	cat >expect <<-EOF &&
	bad-superseded superseded/${p9#nodes/}: superseded content without a supersession record
	components 2
	EOF
	test_cmp expect out
'

test_expect_success 'superseded content under a deletion tombstone: bad-superseded' '
	deletion=$(copy_blob donor HEAD:$(blob_path donor HEAD $U1 tombstones) repo) &&
	swap gm.list "$T1" $deletion >list &&
	bad_state list &&
	fsck_finds bad-superseded "$S1"
'

test_expect_success 'a supersession record without the superseded content: bad-tombstone' '
	grep -v " $S1\$" gm.list >list &&
	bad_state list &&
	fsck_finds bad-tombstone "$T1" &&
	grep "^bad-tombstone $T1: superseded, but superseded/ does not hold the node.s content$" out
'

test_expect_success 'a supersession by a node the state does not hold: bad-tombstone' '
	grep -v " $N2\$" gm.list >list &&
	bad_state list &&
	fsck_finds bad-tombstone "$T1" &&
	grep "^bad-tombstone $T1: superseded by $U2, which this state does not hold$" out
'

test_expect_success 'a match list that does not decode: bad-matches' '
	garbage=$(echo "not a match list" | git -C repo hash-object -w --stdin) &&
	{ cat base.list && echo "100644 $garbage ${M1}"; } >list &&
	bad_state list &&
	fsck_finds bad-matches "$M1"
'

test_expect_success 'matches of and with a node whose content the state does not hold: bad-matches' '
	grep -v " $S1\$" gm.list | grep -v " $T1\$" >list &&
	bad_state list &&
	fsck_finds bad-matches "$M1" &&
	grep "^bad-matches $M1: matches of a node whose content the state does not hold$" out &&
	grep "^bad-matches $M2: match with $U1, whose content the state does not hold$" out
'

test_expect_success 'a match that only one of its nodes lists: asymmetric-match' '
	m2=$(git -C gm rev-parse HEAD:$M2) &&
	{ cat base.list && echo "100644 $m2 $M2"; } >list &&
	bad_state list &&
	fsck_finds asymmetric-match "$M2" &&
	cat >expect <<-EOF &&
	asymmetric-match $M2: $U1 does not list this node
	components 2
	EOF
	test_cmp expect out
'

# Donors with the same nodes, matched with another score or another pose: their blobs give one
# end of the pair, or the supersession record, a verdict the other end does not share.
test_expect_success 'a match its two nodes list with other scores: asymmetric-match' '
	xmap init gm6 >/dev/null &&
	sed "s/\"score\":0.5/\"score\":0.75/" gm.jsonl >gm6.jsonl &&
	xmap -C gm6 record --nodes "$TRASH/gm6.jsonl" >/dev/null &&
	m2=$(copy_blob gm6 HEAD:$M2 repo) &&
	swap gm.list "$M2" $m2 >list &&
	bad_state list &&
	fsck_finds asymmetric-match "$M1" &&
	grep "^asymmetric-match $M1: $U2 lists this node with another score, inliers or a pose that is not the inverse$" out &&
	test_line_count = 2 out
'

test_expect_success 'a supersession whose pose is not the match pose: bad-tombstone' '
	xmap init gm7 >/dev/null &&
	sed "s/\"inliers\":12}/\"inliers\":12,\"translation\":[1,0,0]}/" gm.jsonl >gm7.jsonl &&
	xmap -C gm7 record --nodes "$TRASH/gm7.jsonl" >/dev/null &&
	t1=$(copy_blob gm7 HEAD:$T1 repo) &&
	swap gm.list "$T1" $t1 >list &&
	bad_state list &&
	fsck_finds bad-tombstone "$T1" &&
	grep "^bad-tombstone $T1: the pose of the supersession is not $U2.s match pose for this node$" out &&
	test_line_count = 2 out
'

test_expect_success 'path memory of a node whose content the state does not hold: bad-memory' '
	y9=$(git -C gm rev-parse HEAD:$Y9) &&
	{ cat base.list && echo "100644 $y9 $Y9"; } >list &&
	bad_state list &&
	fsck_finds bad-memory "$Y9" &&
	cat >expect <<-EOF &&
	bad-memory $Y9: path memory of a node whose content the state does not hold
	components 2
	EOF
	test_cmp expect out
'

test_expect_success 'path memory that does not decode: bad-memory' '
	garbage=$(echo "not path memory" | git -C repo hash-object -w --stdin) &&
	swap gm.list "$Y9" $garbage >list &&
	bad_state list &&
	fsck_finds bad-memory "$Y9"
'

# negate_w FILE: flips the sign of the one 1.0 (the w of an identity rotation) in the blob FILE,
# which leaves the rotation (-1, 0, 0, 0): a unit quaternion, but not of the canonical sign.
negate_w() {
	python3 -c '
import sys
b = open(sys.argv[1], "rb").read()
one = bytes.fromhex("000000000000f03f")
assert b.count(one) == 1, b.count(one)
open(sys.argv[1], "wb").write(b.replace(one, bytes.fromhex("000000000000f0bf")))
' "$1"
}

test_expect_success 'a supersession record or a match with a non-canonical rotation: bad-pose' '
	git -C gm cat-file blob HEAD:$T1 >tomb.bin &&
	negate_w tomb.bin &&
	blob=$(git -C repo hash-object -w "$TRASH/tomb.bin") &&
	swap gm.list "$T1" $blob >list &&
	bad_state list &&
	fsck_finds bad-pose "$T1" &&
	grep "^bad-pose $T1: bad pose: rotation sign is not canonical" out &&
	git -C gm cat-file blob HEAD:$M2 >match.bin &&
	negate_w match.bin &&
	blob=$(git -C repo hash-object -w "$TRASH/match.bin") &&
	swap gm.list "$M2" $blob >list &&
	bad_state list &&
	fsck_finds bad-pose "$M2"
'

# In base.list U1 and U2 have no vo_inliers: equal values, so the greater UUID (U2) ranks higher.
test_expect_success 'a live node matched with one that ranks higher: wrong-survivor' '
	m1=$(git -C gm rev-parse HEAD:$M1) &&
	m2=$(git -C gm rev-parse HEAD:$M2) &&
	{ cat base.list && echo "100644 $m1 $M1" && echo "100644 $m2 $M2"; } >list &&
	bad_state list &&
	fsck_finds wrong-survivor "$P1" &&
	cat >expect <<-EOF &&
	wrong-survivor $P1: live, but it matches $U2, which γ ranks higher
	components 2
	EOF
	test_cmp expect out
'

test_expect_success 'a superseded node that ranks higher than its survivor: wrong-survivor' '
	xmap init gm5 >/dev/null &&
	echo "{\"id\":\"$U2\",\"quality\":{\"vo_inliers\":5}}" >gm5.jsonl &&
	xmap -C gm5 record --nodes "$TRASH/gm5.jsonl" >/dev/null &&
	n2=$(copy_blob gm5 HEAD:$N2 repo) &&
	swap gm.list "$N2" $n2 >list &&
	bad_state list &&
	fsck_finds wrong-survivor "$T1" &&
	grep "^wrong-survivor $T1: superseded, but no node it matches ranks higher$" out &&
	grep "^wrong-survivor $N2: live, but it matches $U1, which γ ranks higher$" out &&
	test_line_count = 3 out
'

test_expect_success 'a supersession that does not name the highest-ranked match: wrong-survivor' '
	xmap init gm3 >/dev/null &&
	cat >gm3.jsonl <<-EOF &&
	{"id":"$U1","quality":{"vo_inliers":10}}
	{"id":"$U2","quality":{"vo_inliers":20}}
	{"id":"$U3","quality":{"vo_inliers":30}}
	{"match":["$U1","$U2"],"score":0.5,"inliers":12}
	{"match":["$U1","$U3"],"score":0.5,"inliers":12}
	EOF
	xmap -C gm3 record --nodes "$TRASH/gm3.jsonl" >/dev/null &&
	xmap -C gm3 show "$U1" >show &&
	grep "^superseded-by $U3 " show &&
	xmap -C gm3 fsck >/dev/null &&
	import_list gm3 HEAD >gm3.list &&
	t1=$(git -C gm rev-parse HEAD:$T1) &&
	swap gm3.list "$T1" $t1 >list &&
	bad_state list &&
	fsck_finds wrong-survivor "$T1" &&
	cat >expect <<-EOF &&
	wrong-survivor $T1: superseded by $U2, but γ ranks $U3 highest
	components 2
	EOF
	test_cmp expect out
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
