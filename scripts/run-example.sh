#!/usr/bin/env bash
# Builds xmap and runs its main job: case study 1 of the paper (sharing expertise), reduced to
# about two minutes, on the bundled street world: the claims table, plots and a report.
set -euo pipefail
here=$(cd "$(dirname "$0")/.." && pwd)
sh "$here/scripts/install-deps.sh"
build=${XMAP_BUILD_DIR:-$here/build}
# The default preset, as scripts/test.sh: the same tree, configured alike, builds once for both.
cmake -S "$here" --preset default -B "$build"
cmake --build "$build" --target xmap_exe xmap_vision_exe default_vocabulary
XMAP="$build/xmap" bash "$here/examples/case-study-1.sh" --reduced "${XMAP_EXAMPLE_OUT:-case-study-1}"
