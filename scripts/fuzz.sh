#!/usr/bin/env bash
# Runs the libFuzzer targets (tests/fuzz/README.md) for SECONDS each, on the seed corpus
# tests/fuzz/corpus/TARGET plus what earlier runs here added (build-fuzz/corpus/TARGET).
#   scripts/fuzz.sh [SECONDS] [TARGET...]     (default: 20 s, every target)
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
# Moves the vdb target's crashes whose report is OpenVDB's own heap overflow (the first frame
# past the memcpy / istream::read is io::bloscFromStream or io::zipFromStream) into
# FINDINGS/known/; fails when any other crash is left.
known_openvdb_overflows() {
  local target=$1 findings=$2 crash report
  [ "$target" = vdb ] || return 0
  mkdir -p "$findings/known"
  for crash in "$findings"/crash-*; do
    [ -e "$crash" ] || continue
    report=$(build-fuzz/tests/fuzz/fuzz_vdb "$crash" 2>&1 || true)
    if grep -q "ERROR: AddressSanitizer: heap-buffer-overflow" <<<"$report" &&
        grep -E '^ +#[0-9]+ ' <<<"$report" | grep -v -E '__interceptor_|libstdc\+\+' |
        grep -m1 . | grep -q -E 'io::(blosc|zip)FromStream'; then
      mv "$crash" "$findings/known/"
    fi
  done
  known=$(ls "$findings/known" | wc -l)
  [ "$known" -eq 0 ] || echo "fuzz: vdb: $known inputs hit OpenVDB's known heap overflow (tests/fuzz/README.md)"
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
  # OpenVDB 10 trusts the sizes stored in a file (a string's length, a block's): a damaged
  # one makes it allocate gigabytes before any check of ours can run. Those out-of-memory
  # findings, and the slow reads of trees it builds from them, are counted, not fatal, for
  # this target alone (tests/fuzz/README.md); crashes and sanitizer reports still are.
  # It also overflows a heap buffer on a damaged block size (io::bloscFromStream, zipFromStream):
  # those crashes are sorted out below, by their stack, as the known third-party one.
  if [ "$target" = vdb ]; then
    extra=(-fork=1 -ignore_ooms=1 -ignore_timeouts=1 -ignore_crashes=1)
  fi
  rc=0
  build-fuzz/tests/fuzz/fuzz_"$target" "${extra[@]}" "$corpus" "tests/fuzz/corpus/$target" \
      -max_total_time="$seconds" -timeout=10 -rss_limit_mb=2560 -malloc_limit_mb=65536 -max_len=262144 \
      -artifact_prefix="$findings/" -print_final_stats=1 >"$log" 2>&1 || rc=$?
  if [ "$target" = vdb ]; then
    # Out-of-memory, timeouts and the known overflow are counted; anything else fails.
    rc=0
    known_openvdb_overflows "$target" "$findings" || rc=1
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
