#!/usr/bin/env bash
# Builds kinvis with warnings as errors and runs the whole test suite (what CI runs): the
# normal suite, then the readers' suites under AddressSanitizer + UBSan (scripts/sanitize.sh),
# then every fuzz target for 20 s (scripts/fuzz.sh). Any failure stops it, non-zero.
#   scripts/test.sh               everything
#   scripts/test.sh -R formats    a subset of the normal suite only (any ctest arguments)
set -euo pipefail
here=$(cd "$(dirname "$0")" && pwd)
KINVIS_PRESET=ci "$here/setup.sh"
cd "$here/.."
ctest --test-dir build --output-on-failure -j"$(nproc)" "$@"
if [ $# -eq 0 ]; then
  echo "test: the readers' suites under AddressSanitizer + UBSan"
  "$here/sanitize.sh"
  echo "test: every fuzz target for 20 s"
  "$here/fuzz.sh" 20
fi
