#!/usr/bin/env bash
# Makes the README's picture of `kinvis view` (docs/kinvis-view.png) with the script the tests
# run (tests/data/view/ball.script), in a 1280x720 window on a virtual display.
#   scripts/readme-screenshot.sh      (after scripts/setup.sh)
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
cd "$work"
xvfb-run -a -s "-screen 0 1920x1080x24" "$root/build/app/kinvis" view --plain --size 1280x720 \
  --script "$root/tests/data/view/ball.script"
mkdir -p "$root/docs"
cp window.png "$root/docs/kinvis-view.png"
echo "readme-screenshot: wrote docs/kinvis-view.png"
