#!/usr/bin/env bash
# Runs the libFuzzer targets (tests/fuzz/README.md) for SECONDS each, on the seed corpus
# tests/fuzz/corpus/TARGET plus what earlier runs here added (build-fuzz/corpus/TARGET).
#   scripts/fuzz.sh [SECONDS] [TARGET...]     (default: 20 s, every target)
# The mutations follow a fixed seed (KINVIS_FUZZ_SEED, default 1), so that from the checked-in
# corpus a run explores the same inputs every time: CI does not turn red by chance, and a long
# campaign is asked for with another seed.
# A finding (crash, sanitizer report, leak, timeout, out-of-memory) is kept under
# build-fuzz/findings/TARGET/; the script says where and exits 1. Once fixed, copy the input
# into tests/fuzz/regressions/TARGET/ so the normal test suite replays it from then on.
set -euo pipefail
cd "$(dirname "$0")/.."
seconds=${1:-20}
shift || true

cmake --preset fuzz >/dev/null
cmake --build --preset fuzz
targets=("$@")
if [ ${#targets[@]} -eq 0 ]; then
  mapfile -t targets < <(ls tests/fuzz/corpus)
fi

# Leaks inside third-party libraries only (tests/sanitizers/lsan.supp says why, line by line).
export LSAN_OPTIONS="suppressions=$PWD/tests/sanitizers/lsan.supp:print_suppressions=0"
export ASAN_OPTIONS="detect_leaks=1:abort_on_error=1:allocator_may_return_null=1"
export UBSAN_OPTIONS="print_stacktrace=1:halt_on_error=1"
# The two readers of foreign formats hand the bytes to a library kinvis cannot change, and both
# libraries trust what a damaged file says: OpenVDB 10 allocates and copies the sizes stored in
# it (io::bloscFromStream overflows a heap buffer), HDF5 1.10.8 follows a damaged local heap
# to a null pointer (H5F__accum_read). For these targets libFuzzer keeps going past a crash,
# out-of-memory or timeout, and each crash is sorted by its stack: one whose first frame past
# libc and the sanitizer's interceptors is in a shared library, reached from that library
# before any kinvis code (OpenVDB's overflow may land in Blosc's decompressor), is the
# library's own (moved to FINDINGS/known/, counted, reported upstream); any other fails
# (tests/fuzz/README.md).
library_of() {
  case "$1" in
    vdb) echo libopenvdb ;;
    hdf5_volume) echo libhdf5 ;;
    *) echo "" ;;
  esac
}
sort_library_crashes() {
  local target=$1 findings=$2 library crash report known frames
  library=$(library_of "$target")
  mkdir -p "$findings/known"
  for crash in "$findings"/crash-*; do
    [ -e "$crash" ] || continue
    report=$(build-fuzz/tests/fuzz/fuzz_"$target" "$crash" 2>&1 || true)
    # The stack past libc and the sanitizer's interceptors (which ASan may also print as the
    # plain libc name, e.g. `in memmove (fuzz_vdb+0x…)`, a frame of the fuzz binary: an
    # overflow in LZ4 under Blosc under OpenVDB showed so). The crash is the library's own when
    # its first frame is in a shared library (the library, or one it calls on a damaged file's
    # word, as OpenVDB calls Blosc and zlib) and, walking out, the library comes before any
    # frame of kinvis's own code (the fuzz binary).
    frames=$(grep -E '^ +#[0-9]+ ' <<<"$report" |
      grep -v -E '__interceptor_|__sanitizer|__asan|libstdc\+\+|libc\.so|sysdeps|string/' |
      grep -v -E ' in (memmove|memcpy|memset|memcmp|bcmp|strlen|strnlen|strcpy|strncpy|strcmp|strncmp) \(' ||
      true)
    if awk -v lib="$library" -v own="fuzz_$target" '
        NR == 1 && !/\.so/ {exit 1}
        index($0, own) {exit 1}
        index($0, lib) {found = 1; exit 0}
        END {exit found ? 0 : 1}' <<<"$frames"; then
      mv "$crash" "$findings/known/"
    else
      # Kept in CI's log, where the findings folder is gone when the run ends.
      echo "fuzz: $target: $(basename "$crash") is not $library's own; its stack:"
      grep -m1 -E 'ERROR|SUMMARY|deadly' <<<"$report" | sed 's/^/    /' || true
      head -n 12 <<<"$frames" | sed 's/^/  /'
      echo "  its bytes (base64): $(head -c 3000 "$crash" | base64 -w0)"
    fi
  done
  known=$(ls "$findings/known" | wc -l)
  [ "$known" -eq 0 ] || echo "fuzz: $target: $known inputs crash inside $library itself (tests/fuzz/README.md)"
  ! ls "$findings"/crash-* >/dev/null 2>&1
}

status=0
for target in "${targets[@]}"; do
  corpus=build-fuzz/corpus/$target findings=build-fuzz/findings/$target
  mkdir -p "$corpus" "$findings"
  log=build-fuzz/fuzz-$target.log
  echo "fuzz: $target for ${seconds} s"
  # -timeout: one input taking 10 s is a hang; -rss_limit_mb: 2.5 GB resident is a runaway;
  # single allocations may ask for more (a damaged size field must end in std::bad_alloc,
  # which kinvis turns into a message: fuzz_main.cpp).
  extra=()
  if [ -n "$(library_of "$target")" ]; then
    extra=(-fork=1 -ignore_ooms=1 -ignore_timeouts=1 -ignore_crashes=1)
  fi
  rc=0
  build-fuzz/tests/fuzz/fuzz_"$target" "${extra[@]}" "$corpus" "tests/fuzz/corpus/$target" \
      -seed="${KINVIS_FUZZ_SEED:-1}" -max_total_time="$seconds" -timeout=10 -rss_limit_mb=2560 -malloc_limit_mb=65536 -max_len=262144 \
      -artifact_prefix="$findings/" -print_final_stats=1 >"$log" 2>&1 || rc=$?
  if [ -n "$(library_of "$target")" ]; then
    # Out-of-memory, timeouts and the library's own crashes are counted; anything else fails.
    rc=0
    sort_library_crashes "$target" "$findings" || rc=1
    if ls "$findings" | grep -v -E '^(oom-|timeout-|known$)' | grep -q .; then rc=1; fi
  fi
  if [ "$rc" -ne 0 ]; then
    status=1
    echo "fuzz: $target FOUND A PROBLEM: $(grep -m1 -E 'ERROR|SUMMARY|deadly|timeout' "$log" || true)"
    ls "$findings" | sed "s|^|  $findings/|"
    echo "  the whole report: $log"
  fi
  # libFuzzer's last status line: "#RUNS ... cov: EDGES ft: FEATURES corp: INPUTS/SIZE ...".
  awk -v t="$target" '/^#[0-9]+/ {runs=$1; gsub(/[#:]/, "", runs)
      for (i = 1; i < NF; ++i) {if ($i == "cov:") cov=$(i+1); if ($i == "ft:") ft=$(i+1)
        if ($i == "corp:") {corp=$(i+1); sub(/\/.*/, "", corp)}
        if ($i == "oom/timeout/crash:") lost=", out-of-memory/timeout/crash " $(i+1)}}
    END {printf "fuzz: %s: %s runs, coverage %s edges, %s features, corpus %s inputs%s\n",
      t, runs, cov, ft, corp, lost}' "$log"
done
exit $status
