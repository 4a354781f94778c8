#!/usr/bin/env bash
# Builds xmap and runs the whole test suite (unit, shell end-to-end, man-page lint, benchmark
# smoke runs). Installs the Debian packages it needs first. CI runs exactly this.
set -euo pipefail
here=$(cd "$(dirname "$0")/.." && pwd)
sh "$here/scripts/install-deps.sh"
build=${XMAP_BUILD_DIR:-$here/build}
cmake -S "$here" -B "$build" -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo -DXMAP_WERROR=ON
cmake --build "$build"
ctest --test-dir "$build" --output-on-failure -j "$(nproc)"
