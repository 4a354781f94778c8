#!/usr/bin/env bash
test_description='xmap record: one patch from JSON lines, from a file or stdin; its output,
--json, commit trailers, agents, determinism across robots, and git fsck after every write'
. "$(dirname "$0")/test-lib.sh"

# After every write the repository must pass git fsck --strict and xmap fsck.
check_repo() { # REPO
	git -C "$1" fsck --strict --no-progress &&
		xmap -C "$1" fsck >"$TRASH/fsck.out" &&
		grep "^components [0-9]*$" "$TRASH/fsck.out"
}

test_expect_success 'record from a file' '
	xmap init repo >/dev/null &&
	make_nodes 3 --edges >three.jsonl &&
	xmap -C repo record --nodes "$TRASH/three.jsonl" >out 2>err &&
	test_must_be_empty err &&
	head=$(git -C repo rev-parse HEAD) &&
	state=$(git -C repo rev-parse HEAD^{tree}) &&
	echo "recorded $(printf %.12s $head) state $(printf %.12s $state): 3 inserted, 0 deleted" >expect &&
	test_cmp expect out &&
	check_repo repo
'

test_expect_success 'the patch is one commit on main whose parent is the root' '
	git -C repo rev-list main >commits &&
	test_line_count = 2 commits &&
	git -C repo rev-parse HEAD~1 >actual &&
	xmap init root-only >/dev/null &&
	git -C root-only rev-parse HEAD >expect &&
	test_cmp expect actual
'

test_expect_success 'the commit message carries the trailers' '
	git -C repo log -1 --format=%B >actual &&
	cat >expect <<-\EOF &&
	record 3 inserted, 0 deleted

	Xmap-Agent: anonymous
	Xmap-Inserted: 3
	Xmap-Deleted: 0

	EOF
	test_cmp expect actual &&
	git -C repo log -1 --format="%(trailers:only,unfold)" >actual &&
	cat >expect <<-\EOF &&
	Xmap-Agent: anonymous
	Xmap-Inserted: 3
	Xmap-Deleted: 0

	EOF
	test_cmp expect actual
'

test_expect_success 'author and committer are AGENT <AGENT@xmap> at the pinned date' '
	git -C repo log -1 --format="%an <%ae> %at %ai|%cn <%ce> %ct" >actual &&
	echo "anonymous <anonymous@xmap> 1700000000 2023-11-14 22:13:20 +0000|anonymous <anonymous@xmap> 1700000000" >expect &&
	test_cmp expect actual
'

test_expect_success 'the state tree holds format, nodes, summary and the vocabulary' '
	git -C repo cat-file -p HEAD^{tree} >tree &&
	sed "s/ [0-9a-f]\{40\}	/ OID	/" tree >actual &&
	cat >expect <<-\EOF &&
	100644 blob OID	format
	040000 tree OID	nodes
	100644 blob OID	summary
	100644 blob OID	vocabulary
	EOF
	test_cmp expect actual &&
	git -C repo ls-tree -r --name-only HEAD nodes >paths &&
	test_line_count = 3 paths &&
	for i in 1 2 3; do
		grep "^nodes/[0-9a-f][0-9a-f]/[0-9a-f][0-9a-f]/$(uuid $i)$" paths || return 1
	done
'

test_expect_success 'the summary counts the state' '
	git -C repo ls-tree -r -l HEAD nodes >blobs &&
	bytes=$(awk "{ s += \$4 } END { print s }" blobs) &&
	printf "nodes 3\nedges 2\ntombstones 0\nbytes %s\n" "$bytes" >expect &&
	git -C repo cat-file blob HEAD:summary >actual &&
	test_cmp expect actual
'

test_expect_success 'xmap state is the tree of HEAD' '
	git -C repo rev-parse HEAD^{tree} >expect &&
	xmap -C repo state >actual &&
	test_cmp expect actual
'

test_expect_success 'record from stdin (-)' '
	make_nodes 2 --edges --start=4 >more.jsonl &&
	xmap -C repo record --nodes - <more.jsonl >out 2>err &&
	test_must_be_empty err &&
	head=$(git -C repo rev-parse HEAD) &&
	state=$(git -C repo rev-parse HEAD^{tree}) &&
	echo "recorded $(printf %.12s $head) state $(printf %.12s $state): 2 inserted, 0 deleted" >expect &&
	test_cmp expect out &&
	xmap -C repo stats >stats &&
	grep "^nodes 5$" stats &&
	grep "^edges 4$" stats &&
	check_repo repo
'

