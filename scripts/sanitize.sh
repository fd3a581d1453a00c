#!/usr/bin/env bash
# Builds the asan preset (AddressSanitizer + UBSan, Debug) and runs, under it, the suites of
# everything that reads bytes from outside: base, formats, preprocess, the fuzz replays and
# seeds, and app (the ASan-built kinvis end to end, renders included). A memory error,
# undefined behaviour or a leak fails. What CI runs (scripts/test.sh).
#   scripts/sanitize.sh             that subset
#   scripts/sanitize.sh -R formats  any ctest arguments instead
# Leaks inside third-party libraries only are silenced by tests/sanitizers/lsan.supp (each
# entry says why). The runtime's own suites are left to the plain build: they take no file
# input, and under ASan's Debug build their simulations would take most of CI's time.
set -euo pipefail
cd "$(dirname "$0")/.."
cmake --preset asan >/dev/null
cmake --build build-asan --target kinvis kinvis_base_tests kinvis_formats_tests \
  kinvis_preprocess_tests kinvis_app_tests kinvis_fuzz_replay kinvis_fuzz_tests
export LSAN_OPTIONS="suppressions=$PWD/tests/sanitizers/lsan.supp:print_suppressions=0"
export UBSAN_OPTIONS="print_stacktrace=1:halt_on_error=1"
# intercept_tls_get_addr=0: the sanitizer runtimes of GCC <= 13 and LLVM <= 16 take a dynamic
# TLS block that happens to start 16 bytes past a page for glibc 2.19's layout and read the
# words before it, so at one exit in a few hundred the leak checker's tracer dies (SIGSEGV,
# "LeakSanitizer has encountered a fatal error", exit 1: the fresh clone's run of 540a20b, in
# VolumeRender.TheContextShowsLevelZero..., whose own checks had passed). The flag stops it
# (Mudlet/Mudlet#9809 and #9930 traced it); both stages below pass with it, no new leak reported.
asan="detect_leaks=1:allocator_may_return_null=1:intercept_tls_get_addr=0"
if [ $# -gt 0 ]; then
  export ASAN_OPTIONS="$asan"
  exec ctest --test-dir build-asan --output-on-failure -j"$(nproc)" "$@"
fi
# The readers' suites with the slow unwinder, which the HDF5 plugin entry of lsan.supp needs.
ASAN_OPTIONS="$asan:fast_unwind_on_malloc=0" \
  ctest --test-dir build-asan --output-on-failure -j"$(nproc)" -R '^(base|formats|preprocess|fuzz)\.'
# The whole program end to end (the app suite runs the ASan-built kinvis) with the fast one:
# the slow unwinder deadlocks inside llvmpipe, whose JIT registers its frames with libgcc's
# unwinder while holding the lock the unwinder takes.
ASAN_OPTIONS="$asan" \
  ctest --test-dir build-asan --output-on-failure -j"$(nproc)" -R '^app\.'
