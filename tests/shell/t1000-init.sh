#!/usr/bin/env bash
test_description='xmap init: a bare repository with the canonical root commit, --fanout,
--choice, --agent, refusing existing repositories, and every command refusing what is not
an xmap repository'
. "$(dirname "$0")/test-lib.sh"

# The path of a node blob for fan-out F, computed independently of xmap:
# the first F bytes of SHA-1 over the 16 bytes of the UUID, one directory per byte.
expected_path() { # KIND FANOUT UUID
	python3 -c '
import hashlib, sys, uuid
kind, fanout, u = sys.argv[1], int(sys.argv[2]), sys.argv[3]
h = hashlib.sha1(uuid.UUID(u).bytes).hexdigest()
print("/".join([kind] + [h[2 * i:2 * i + 2] for i in range(fanout)] + [u]))
' "$@"
}

test_expect_success 'init creates a bare repository and says where' '
	xmap init repo >out 2>err &&
	echo "Initialized empty xmap repository in $TRASH/repo/" >expect &&
	test_cmp expect out &&
	test_must_be_empty err &&
	test "$(git -C repo rev-parse --is-bare-repository)" = true &&
	test -d repo/objects &&
	test -d repo/refs &&
	! test -e repo/.git
'

test_expect_success 'HEAD is main and points at a single root commit' '
	echo refs/heads/main >expect &&
	git -C repo symbolic-ref HEAD >actual &&
	test_cmp expect actual &&
	git -C repo rev-list --all >commits &&
	test_line_count = 1 commits &&
	git -C repo rev-list --parents -n 1 HEAD >parents &&
	test "$(wc -w <parents)" = 1
'

test_expect_success 'the root commit is canonical: xmap <xmap@invalid>, time 0, message init' '
	git -C repo cat-file commit HEAD >actual &&
	tree=$(git -C repo rev-parse HEAD^{tree}) &&
	cat >expect <<-EOF &&
	tree $tree
	author xmap <xmap@invalid> 0 +0000
	committer xmap <xmap@invalid> 0 +0000

	init
	EOF
	test_cmp expect actual
'

test_expect_success 'the empty state holds exactly format, summary and the vocabulary' '
	git -C repo ls-tree HEAD >tree &&
	sed "s/ [0-9a-f]\{40\}	/ OID	/" tree >actual &&
	cat >expect <<-\EOF &&
	100644 blob OID	format
	100644 blob OID	summary
	100644 blob OID	vocabulary
	EOF
	test_cmp expect actual &&
	test "$(git -C repo rev-parse HEAD:vocabulary)" = "$XMAP_VOCABULARY_OID" &&
	{ printf "xmap-format 1\nfanout 2\nchoice inliers\n" && format_tail; } >expect &&
	git -C repo cat-file blob HEAD:format >actual &&
	test_cmp expect actual &&
	printf "nodes 0\nedges 0\ntombstones 0\nbytes 0\n" >expect &&
	git -C repo cat-file blob HEAD:summary >actual &&
	test_cmp expect actual
'

test_expect_success 'two independent inits have the same root commit' '
	GIT_COMMITTER_DATE="@1800000000 +0200" GIT_AUTHOR_DATE="@1800000000 +0200" \
		xmap init --agent other-robot other >/dev/null &&
	git -C repo rev-parse HEAD >one &&
	git -C other rev-parse HEAD >two &&
	test_cmp one two
'

test_expect_success 'the state of an empty repository is the same in every repository' '
	xmap -C repo state >one &&
	xmap -C other state >two &&
	test_cmp one two &&
	git -C repo rev-parse HEAD^{tree} >tree &&
	test_cmp tree one
'

test_expect_success 'an empty repository has zero stats and a clean fsck' '
	xmap -C repo stats >actual &&
	cat >expect <<-EOF &&
	state $(cat one)
	nodes 0
	edges 0
	tombstones 0
	bytes 0
	EOF
	test_cmp expect actual &&
	xmap -C repo fsck >actual &&
	echo "components 0" >expect &&
	test_cmp expect actual &&
	git -C repo fsck --strict
'

test_expect_success 'init without DIR creates the repository in the current directory' '
	mkdir here &&
	(cd here && xmap init >../out) &&
	echo "Initialized empty xmap repository in $TRASH/here/" >expect &&
	test_cmp expect out &&
	test "$(git -C here rev-parse --is-bare-repository)" = true &&
	git -C here rev-parse HEAD >actual &&
	git -C repo rev-parse HEAD >expect &&
	test_cmp expect actual
'

test_expect_success 'init DIR creates missing parent directories' '
	xmap init deep/er/repo >out &&
	echo "Initialized empty xmap repository in $TRASH/deep/er/repo/" >expect &&
	test_cmp expect out &&
	xmap -C deep/er/repo state
'

test_expect_success 'init DIR is relative to -C' '
	mkdir base &&
	xmap -C base init inner >out &&
	echo "Initialized empty xmap repository in $TRASH/base/inner/" >expect &&
	test_cmp expect out &&
	! test -e inner &&
	xmap -C base/inner state
