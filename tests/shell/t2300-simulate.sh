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

test_done
