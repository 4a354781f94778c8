#!/usr/bin/env bash
# Builds xmap and runs its main job on the bundled example data.
set -euo pipefail
here=$(cd "$(dirname "$0")/.." && pwd)
sh "$here/scripts/install-deps.sh"
build=${XMAP_BUILD_DIR:-$here/build}
cmake -S "$here" -B "$build" -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo
cmake --build "$build" --target xmap_exe default_vocabulary
XMAP="$build/xmap" bash "$here/examples/two-robots.sh"
