#!/usr/bin/env bash
# The main job on the built-in default dataset: generate a 256^3 volume of noisy blobs,
# preprocess it into a multiresolution store and describe the result. Nothing is downloaded.
set -euo pipefail
here=$(cd "$(dirname "$0")" && pwd)
"$here/setup.sh"
kinvis="$here/../build/app/kinvis"
out=${1:-"$here/../out"}
mkdir -p "$out"
"$kinvis" generate --shape blobs --size 256x256x256 --type u16 -o "$out/blobs.raw" --force
"$kinvis" preprocess "$out/blobs.raw" --dims 256 256 256 --type u16 -o "$out/blobs.kvs" --force
"$kinvis" info "$out/blobs.kvs" --verify