test_expect_success 'record --json prints commit, state, inserted and deleted' '
	make_nodes 1 --start=6 >six.jsonl &&
	xmap -C repo record --json --nodes "$TRASH/six.jsonl" >out &&
	test_json_valid out &&
	json_get out "sorted(j.keys())" >actual &&
	echo "[\"commit\", \"deleted\", \"inserted\", \"state\"]" >expect &&
	test_cmp expect actual &&
	test "$(json_get out "j[\"commit\"]")" = "$(git -C repo rev-parse HEAD)" &&
	test "$(json_get out "j[\"state\"]")" = "$(git -C repo rev-parse HEAD^{tree})" &&
	test "$(json_get out "j[\"inserted\"]")" = 1 &&
	test "$(json_get out "j[\"deleted\"]")" = 0 &&
	test_line_count = 1 out &&
	check_repo repo
'

test_expect_success '-m sets the subject' '
	make_nodes 1 --start=7 >seven.jsonl &&
	xmap -C repo record -m "survey of dock 4" --nodes "$TRASH/seven.jsonl" >/dev/null &&
	git -C repo log -1 --format=%s >actual &&
	echo "survey of dock 4" >expect &&
	test_cmp expect actual &&
	git -C repo log -1 --format=%B >msg &&
	grep "^Xmap-Inserted: 1$" msg &&
	check_repo repo
'

test_expect_success 'delete lines in a record patch tombstone live nodes' '
	printf "{\"delete\": \"%s\"}\n" "$(uuid 7)" >del.jsonl &&
	xmap -C repo record --nodes "$TRASH/del.jsonl" >out &&
	grep ": 0 inserted, 1 deleted$" out &&
	git -C repo log -1 --format=%B >msg &&
	grep "^Xmap-Deleted: 1$" msg &&
	xmap -C repo stats >stats &&
	grep "^tombstones 1$" stats &&
	check_repo repo
'

test_expect_success 'empty lines, blanks and CRLF line ends are accepted' '
	xmap init crlf >/dev/null &&
	make_nodes 2 >two.jsonl &&
	{ echo; head -n 1 two.jsonl; printf "   \t\n"; tail -n 1 two.jsonl; echo; } >spaced.jsonl &&
	sed "s/\$/\r/" two.jsonl >crlf.jsonl &&
	xmap init plain-lf >/dev/null &&
	xmap -C crlf record --nodes "$TRASH/crlf.jsonl" >out &&
	grep ": 2 inserted, 0 deleted$" out &&
	xmap -C plain-lf record --nodes "$TRASH/spaced.jsonl" >out &&
	grep ": 2 inserted, 0 deleted$" out &&
	test "$(xmap -C crlf state)" = "$(xmap -C plain-lf state)"
'

test_expect_success 'an edge may point at a node later in the same patch' '
	xmap init fwd >/dev/null &&
	printf "{\"id\":\"%s\",\"edges\":[{\"to\":\"%s\"}]}\n{\"id\":\"%s\"}\n" \
		"$(uuid 1)" "$(uuid 2)" "$(uuid 2)" >fwd.jsonl &&
	xmap -C fwd record --nodes "$TRASH/fwd.jsonl" >/dev/null &&
	xmap -C fwd stats >stats &&
	grep "^edges 1$" stats &&
	check_repo fwd
'

test_expect_success 'two robots recording the same nodes get the same state id' '
	xmap init --agent robot-a a.xmap >/dev/null &&
	xmap init --agent robot-b b.xmap >/dev/null &&
	make_nodes 6 --edges --agent=robot-a >shared.jsonl &&
	xmap -C a.xmap record --nodes "$TRASH/shared.jsonl" >/dev/null &&
	# robot b: other agent, message and time, two patches, lines in another order
	tail -n 3 shared.jsonl >late.jsonl &&
	head -n 3 shared.jsonl | sort -r >early.jsonl &&
	GIT_COMMITTER_DATE="@1700009999 +0200" \
		xmap -C b.xmap record -m "first half" --nodes "$TRASH/early.jsonl" >/dev/null &&
	xmap -C b.xmap record --agent robot-c --nodes "$TRASH/late.jsonl" >/dev/null &&
	xmap -C a.xmap state >state-a &&
	xmap -C b.xmap state >state-b &&
	test_cmp state-a state-b &&
	test "$(git -C a.xmap rev-parse HEAD)" != "$(git -C b.xmap rev-parse HEAD)" &&
	check_repo a.xmap &&
	check_repo b.xmap
'

