#!/usr/bin/env bash
# Installs every Debian package kinvis uses (scripts/packages.txt) and builds it.
# Idempotent: packages already installed are skipped, and the build is incremental.
#
#   scripts/setup.sh            install and build (build/)
#   scripts/setup.sh --no-build install only
#   KINVIS_PRESET=ci scripts/setup.sh   build with warnings as errors (CI)
set -euo pipefail
here=$(cd "$(dirname "$0")" && pwd)
root=$(cd "$here/.." && pwd)
preset=${KINVIS_PRESET:-default}

build=1
for arg in "$@"; do
  case "$arg" in
    --no-build) build=0 ;;
    *) echo "setup.sh: unknown option $arg" >&2; exit 2 ;;
  esac
done

mapfile -t packages < <(grep -v '^\s*#' "$here/packages.txt" | sed 's/\s.*//' | grep -v '^$')
missing=()
for package in "${packages[@]}"; do
  if ! dpkg-query -W -f='${Status}' "$package" 2>/dev/null | grep -q "install ok installed"; then
    missing+=("$package")
  fi
done
if [ ${#missing[@]} -gt 0 ]; then
  echo "setup: installing ${#missing[@]} Debian packages: ${missing[*]}"
  sudo_cmd=()
  [ "$(id -u)" -ne 0 ] && sudo_cmd=(sudo)
  "${sudo_cmd[@]}" apt-get update -qq
  DEBIAN_FRONTEND=noninteractive "${sudo_cmd[@]}" apt-get install -y -qq --no-install-recommends \
    "${missing[@]}" >/dev/null
else
  echo "setup: all ${#packages[@]} Debian packages are installed"
fi

if [ "$build" = 1 ]; then
  cd "$root"
  export CCACHE_DIR=${CCACHE_DIR:-$HOME/.cache/ccache}
  cmake --preset "$preset" >/dev/null
  bindir=build
  cmake --build "$bindir" -j"$(nproc)"
  echo "setup: built $root/$bindir/app/kinvis"
fi
