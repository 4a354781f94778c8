#!/usr/bin/env bash
# Builds xmap with ThreadSanitizer in build-tsan/ (the tsan preset) and runs, under it,
# the unit tests and the shell tests of the commands that run threads: the localiser's and the
# fleet cache's worker pools, the market server and trade's parallel tenders, the writer lock.
# Any report fails its test (TSan exits 66). Not part of CI: README, "Reliability", says why.
#
# Usage: scripts/tsan.sh [CTEST-REGEX]
set -euo pipefail
here=$(cd "$(dirname "$0")/.." && pwd)
select=${1:-'^([A-Z][A-Za-z0-9]*[.].*|shell/t(2050|2500|2600|3100).*)$'}
sh "$here/scripts/install-deps.sh"
build=${XMAP_TSAN_BUILD_DIR:-$here/build-tsan}
# Reports inside third-party libraries, not ours (tests/tsan.supp says which). The build runs
# xmap too: it trains the default vocabulary.
export TSAN_OPTIONS="suppressions=$here/tests/tsan.supp:second_deadlock_stack=1"
cmake -S "$here" --preset tsan -B "$build"
cmake --build "$build" --target xmap_exe xmap_vision_exe git_merge_xmap_exe default_vocabulary \
	xmap_unit_tests xmap_market_tests xmap_fleet_tests xmap_net_tests xmap_vision_tests xmap_faultinject
# Not the merge's convergence properties: one thread each, and over ten minutes under TSan.
ctest --test-dir "$build" --output-on-failure -j "$(nproc)" -R "$select" \
	-E 'ConvergesUnderRandomSchedules|ConvergesWithPathMemory'
