#!/usr/bin/env bash
test_description='every command answers -h and --help with usage on stdout and exit 0, and
has a man page whose SYNOPSIS names it'
. "$(dirname "$0")/test-lib.sh"

commands="init record delete revert log show state stats diff export fsck merge remote fetch pull push clone hooks simulate serve market trade proxy signers vocab world localise fleet"
# Commands with subcommands: `xmap CMD -h` lists them (its usage reads `xmap CMD [OPTIONS]
# SUBCOMMAND`), each `xmap CMD SUB -h` prints its own usage, and CMD's page names each in its
# SYNOPSIS. Entries are CMD:SUB.
subcommands="remote:add remote:remove remote:list hooks:install simulate:convergence market:sample market:tender
market:catalogue market:advise market:buy market:beliefs market:publish vocab:train vocab:show world:make world:foray
world:conditions world:streets fleet:run fleet:robot signers:add signers:remove signers:list"

test_expect_success 'the command list matches doc/commands.md' '
	sed -n "s/^- \`xmap \([a-z]*\).*/\1/p" "$XMAP_SOURCE_DIR/doc/commands.md" >doc-commands &&
	printf "%s\n" $commands >expect &&
	test_cmp expect doc-commands
'

test_expect_success 'xmap --help lists every command' '
	xmap --help >out 2>err &&
	test_must_be_empty err &&
	sed -n "/^Subcommands:/,\$s/^  \([a-z]*\)[ ,].*/\1/p" out >listed &&
	printf "%s\n" $commands >expect &&
	test_cmp expect listed
'

test_expect_success 'xmap -h and --help print usage on stdout and exit 0' '
	xmap -h >out-h 2>err &&
	test_must_be_empty err &&
	grep "^Usage: xmap" out-h &&
	xmap --help >out-help &&
	test_cmp out-h out-help
'

test_expect_success 'xmap --version prints the version on stdout and exits 0' '
	xmap --version >out 2>err &&
	test_must_be_empty err &&
	grep -E "^xmap [0-9]+\.[0-9]+\.[0-9]+" out
'

for cmd in $commands; do
	test_expect_success "xmap $cmd -h prints usage on stdout and exits 0" "
		xmap $cmd -h >out-h 2>err &&
		test_must_be_empty err &&
		grep '^Usage: xmap $cmd ' out-h
	"

	test_expect_success "xmap $cmd --help prints the same usage" "
		xmap $cmd --help >out-help 2>err &&
		test_must_be_empty err &&
		test_cmp out-h out-help
	"

	test_expect_success "xmap $cmd -h works outside any repository" "
		mkdir -p nowhere &&
		xmap -C nowhere $cmd --help >out-nowhere &&
		test_cmp out-h out-nowhere
	"

	test_expect_success "man/xmap-$cmd.1 exists and its SYNOPSIS names the command" "
		page=\"\$XMAP_SOURCE_DIR/man/xmap-$cmd.1\" &&
		test -f \"\$page\" &&
		sed -n '/^\\.SH SYNOPSIS/,/^\\.SH /p' \"\$page\" >synopsis &&
		grep 'xmap $cmd' synopsis &&
		grep '^\\.SH NAME' \"\$page\" &&
		grep '^xmap\\\\-$cmd \\\\- ' \"\$page\" &&
		grep '^\\.SH EXIT STATUS' \"\$page\"
	"
done

for entry in $subcommands; do
	cmd=${entry%%:*} sub=${entry#*:}
	test_expect_success "xmap $cmd -h lists the subcommand $sub" "
		xmap $cmd -h >out-h 2>err &&
		test_must_be_empty err &&
		grep '^Usage: xmap $cmd \\[OPTIONS\\] SUBCOMMAND' out-h &&
		sed -n '/^Subcommands:/,\$s/^  \\([a-z]*\\)[ ,].*/\\1/p' out-h >listed &&
		grep -x '$sub' listed
	"

	test_expect_success "xmap $cmd $sub -h and --help print its usage and exit 0" "
		xmap $cmd $sub -h >out-h 2>err &&
		test_must_be_empty err &&
		grep '^Usage: xmap $cmd $sub ' out-h &&
		xmap $cmd $sub --help >out-help 2>err &&
		test_must_be_empty err &&
		test_cmp out-h out-help &&
		mkdir -p nowhere &&
		xmap -C nowhere $cmd $sub --help >out-nowhere &&
		test_cmp out-h out-nowhere
	"

	test_expect_success "man/xmap-$cmd.1 names xmap $cmd $sub in its SYNOPSIS" "
		sed -n '/^\\.SH SYNOPSIS/,/^\\.SH /p' \"\$XMAP_SOURCE_DIR/man/xmap-$cmd.1\" >synopsis &&
		grep 'xmap $cmd $sub' synopsis
	"
done

test_expect_success 'a command with subcommands but none given is a usage error (exit 129)' '
	for entry in $subcommands; do
		test_must_fail --code=129 xmap ${entry%%:*} 2>err &&
		test -s err || return 1
	done
'

test_expect_success 'man/xmap.1 exists and names every command page' '
	page="$XMAP_SOURCE_DIR/man/xmap.1" &&
	test -f "$page" &&
	for cmd in $commands; do
		grep "^\.BR xmap\\\\-$cmd (1)" "$page" || return 1
	done
'

test_expect_success 'an unknown command is a usage error (exit 129)' '
	test_must_fail --code=129 xmap no-such-command 2>err &&
	test -s err
'

test_expect_success 'no command at all is a usage error (exit 129)' '
	test_must_fail --code=129 xmap >out 2>err &&
	test -s err
'

test_done