test_expect_success 'the same node written differently gives the same bytes' '
	xmap init canon1 >/dev/null &&
	xmap init canon2 >/dev/null &&
	id=$(uuid 9) &&
	to=$(uuid 8) &&
	cat >c1.jsonl <<-EOF &&
	{"id":"$to","agent":"r1"}
	{"id":"$id","agent":"r1","t":2,"quality":{"b":1,"a":2},"edges":[{"to":"$to","rotation":[1,0,0,0],"translation":[0,0,0],"kind":"odometry"}]}
	EOF
	cat >c2.jsonl <<-EOF &&
	{"agent":"r1","id":"$to"}
	{"edges":[{"to":"$to","rotation":[-1,0,0,0]}],"quality":{"a":2.0,"b":1e0},"t":2.0,"agent":"r1","id":"$id"}
	EOF
	xmap -C canon1 record --nodes "$TRASH/c1.jsonl" >/dev/null &&
	xmap -C canon2 record --agent someone-else --nodes "$TRASH/c2.jsonl" >/dev/null &&
	test "$(xmap -C canon1 state)" = "$(xmap -C canon2 state)"
'

test_expect_success 'a node without agent takes the agent of the command' '
	xmap init agents >/dev/null &&
	printf "{\"id\":\"%s\"}\n" "$(uuid 1)" >a1.jsonl &&
	xmap -C agents record --agent scout-1 --nodes "$TRASH/a1.jsonl" >/dev/null &&
	xmap -C agents show "$(uuid 1)" >show &&
	grep "^agent scout-1$" show &&
	git -C agents log -1 --format=%an >actual &&
	echo scout-1 >expect &&
	test_cmp expect actual
'

test_expect_success 'the agent comes from --agent, else xmap.agent, else user.name, else anonymous' '
	xmap init who >/dev/null &&
	rec() {
		printf "{\"id\":\"%s\"}\n" "$(uuid $1)" >who.jsonl &&
		xmap -C who record --nodes - "${@:2}" <who.jsonl >/dev/null
	} &&
	git config --global user.name tester &&
	rec 1 &&
	git config --global user.name "A U Thor" &&
	rec 2 &&
	git -C who config xmap.agent local-robot &&
	rec 3 &&
	rec 4 --agent flag-robot &&
	git -C who log -4 --format=%an >actual &&
	cat >expect <<-\EOF &&
	flag-robot
	local-robot
	anonymous
	tester
	EOF
	test_cmp expect actual &&
	git config --global --unset user.name
'

test_expect_success 'a bad --agent is refused (exit 1) and writes nothing' '
	repo_snapshot repo before &&
	test_must_fail --code=1 xmap -C repo record --agent "no spaces" --nodes "$TRASH/six.jsonl" >out 2>err &&
	test_must_be_empty out &&
	test_line_count = 1 err &&
	grep "^error: bad agent name" err &&
	test_repo_unchanged repo before
'

test_expect_success 'GIT_COMMITTER_DATE sets the commit time; a malformed one is refused' '
	xmap init dates >/dev/null &&
	make_nodes 1 >d1.jsonl &&
	GIT_COMMITTER_DATE="@1234567890 -0130" xmap -C dates record --nodes "$TRASH/d1.jsonl" >/dev/null &&
	git -C dates log -1 --format="%ct %cd" --date=raw >actual &&
	echo "1234567890 1234567890 -0130" >expect &&
	test_cmp expect actual &&
	repo_snapshot dates before &&
	make_nodes 1 --start=2 >d2.jsonl &&
	test_must_fail --code=1 env GIT_COMMITTER_DATE="yesterday" \
		"$XMAP" -C dates record --nodes "$TRASH/d2.jsonl" 2>err &&
	test_line_count = 1 err &&
	grep "^error: GIT_COMMITTER_DATE" err &&
	test_repo_unchanged dates before
'

test_expect_success 'GIT_COMMITTER_DATE may omit the offset; GIT_AUTHOR_DATE is the fallback' '
	make_nodes 1 --start=3 >d3.jsonl &&
	GIT_COMMITTER_DATE="@1600000000" xmap -C dates record --nodes "$TRASH/d3.jsonl" >/dev/null &&
	git -C dates log -1 --format="%at %ad|%ct %cd" --date=raw >actual &&
	echo "1600000000 1600000000 +0000|1600000000 1600000000 +0000" >expect &&
	test_cmp expect actual &&
	make_nodes 1 --start=4 >d4.jsonl &&
	env -u GIT_COMMITTER_DATE GIT_AUTHOR_DATE="@1500000000 +0100" \
		"$XMAP" -C dates record --nodes "$TRASH/d4.jsonl" >/dev/null &&
	git -C dates log -1 --format="%at %ad|%ct %cd" --date=raw >actual &&
	echo "1500000000 1500000000 +0100|1500000000 1500000000 +0100" >expect &&
	test_cmp expect actual
'

