#!/bin/bash
# bench-smoke: runs each benchmark at a tiny size so that it cannot rot. A missed target
# (exit 1) is expected at these sizes and accepted; an error (exit 2, a crash) fails the test.
# usage: smoke.sh BENCH_RECORD BENCH_DIFF BENCH_STATE BENCH_MERGE BENCH_PULL BENCH_MATCH BENCH_MARKET
set -u
status=0
run() {
  echo "+ $*"
  "$@"
  local rc=$?
  if [ "$rc" -ne 0 ] && [ "$rc" -ne 1 ]; then
    echo "bench-smoke: '$*' failed with exit code $rc" >&2
    status=1
  fi
}
run "$1" 20 50 --reps=1
run "$2" 100 300 10 --reps=1 --chunk=120
run "$3" 300 --reps=1 --chunk=120
run "$4" 300 30 --reps=1 --chunk=120
run "$5" 20 50 --chunk=25
run "$6" 20 40 --sample=10 --reps=1
run "$7" 2 20 10 --reps=2
exit $status
