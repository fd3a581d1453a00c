#!/usr/bin/env bash
# Builds kinvis with warnings as errors and runs the whole test suite (what CI runs).
#   scripts/test.sh               everything
#   scripts/test.sh -R formats    a subset (any ctest arguments)
set -euo pipefail
here=$(cd "$(dirname "$0")" && pwd)
KINVIS_PRESET=ci "$here/setup.sh"
cd "$here/.."
ctest --test-dir build --output-on-failure -j"$(nproc)" "$@"