test_expect_success 'malformed dates are refused (exit 1) and write nothing' '
	repo_snapshot dates before &&
	make_nodes 1 --start=5 >d5.jsonl &&
	for d in "1700000000 +0000" "@1700000000 +01" "@1700000000 +0160" "@1700000000 0100" \
		"@17e8 +0000" "@1700000000 +0000 x" "@99999999999999999999 +0000"; do
		test_must_fail --code=1 env GIT_COMMITTER_DATE="$d" \
			"$XMAP" -C dates record --nodes "$TRASH/d5.jsonl" 2>err &&
		test_line_count = 1 err &&
		grep "^error: GIT_COMMITTER_DATE must look like" err &&
		test_repo_unchanged dates before || { echo "failed: $d"; return 1; }
	done
'

# BUG (see the report): a negative time is not the @SECONDS form, and git cannot read the
# commit it gives (git fsck --strict: badDateOverflow).
test_expect_success 'a negative GIT_COMMITTER_DATE is refused (exit 1)' '
	repo_snapshot dates before &&
	make_nodes 1 --start=6 >d6.jsonl &&
	test_must_fail --code=1 env GIT_COMMITTER_DATE="@-5 +0000" \
		"$XMAP" -C dates record --nodes "$TRASH/d6.jsonl" 2>err &&
	test_repo_unchanged dates before &&
	git -C dates fsck --strict --no-progress
'

test_expect_success 'an invalid xmap.agent is refused (exit 1)' '
	xmap init badcfg >/dev/null &&
	git -C badcfg config xmap.agent "two words" &&
	repo_snapshot badcfg before &&
	test_must_fail --code=1 xmap -C badcfg record --nodes "$TRASH/d5.jsonl" 2>err &&
	test_line_count = 1 err &&
	grep "^error: bad agent name .two words." err &&
	test_repo_unchanged badcfg before &&
	xmap -C badcfg record --agent good-name --nodes "$TRASH/d5.jsonl" >/dev/null
'

test_expect_success 'an upper-case UUID is accepted and written in lower case' '
	xmap init upper >/dev/null &&
	printf "{\"id\":\"%s\"}\n{\"id\":\"%s\",\"edges\":[{\"to\":\"%s\"}]}\n" \
		A0000000-0000-4000-8000-0000000000AB A0000000-0000-4000-8000-0000000000CD \
		A0000000-0000-4000-8000-0000000000AB >upper.jsonl &&
	xmap -C upper record --nodes "$TRASH/upper.jsonl" >/dev/null &&
	git -C upper ls-tree -r --name-only HEAD nodes >paths &&
	grep "/a0000000-0000-4000-8000-0000000000ab$" paths &&
	grep "/a0000000-0000-4000-8000-0000000000cd$" paths &&
	xmap -C upper show A0000000-0000-4000-8000-0000000000CD >show &&
	grep "^id a0000000-0000-4000-8000-0000000000cd$" show &&
	grep "^edge odometry a0000000-0000-4000-8000-0000000000ab " show
'

test_expect_success 'an empty agent or descriptor kind takes the default' '
	xmap init defaults >/dev/null &&
	printf "{\"id\":\"%s\",\"agent\":\"\",\"descriptors\":{\"kind\":\"\",\"bytes\":2,\"data\":\"AAE=\"}}\n" \
		"$(uuid 1)" >defaults.jsonl &&
	xmap -C defaults record --agent dflt --nodes "$TRASH/defaults.jsonl" >/dev/null &&
	xmap -C defaults show "$(uuid 1)" >show &&
	grep "^agent dflt$" show &&
	grep "^descriptors orb 2x1$" show
'

test_expect_success 'a missing --nodes file is refused (exit 1) and writes nothing' '
	repo_snapshot repo before &&
	test_must_fail --code=1 xmap -C repo record --nodes "$TRASH/no-such.jsonl" 2>err &&
	test_line_count = 1 err &&
	grep "^error: .*no-such.jsonl" err &&
	test_repo_unchanged repo before
'

test_expect_success 'record works from a work tree clone of the repository' '
	git clone -q repo work &&
	make_nodes 1 --start=20 >w.jsonl &&
	xmap -C work record --nodes "$TRASH/w.jsonl" >out &&
	grep ": 1 inserted, 0 deleted$" out &&
	git -C work fsck --strict --no-progress &&
	xmap -C work fsck
'

# BUG (see the report): -C PATH is "run as if started in PATH (as git)", so a relative
# --nodes FILE is relative to PATH, as `git -C DIR apply FILE` is. xmap reads it relative
# to the directory it was started in.
test_expect_success 'a relative --nodes FILE is relative to -C PATH' '
	xmap init proj.xmap >/dev/null &&
	git clone -q proj.xmap proj &&
	make_nodes 2 --start=30 >proj/inbox.jsonl &&
	! test -e inbox.jsonl &&
	xmap -C proj record --nodes inbox.jsonl >out &&
	grep ": 2 inserted, 0 deleted$" out
'

test_done