'

test_expect_success 'init accepts a directory that exists and is not a repository' '
	mkdir existing &&
	echo keep >existing/file &&
	xmap init existing &&
	echo keep >expect &&
	test_cmp expect existing/file &&
	xmap -C existing state
'

for f in 0 1 2 3; do
	test_expect_success "--fanout $f is written in the format file" "
		xmap init --fanout $f fan$f >/dev/null &&
		{ printf 'xmap-format 1\nfanout $f\nchoice inliers\n' && format_tail; } >expect &&
		git -C fan$f cat-file blob HEAD:format >actual &&
		test_cmp expect actual &&
		xmap -C fan$f fsck
	"

	test_expect_success "--fanout $f puts a node at $f hash levels" "
		make_nodes 1 >one.jsonl &&
		xmap -C fan$f record --nodes \"\$TRASH/one.jsonl\" >/dev/null &&
		expected_path nodes $f \$(uuid 1) >expect &&
		git -C fan$f ls-tree -r --name-only HEAD nodes >actual &&
		test_cmp expect actual &&
		xmap -C fan$f delete \$(uuid 1) >/dev/null &&
		expected_path tombstones $f \$(uuid 1) >expect &&
		git -C fan$f ls-tree -r --name-only HEAD tombstones >actual &&
		test_cmp expect actual &&
		git -C fan$f ls-tree -r --name-only HEAD nodes >actual &&
		test_must_be_empty actual
	"
done

test_expect_success 'the default fan-out is 2' '
	git -C fan2 rev-parse HEAD~2 >expect &&
	git -C repo rev-parse HEAD >actual &&
	test_cmp expect actual
'

test_expect_success 'the root commit depends on the format, and only on it' '
	for f in 0 1 3; do
		git -C fan$f rev-parse HEAD~2 || return 1
	done >roots &&
	git -C repo rev-parse HEAD >>roots &&
	sort -u roots >unique &&
	test_line_count = 4 unique &&
	xmap init --fanout 1 fan1-again >/dev/null &&
	test "$(git -C fan1-again rev-parse HEAD)" = "$(git -C fan1 rev-parse HEAD~2)"
'

test_expect_success '--fanout out of range is a usage error and creates nothing' '
	test_must_fail --code=129 xmap init --fanout 4 bad4 2>err &&
	test -s err &&
	! test -e bad4 &&
	test_must_fail --code=129 xmap init --fanout -1 badm 2>err &&
	! test -e badm &&
	test_must_fail --code=129 xmap init --fanout x badx 2>err &&
	! test -e badx
'

test_expect_success '--choice C is written in the format file' '
	make_nodes 1 >one.jsonl &&
	for c in inliers appearance memory; do
		xmap init --choice $c choice-$c >/dev/null &&
		{ printf "xmap-format 1\nfanout 2\nchoice %s\n" $c && format_tail; } >expect &&
		git -C choice-$c cat-file blob HEAD:format >actual &&
		test_cmp expect actual &&
		xmap -C choice-$c record --nodes "$TRASH/one.jsonl" >/dev/null &&
		xmap -C choice-$c fsck >/dev/null || return 1
	done
'

test_expect_success 'the default choice is inliers' '
	git -C choice-inliers rev-parse HEAD~1 >expect &&
	git -C repo rev-parse HEAD >actual &&
	test_cmp expect actual
'

test_expect_success '--choice and --fanout are written together' '
	xmap init --fanout 0 --choice memory mem0 >/dev/null &&
	{ printf "xmap-format 1\nfanout 0\nchoice memory\n" && format_tail; } >expect &&
	git -C mem0 cat-file blob HEAD:format >actual &&
	test_cmp expect actual
'

test_expect_success 'the root commit depends on the choice policy' '
	for c in inliers appearance memory; do
		git -C choice-$c rev-parse HEAD~1 || return 1
	done >roots &&
	git -C mem0 rev-parse HEAD >>roots &&
	git -C fan0 rev-parse HEAD~2 >>roots &&
	sort -u roots >unique &&
	test_line_count = 5 unique &&
	xmap init --choice appearance appearance-again >/dev/null &&
	test "$(git -C appearance-again rev-parse HEAD)" = "$(git -C choice-appearance rev-parse HEAD~1)"
'

test_expect_success 'a bogus --choice is a usage error naming the policies, and creates nothing' '
	for c in bogus Inliers "" "inliers appearance"; do
		test_must_fail --code=129 xmap init --choice "$c" badchoice >out 2>err &&
		test_must_be_empty out &&
		grep -e "^--choice: $c not in {inliers,appearance,memory}$" err &&
		! test -e badchoice || return 1
	done &&
	test_must_fail --code=129 xmap init --choice 2>err &&
	test -s err
'

