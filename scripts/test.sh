#!/usr/bin/env bash
# Builds xmap and runs the whole test suite (unit, shell end-to-end, man-page lint, fuzz corpus
# replay, benchmark smoke runs); then builds it again with AddressSanitizer and
# UndefinedBehaviorSanitizer and runs the unit and shell tests under them (README,
# "Reliability", says which and why). Installs the Debian packages it needs first. CI runs
# exactly this. XMAP_SKIP_SANITIZERS=1 skips the second build.
set -euo pipefail
here=$(cd "$(dirname "$0")/.." && pwd)
sh "$here/scripts/install-deps.sh"
build=${XMAP_BUILD_DIR:-$here/build}
cmake -S "$here" -B "$build" -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo -DXMAP_WERROR=ON
cmake --build "$build"
ctest --test-dir "$build" --output-on-failure -j "$(nproc)"

if [ "${XMAP_SKIP_SANITIZERS:-}" = 1 ]; then
	echo "sanitizers: skipped (XMAP_SKIP_SANITIZERS=1)"
	exit 0
fi
asan=${XMAP_ASAN_BUILD_DIR:-$here/build-asan}
cmake -S "$here" -B "$asan" -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo -DXMAP_WERROR=ON \
	-DXMAP_ASAN=ON -DXMAP_UBSAN=ON
# What the unit and shell tests run (not the benchmarks).
cmake --build "$asan" --target xmap_exe xmap_vision_exe git_merge_xmap_exe default_vocabulary \
	xmap_unit_tests xmap_market_tests xmap_fleet_tests xmap_net_tests xmap_vision_tests xmap_faultinject \
	fuzz_replay_node fuzz_replay_jsonl fuzz_replay_tree fuzz_replay_market
# Every report stops the process with a non-zero status, so a test that meets one fails.
export ASAN_OPTIONS=abort_on_error=1:detect_leaks=1
export UBSAN_OPTIONS=print_stacktrace=1:halt_on_error=1
# Leaks inside third-party libraries, not ours (tests/lsan.supp says which).
export LSAN_OPTIONS=suppressions=$here/tests/lsan.supp
# CI runs the unit tests and the fuzz corpus replays under the sanitizers; the shell tests too
# with XMAP_SANITIZE_SHELL=1 (all but the fleet runs t2700 and t2750), not yet in CI: README,
# "Reliability", says why.
select='^(fuzz-replay/.*|[A-Z][A-Za-z0-9]*[.].*)$'
if [ "${XMAP_SANITIZE_SHELL:-}" = 1 ]; then
	select='^(fuzz-replay/.*|[A-Z][A-Za-z0-9]*[.].*|shell/t[0-9].*)$'
fi
ctest --test-dir "$asan" --output-on-failure -j "$(nproc)" -R "$select" \
	-E '^shell/(t2700-fleet|t2750-case-studies)$'
