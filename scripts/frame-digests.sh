#!/usr/bin/env bash
# Digests of deterministic frames, to prove a refactor changes no result: run it with the
# kinvis of the build before and of the build after, and compare the two SHA256 files.
#   scripts/frame-digests.sh KINVIS OUTDIR
# Renders 6 frames at 320x180 of meshes (the built-in ball, the ball with the flock preset,
# CGAL's bunny with trails, the cow with every rule) and --reproducible renders of CGAL's skull
# (each context, and with trails); writes OUTDIR/SHA256 (one line per frame and per preset file).
# Needs CGAL's sample data (libcgal-demo, extracted by the build into build/test-data).
set -euo pipefail
kinvis=$(realpath "$1")
out=$2
root=$(cd "$(dirname "$0")/.." && pwd)
data=$root/build/test-data/data
[ -d "$data/meshes" ] || { echo "frame-digests: no CGAL data in $data (build first)" >&2; exit 2; }
rm -rf "$out"
mkdir -p "$out"
common=(-q --size 320x180 --frames 6)
"$kinvis" render "${common[@]}" -o "$out/ball" >/dev/null
"$kinvis" render "${common[@]}" --preset flock -o "$out/ball-flock" >/dev/null
"$kinvis" render "$data/meshes/bunny00.off" "${common[@]}" --preset water \
  --particles-shape trails -o "$out/bunny-water" >/dev/null
"$kinvis" render "$data/meshes/cow.off" "${common[@]}" --flock on --repulsion on --random on \
  --density on --particles-shape comets --color-source velocity -o "$out/cow-all" >/dev/null
printf '2.0 0\n2.9 1\n4.0 0\n' >"$out/skull.tf"
"$kinvis" preprocess "$data/images/skull_2.9.inr" -o "$out/skull.kvs" --tf "$out/skull.tf" -q
for mode in isosurface volume none; do
  "$kinvis" render "$out/skull.kvs" "${common[@]}" --particles 3000 --reproducible \
    --context-mode "$mode" -o "$out/skull-$mode" >/dev/null
done
"$kinvis" render "$out/skull.kvs" "${common[@]}" --particles 3000 --reproducible --flock on \
  --random on --context-mode none --particles-shape trails -o "$out/skull-all" >/dev/null
rm -f "$out/skull.kvs"
(cd "$out" && find . -name '*.png' -o -name '*.preset.json' | sort | xargs sha256sum) >"$out/SHA256"
echo "frame-digests: $(wc -l <"$out/SHA256") files in $out/SHA256"
