#!/usr/bin/env bash
# The main job on the built-in default dataset: the paper's "distorted ball" (a subdivided
# sphere with smooth radial displacement, generated in code) with particles following its first
# principal curvature direction, rendered headless to a movie. Nothing is downloaded.
set -euo pipefail
here=$(cd "$(dirname "$0")" && pwd)
"$here/setup.sh"
kinvis="$here/../build/app/kinvis"
out=${1:-"$here/../out"}
mkdir -p "$out"
out=$(cd "$out" && pwd)
"$kinvis" render -o "$out/kinetic-ball.mp4" --force
