#!/usr/bin/env bash
# Checks C++ sources against the repository's .clang-format (Debian clang-format), includes
# sorted within their blocks. CI runs it through CTest (format.*).
#   scripts/check-format.sh            every tracked .h and .cpp
#   scripts/check-format.sh FILE...    those files
#   scripts/check-format.sh --fix      reformat every tracked source in place
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
cd "$root"
command -v clang-format >/dev/null || { echo "check-format: clang-format is not installed (scripts/setup.sh installs it)" >&2; exit 2; }
fix=0
if [ "${1:-}" = "--fix" ]; then fix=1; shift; fi
if [ $# -gt 0 ]; then
  files=("$@")
else
  mapfile -t files < <(git ls-files '*.h' '*.cpp')
fi
if [ "$fix" = 1 ]; then
  clang-format -i --style=file "${files[@]}"
  echo "check-format: reformatted ${#files[@]} files"
  exit 0
fi
bad=()
for file in "${files[@]}"; do
  clang-format --dry-run -Werror --style=file "$file" >/dev/null 2>&1 || bad+=("$file")
done
if [ ${#bad[@]} -gt 0 ]; then
  for file in "${bad[@]}"; do echo "check-format: $file is not formatted (scripts/check-format.sh --fix)"; done
  exit 1
fi
echo "check-format: ${#files[@]} files formatted"
