#!/usr/bin/env bash
# Re-renders the golden images of the GL tests into tests/data/golden/ after an intended change
# to the renderer or its shaders: builds the GL test binary in BUILD_DIR (default build), runs
# the golden tests with KINVIS_UPDATE_GOLDENS=1 (each writes its image instead of comparing),
# then runs them again normally. Look at the new PNGs (git diff shows which changed) and commit
# them with the change that caused them.
#   scripts/accept-goldens.sh [build-dir] [gtest filter, default *Golden*]
set -euo pipefail
cd "$(dirname "$0")/.."
build_dir=${1:-build}
filter=${2:-*Golden*}
cmake --build "$build_dir" --target kinvis_runtime_gl_tests
binary="$build_dir/tests/kinvis_runtime_gl_tests"
KINVIS_UPDATE_GOLDENS=1 "$binary" --gtest_filter="$filter"
"$binary" --gtest_filter="$filter"
git status --short tests/data/golden/
