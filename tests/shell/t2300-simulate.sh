#!/usr/bin/env bash
test_description='xmap simulate convergence: the paper'"'"'s randomised verification (Section IV-G),
R=2, K=9, M=100, converges in every trial with node counts near k*sum(mu)'
. "$(dirname "$0")/test-lib.sh"

test_expect_success 'the paper'"'"'s set-up converges in every trial' '
	xmap simulate convergence --robots 2 --forays 9 --trials 100 --mu 10,20 --sigma 2,4 --seed 3 --json >out &&
	test_json_valid out &&
	test "$(json_get out "j[\"converged\"]")" = 100 &&
	test "$(json_get out "len(j[\"basins\"])")" = 9 &&
	python3 -c "
import json, sys
j = json.load(open(\"out\"))
for b in j[\"basins\"]:
    assert abs(b[\"mean\"] - b[\"predicted_mean\"]) < 0.05 * b[\"predicted_mean\"], b
    assert b[\"predicted_mean\"] == 30 * b[\"k\"] and b[\"predicted_variance\"] == 20 * b[\"k\"], b
"
'

test_expect_success 'the same seed gives the same report' '
	xmap simulate convergence --trials 5 --seed 9 --json >a &&
	xmap simulate convergence --trials 5 --seed 9 --json >b &&
	test_cmp a b
'

test_expect_success 'the human table, and three robots' '
	xmap simulate convergence --robots 3 --forays 3 --trials 4 >out &&
	grep "^converged 4/4 (100.0%)\$" out &&
	test_line_count = 6 out
'

test_expect_success 'bad parameters are refused' '
	test_must_fail --code=1 xmap simulate convergence --robots 3 --mu 1,2 2>err &&
	grep "one per robot" err &&
	test_must_fail --code=1 xmap simulate convergence --sigma -1 2>err &&
	test_must_fail --code=129 xmap simulate convergence --robots 1 2>/dev/null
'

# png_size FILE: prints "WIDTH HEIGHT" of a PNG, failing unless FILE starts with the PNG
# signature and an IHDR chunk.
png_size() {
	python3 -c '
import struct, sys
b = open(sys.argv[1], "rb").read(24)
assert b[:8] == b"\x89PNG\r\n\x1a\n", "not a PNG: %r" % b[:8]
assert b[12:16] == b"IHDR", "no IHDR chunk"
print("%d %d" % struct.unpack(">II", b[16:24]))
' "$1"
}

test_expect_success '--plot draws the paper'"'"'s figure into a PNG and prints the same report' '
	xmap simulate convergence --forays 4 --trials 6 --seed 5 >expect &&
	xmap simulate convergence --forays 4 --trials 6 --seed 5 --plot fig.png >out 2>err &&
	test_must_be_empty err &&
	test_cmp expect out &&
	test "$(png_size fig.png)" = "800 600" &&
	test "$(wc -c <fig.png)" -gt 2000 &&
	ls -a >listing &&
	! grep "^\.fig\.png\.tmp" listing
'

test_expect_success 'the same seed draws the same PNG bytes' '
	xmap simulate convergence --forays 4 --trials 6 --seed 5 --json --plot again.png >/dev/null &&
	cmp fig.png again.png &&
	xmap simulate convergence --forays 4 --trials 6 --seed 6 --plot other.png >/dev/null &&
	! cmp -s fig.png other.png
'

test_expect_success '--plot replaces a file and leaves no scratch files' '
	echo old >replaced.png &&
	mkdir tmp &&
	TMPDIR=$TRASH/tmp xmap simulate convergence --forays 2 --trials 2 --plot replaced.png >/dev/null &&
	test "$(png_size replaced.png)" = "800 600" &&
	find tmp -mindepth 1 >left &&
	test_must_be_empty left
'

test_expect_success '--plot into a directory that does not exist fails before the trials and writes nothing' '
	test_must_fail --code=128 xmap simulate convergence --plot no-such-dir/fig.png >out 2>err &&
	test_must_be_empty out &&
	echo "fatal: unable to write '"'"'no-such-dir/fig.png'"'"': No such file or directory" >expect &&
	test_cmp expect err &&
	! test -e no-such-dir &&
	mkdir adir &&
	test_must_fail --code=128 xmap simulate convergence --plot adir >out 2>err &&
	grep "unable to write '"'"'adir'"'"': Is a directory" err &&
	find adir -mindepth 1 >left &&
	test_must_be_empty left &&
	test_must_fail --code=1 xmap simulate convergence --plot "" 2>err &&
	grep "no file to plot to" err
'

test_expect_success '--plot without gnuplot on PATH fails with a clear error and writes nothing' '
	mkdir empty-bin &&
	test_must_fail --code=128 env PATH="$TRASH/empty-bin" "$XMAP" simulate convergence --plot nognuplot.png \
		>out 2>err &&
	test_must_be_empty out &&
	echo "fatal: gnuplot not found on PATH (install gnuplot-nox)" >expect &&
	test_cmp expect err &&
	! test -e nognuplot.png
'

test_expect_success 'a gnuplot that fails leaves the old file, names the failure and exits 128' '
	mkdir bad-bin &&
	{ echo "#!/bin/sh" && echo "echo line 3: kaboom >&2" && echo "exit 1"; } >bad-bin/gnuplot &&
	chmod +x bad-bin/gnuplot &&
	echo old >kept.png &&
	cp kept.png kept.orig &&
	mkdir tmp2 &&
	test_must_fail --code=128 env PATH="$TRASH/bad-bin:$PATH" TMPDIR="$TRASH/tmp2" \
		"$XMAP" simulate convergence --forays 2 --trials 2 --plot kept.png >out 2>err &&
	grep "^converged 2/2" out &&
	echo "fatal: gnuplot failed (exited 1): line 3: kaboom" >expect &&
	test_cmp expect err &&
	test_cmp kept.orig kept.png &&
	ls -a >listing &&
	! grep "^\.kept\.png\.tmp" listing &&
	find tmp2 -mindepth 1 >left &&
	test_must_be_empty left
'

test_expect_success 'a gnuplot that exits 0 without drawing is a failure too' '
	mkdir lazy-bin &&
	{ echo "#!/bin/sh" && echo "exit 0"; } >lazy-bin/gnuplot &&
	chmod +x lazy-bin/gnuplot &&
	test_must_fail --code=128 env PATH="$TRASH/lazy-bin:$PATH" \
		"$XMAP" simulate convergence --forays 1 --trials 1 --plot lazy.png >/dev/null 2>err &&
	grep "^fatal: gnuplot wrote no PNG for '"'"'lazy.png'"'"'\$" err &&
	! test -e lazy.png
'

test_done
