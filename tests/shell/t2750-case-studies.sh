#!/usr/bin/env bash
test_description='the case-study scripts of examples/ run their fleets and print the claims
table, on copies of their reduced fleet files cut down to a few frames (the studies themselves
are benchmarks, run by hand: README)'
. "$(dirname "$0")/test-lib.sh"

test_expect_success 'setup: the examples, with fleets of a few frames and rounds' '
	cp -R "$XMAP_SOURCE_DIR/examples" ex &&
	for f in ex/fleets/*-reduced.yaml; do
		sed -i -e "s/^  frames: .*/  frames: 8/" -e "s/^rounds: .*/rounds: 2/" "$f" || return 1
	done &&
	sed -i "s/^rounds: .*/rounds: 4/" ex/fleets/trust-reduced.yaml &&
	mkdir bin && printf "#!/bin/sh\nexec \"%s\" \"\$@\"\n" "$XMAP" >bin/xmap && chmod +x bin/xmap
'

claims_table() { # OUTPUT: a claims table with a yes or no on every claim line
	grep "^claim (paper" "$1" &&
	sed -n "/^claim (paper/,/^\$/p" "$1" | sed 1d | sed "/^\$/d" >claims &&
	test -s claims &&
	! grep -v " yes \| no " claims
}

test_expect_success 'case study 1 (sharing expertise)' '
	PATH="$TRASH/bin:$PATH" bash ex/case-study-1.sh --reduced cs1 >out1 2>err1 &&
	claims_table out1 && grep "trading beats EBN on every street" out1 &&
	test -s cs1/report.md
'

test_expect_success 'case study 2 (scaling), teams of 2 to 3' '
	PATH="$TRASH/bin:$PATH" bash ex/case-study-2.sh --reduced --to 3 cs2 >out2 2>err2 &&
	claims_table out2 && grep "^all  *3 " out2 &&
	test -s cs2/scaling-cpu.png && test -s cs2/scaling-bytes.png
'

test_expect_success 'case study 3 (resource limits)' '
	PATH="$TRASH/bin:$PATH" bash ex/case-study-3.sh --reduced cs3 >out3 2>err3 &&
	claims_table out3 && grep "BANDIT-EXPLORE keeps a smaller map than ALL" out3
'

test_expect_success 'case study 4 (trust)' '
	PATH="$TRASH/bin:$PATH" bash ex/case-study-4.sh --reduced cs4 >out4 2>err4 &&
	claims_table out4 && grep "robot5 meets the change in round 2" out4
'

test_expect_success 'case study 5 (valuing data)' '
	PATH="$TRASH/bin:$PATH" bash ex/case-study-5.sh --reduced cs5 >out5 2>err5 &&
	claims_table out5 &&
	for g in inliers appearance memory; do grep "^$g " out5 || return 1; done
'

test_expect_success 'case study 6 (shopping)' '
	PATH="$TRASH/bin:$PATH" bash ex/case-study-6.sh --reduced cs6 >out6 2>err6 &&
	claims_table out6 &&
	for s in ebn current window recommend; do grep "^$s " out6 || return 1; done
'

test_expect_success 'a case-study script refuses an unknown option' '
	test_must_fail --code=129 bash ex/case-study-2.sh --bogus 2>err &&
	grep "usage" err
'

test_done
