#!/usr/bin/python3
"""End-to-end preprocessing throughput (issue 2's benchmark).

Generates a procedural volume with `kinvis generate` (once; reused when present), measures the
time to merely read the raw file sequentially (the physical limit), then runs
`kinvis preprocess` several times and reports medians of wall time, voxels/s and peak RSS, plus
stored bytes per voxel. Each run's brick checksums are digested and must agree across runs, so
an optimisation cannot silently change the output.

    benchmarks/preprocess_throughput.py --size 1024 [--runs 3] [--memory-limit 2G] [--dir DIR]

Prints a Markdown table row for benchmarks/README.md, and the machine it ran on.
"""
import argparse
import hashlib
import json
import os
import statistics
import subprocess
import sys
import time

from bench_common import machine  # benchmarks/, beside this script

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def brick_digest(store):
    """SHA-256 over every level's (key, crc32[5]) rows, in order."""
    import h5py  # Debian python3-h5py

    digest = hashlib.sha256()
    with h5py.File(store, "r") as f:
        for level in range(int(f.attrs["level_count"])):
            index = f[f"levels/{level}/index"][...]
            digest.update(index["key"].tobytes())
            digest.update(index["crc32"].tobytes())
    return digest.hexdigest()[:16]


def sequential_read_seconds(path):
    start = time.perf_counter()
    with open(path, "rb", buffering=0) as f:
        while f.read(16 << 20):
            pass
    return time.perf_counter() - start


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--size", type=int, default=1024, help="edge of the cubic volume")
    parser.add_argument("--shape", default="blobs")
    parser.add_argument("--runs", type=int, default=3)
    parser.add_argument("--memory-limit", default="2G")
    parser.add_argument("--dir", default=os.environ.get("KINVIS_BENCH_DIR", "/tmp/kinvis-bench"))
    parser.add_argument("--kinvis", default=os.path.join(ROOT, "build", "app", "kinvis"))
    args = parser.parse_args()

    os.makedirs(args.dir, exist_ok=True)
    n = args.size
    raw = os.path.join(args.dir, f"{args.shape}-{n}.u16.raw")
    if not os.path.exists(raw) or os.path.getsize(raw) != 2 * n**3:
        subprocess.run([args.kinvis, "generate", "--shape", args.shape, "--size", f"{n}x{n}x{n}",
                        "--type", "u16", "-o", raw, "--force", "--plain"], check=True)
    read_seconds = min(sequential_read_seconds(raw) for _ in range(2))

    store = os.path.join(args.dir, f"{args.shape}-{n}.kvs")
    results, digests = [], set()
    for run in range(args.runs):
        # Start from no store, so a run does not also pay for unlinking the previous one.
        if os.path.exists(store):
            os.remove(store)
        done = subprocess.run(
            [args.kinvis, "preprocess", raw, "--dims", str(n), str(n), str(n), "--type", "u16",
             "-o", store, "--force", "--json", "--memory-limit", args.memory_limit],
            check=True, capture_output=True, text=True)
        event = [json.loads(line) for line in done.stdout.splitlines() if '"done"' in line][-1]
        results.append(event)
        digests.add(brick_digest(store))
        print(f"run {run + 1}: {event['seconds']:.2f} s, {event['voxels_per_second'] / 1e6:.1f} M voxels/s, "
              f"peak RSS {event['peak_rss_bytes'] / 2**20:.0f} MiB", file=sys.stderr)
    info = json.loads(subprocess.run([args.kinvis, "info", store, "--json", "--verify"], check=True,
                                     capture_output=True, text=True).stdout)
    if len(digests) != 1 or not info["verify"]["ok"]:
        sys.exit(f"result check failed: digests {digests}, verify {info['verify']['ok']}")

    seconds = statistics.median(r["seconds"] for r in results)
    rate = statistics.median(r["voxels_per_second"] for r in results)
    rss = statistics.median(r["peak_rss_bytes"] for r in results)
    voxels = n**3
    print(f"machine: {machine()}; LP/TBB threads: {os.cpu_count()}")
    print("| volume | runs | preprocess (median) | voxels/s | sequential read | read rate | "
          "peak RSS | --memory-limit | stored bytes/voxel | bricks stored/empty (level 0) | digest |")
    level0 = info["levels"][0]
    print(f"| {args.shape} {n}³ u16 ({2 * voxels / 2**30:.2f} GiB) | {args.runs} | {seconds:.1f} s | "
          f"{rate / 1e6:.1f} M | {read_seconds:.2f} s | {voxels / read_seconds / 1e6:.0f} M voxels/s | "
          f"{rss / 2**20:.0f} MiB | {args.memory_limit} | {info['stored_bytes_per_voxel']:.2f} | "
          f"{level0['bricks_stored']}/{level0['bricks_empty']} | {digests.pop()} |")


if __name__ == "__main__":
    main()