test_expect_success 'a format file without the choice line is not an xmap repository' '
	git init -q --bare two-line.git &&
	format=$(printf "xmap-format 1\nfanout 2\n" | git -C two-line.git hash-object -w --stdin) &&
	summary=$(git -C repo cat-file blob HEAD:summary | git -C two-line.git hash-object -w --stdin) &&
	tree=$(printf "100644 blob %s\tformat\n100644 blob %s\tsummary\n" $format $summary | git -C two-line.git mktree) &&
	commit=$(git_commit_tree two-line.git -m init $tree) &&
	git -C two-line.git update-ref HEAD $commit &&
	test_must_fail --code=128 xmap -C two-line.git stats >out 2>err &&
	test_must_be_empty out &&
	test_line_count = 1 err &&
	grep "^fatal: not an xmap repository: .*malformed xmap format file" err
'

test_expect_success '--agent stores xmap.agent, which record uses' '
	xmap init --agent robot-7 agent.xmap >/dev/null &&
	echo robot-7 >expect &&
	git -C agent.xmap config xmap.agent >actual &&
	test_cmp expect actual &&
	make_nodes 1 >n.jsonl &&
	xmap -C agent.xmap record --nodes "$TRASH/n.jsonl" >/dev/null &&
	git -C agent.xmap log -1 --format=%an >actual &&
	test_cmp expect actual &&
	git -C agent.xmap log -1 --format=%B >msg &&
	grep "^Xmap-Agent: robot-7$" msg
'

test_expect_success 'init --agent with a bad name is refused (exit 1) and creates nothing' '
	test_must_fail --code=1 xmap init --agent "bad name" badagent 2>err &&
	test_line_count = 1 err &&
	grep "^error: bad agent name" err &&
	! test -e badagent
'

test_expect_success 'init refuses an existing xmap repository (exit 128) and leaves it alone' '
	repo_snapshot repo before &&
	cp repo/config config.before &&
	test_must_fail --code=128 xmap init repo >out 2>err &&
	test_must_be_empty out &&
	test_line_count = 1 err &&
	grep "^fatal: .*already a git repository" err &&
	test_repo_unchanged repo before &&
	test_cmp config.before repo/config
'

test_expect_success 'init refuses an existing plain git repository (exit 128)' '
	git init -q plain &&
	test_must_fail --code=128 xmap init plain 2>err &&
	grep "^fatal: " err &&
	test_must_fail git -C plain rev-parse --verify -q refs/heads/main &&
	find plain/.git/objects -type f >objects &&
	test_must_be_empty objects &&
	git init -q --bare plain-bare.git &&
	test_must_fail --code=128 xmap init plain-bare.git 2>err &&
	grep "^fatal: " err &&
	test_must_fail git -C plain-bare.git rev-parse --verify -q HEAD
'

test_expect_success 'init refuses the current directory when it is a repository' '
	test_must_fail --code=128 xmap -C repo init 2>err &&
	grep "^fatal: " err &&
	test_must_fail --code=128 sh -c "cd repo && \"\$XMAP\" init" 2>err &&
	grep "^fatal: " err
'

# Every command that opens a repository, with arguments that would be valid in one.
repo_commands() {
	echo "record --nodes $TRASH/n.jsonl"
	echo "delete $(uuid 1)"
	echo "revert HEAD"
	echo "log"
	echo "show HEAD"
	echo "show $(uuid 1)"
	echo "state"
	echo "stats"
	echo "diff HEAD HEAD"
	echo "export"
	echo "fsck"
	echo "merge HEAD"
}

test_expect_success 'every command refuses a directory that is not a repository (exit 128)' '
	mkdir empty &&
	repo_commands >commands &&
	while read -r cmd; do
		test_must_fail --code=128 xmap -C empty $cmd >out 2>err &&
		test_must_be_empty out &&
		test_line_count = 1 err &&
		grep "^fatal: not an xmap repository: " err || { echo "failed: $cmd"; return 1; }
	done <commands &&
	ls -A empty >left &&
	test_must_be_empty left
'

test_expect_success 'every command refuses a plain git repository (exit 128)' '
	git init -q --bare plain2.git &&
	git init -q work &&
	git -C work -c user.name=A -c user.email=a@example.com commit -q --allow-empty -m plain &&
	repo_commands >commands &&
	for dir in plain2.git work; do
		while read -r cmd; do
			test_must_fail --code=128 xmap -C $dir $cmd >out 2>err &&
			test_must_be_empty out &&
			test_line_count = 1 err &&
			grep "^fatal: not an xmap repository: " err || { echo "failed: $dir $cmd"; return 1; }
		done <commands || return 1
	done &&
	git -C work rev-list --all >all &&
	test_line_count = 1 all
'

test_expect_success 'every command refuses a directory that does not exist (exit 128)' '
	repo_commands >commands &&
	while read -r cmd; do
		test_must_fail --code=128 xmap -C no-such-dir $cmd 2>err &&
		grep "^fatal: cannot change to .no-such-dir.: " err || { echo "failed: $cmd"; return 1; }
	done <commands &&
	! test -e no-such-dir
'

test_expect_success 'commands find the repository from below it, as git does' '
	xmap -C repo state >expect &&
	xmap -C repo/refs/heads state >actual &&
	test_cmp expect actual &&
	(cd repo/objects && "$XMAP" state) >actual &&
	test_cmp expect actual
'

test_done
