#!/usr/bin/env bash
# Fuzzes xmap's parsers of peer-controlled input with libFuzzer for SECONDS each (default 300):
# builds the fuzz targets with clang, ASan and UBSan in build-fuzz/, runs each from its seed
# corpus (tests/fuzz/corpus/NAME, read only; new inputs go to build-fuzz/corpus/NAME), and
# prints one line per target: executions, seconds, inputs in the corpus, crashes. A crash
# leaves its input in build-fuzz/crash-NAME-*, and the script exits 1.
#
# Usage: scripts/fuzz.sh [SECONDS] [TARGET...]      targets: node jsonl tree market
set -euo pipefail
here=$(cd "$(dirname "$0")/.." && pwd)
seconds=${1:-300}
shift || true
targets=${*:-node jsonl tree market}
sh "$here/scripts/install-deps.sh"
if ! command -v clang++-14 >/dev/null || ! test -d /usr/lib/llvm-14/lib/clang/14.0.6/lib/linux; then
	SUDO=""
	[ "$(id -u)" = 0 ] || SUDO=sudo
	$SUDO apt-get install -y -qq --no-install-recommends clang-14 libclang-rt-14-dev
fi
build=${XMAP_FUZZ_BUILD_DIR:-$here/build-fuzz}
cmake -S "$here" -B "$build" -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo -DCMAKE_C_COMPILER=clang-14 \
	-DCMAKE_CXX_COMPILER=clang++-14 -DXMAP_FUZZ=ON -DXMAP_ASAN=ON -DXMAP_UBSAN=ON >/dev/null
# shellcheck disable=SC2086
cmake --build "$build" --target $(for t in $targets; do printf 'fuzz_%s ' "$t"; done)
status=0
for t in $targets; do
	mkdir -p "$build/corpus/$t"
	log="$build/fuzz-$t.log"
	if "$build/tests/fuzz/fuzz_$t" -max_total_time="$seconds" -print_final_stats=1 \
		-artifact_prefix="$build/crash-$t-" "$build/corpus/$t" "$here/tests/fuzz/corpus/$t" >"$log" 2>&1; then
		crashes=0
	else
		crashes=1
		status=1
	fi
	execs=$(sed -n 's/^stat::number_of_executed_units: *//p' "$log" | tail -n 1)
	corpus=$(find "$build/corpus/$t" "$here/tests/fuzz/corpus/$t" -type f | wc -l)
	echo "fuzz $t: ${execs:-?} executions in $seconds s, $corpus inputs, $crashes crashes (log: $log)"
done
exit $status
