#!/usr/bin/env bash
# Runs the whole test suite, in two trees. It builds xmap and runs the unit tests, the man-page
# lint, the fuzz corpus replays, the examples and the benchmarks' smoke runs; then it builds
# xmap again with AddressSanitizer and UndefinedBehaviorSanitizer and runs the unit tests, the
# replays and every shell (end-to-end) test under them (README, "Reliability"). The shell
# tests run only there (but the case-study scripts' test, an example: tests/shell/CMakeLists.txt
# says why): the sanitized tree runs the same commands and checks more, and a second
# run of them in the normal tree cost CI about 5 minutes. Installs the Debian packages it needs
# first. CI runs exactly this. XMAP_SKIP_SANITIZERS=1 skips the second tree and runs every test
# in the normal one.
set -euo pipefail
here=$(cd "$(dirname "$0")/.." && pwd)
sh "$here/scripts/install-deps.sh"
build=${XMAP_BUILD_DIR:-$here/build}
# The default preset, as scripts/run-example.sh, so the two configure one tree alike: -O2 with
# line tables only (-g1), since full debug information made the largest translation units take
# 65 s instead of 35 s, and a test's backtrace needs files and lines.
cmake -S "$here" --preset default -B "$build"
cmake --build "$build"

if [ "${XMAP_SKIP_SANITIZERS:-}" = 1 ]; then
	ctest --test-dir "$build" --output-on-failure -j "$(nproc)"
	echo "sanitizers: skipped (XMAP_SKIP_SANITIZERS=1)"
	exit 0
fi
# Unit tests, fuzz replays, man-page lint, the examples (the case-study scripts' test among them:
# tests/shell/CMakeLists.txt says why) and the benchmarks' smoke runs.
ctest --test-dir "$build" --output-on-failure -j "$(nproc)" -E '^shell/'

asan=${XMAP_ASAN_BUILD_DIR:-$here/build-asan}
# The asan preset: -O1 and line tables only, since the sanitizers' checks make -O2 take twice
# as long to compile, and a report needs file and line, not variables.
cmake -S "$here" --preset asan -B "$asan"
# What the unit and shell tests run (not the benchmarks).
cmake --build "$asan" --target xmap_exe xmap_vision_exe git_merge_xmap_exe default_vocabulary \
	xmap_unit_tests xmap_market_tests xmap_fleet_tests xmap_net_tests xmap_vision_tests xmap_faultinject \
	fuzz_replay_node fuzz_replay_jsonl fuzz_replay_tree fuzz_replay_market
# Every report stops the process with a non-zero status, so a test that meets one fails.
export ASAN_OPTIONS=abort_on_error=1:detect_leaks=1
export UBSAN_OPTIONS=print_stacktrace=1:halt_on_error=1
# Leaks inside third-party libraries, not ours (tests/lsan.supp says which).
export LSAN_OPTIONS=suppressions=$here/tests/lsan.supp
# Under the sanitizers: the unit tests, the fuzz corpus replays and every shell test; not the
# examples and the benchmarks' smoke runs (the normal tree's), whose commands the shell tests
# run too.
ctest --test-dir "$asan" --output-on-failure -j "$(nproc)" \
	-R '^(fuzz-replay/.*|[A-Z][A-Za-z0-9]*[.].*|shell/t[0-9].*)$'
