#!/usr/bin/env bash
# Re-renders the golden images into tests/data/golden/ after an intended change to the renderer,
# its shaders or the particle rules: builds the GL and app test binaries in BUILD_DIR (default
# build), runs the golden tests (the GL tests', the volume renders and the viewer's of
# tests/app) with
# KINVIS_UPDATE_GOLDENS=1 (each writes its image instead of comparing), then runs them again
# normally. Look at the new PNGs (git diff shows which changed) and commit
# them with the change that caused them.
#   scripts/accept-goldens.sh [build-dir] [gtest filter, default *Golden*]
set -euo pipefail
cd "$(dirname "$0")/.."
build_dir=${1:-build}
filter=${2:-*Golden*}
cmake --build "$build_dir" --target kinvis_runtime_render_gl_tests kinvis_app_tests kinvis
binary="$build_dir/tests/kinvis_runtime_render_gl_tests"
KINVIS_UPDATE_GOLDENS=1 "$binary" --gtest_filter="$filter"
"$binary" --gtest_filter="$filter"
app="$build_dir/tests/kinvis_app_tests"
# The viewer's tests start their window under xvfb-run themselves.
app_filter='VolumeRender.*Golden*:View.BallScript*:View.AStoreStreams*'
KINVIS_UPDATE_GOLDENS=1 "$app" --gtest_filter="$app_filter"
"$app" --gtest_filter="$app_filter"
git status --short tests/data/golden/
