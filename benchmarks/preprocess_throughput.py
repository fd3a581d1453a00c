#!/usr/bin/python3
"""End-to-end preprocessing throughput (issue 2's benchmark).

Generates a procedural volume with `kinvis generate` (once; reused when present), measures the
time to merely read the raw file sequentially (the physical limit), then runs
`kinvis preprocess` several times and reports medians of wall time, voxels/s and peak RSS, plus
stored bytes per voxel. Each run's brick checksums are digested and must agree across runs, so
an optimisation cannot silently change the output.

    benchmarks/preprocess_throughput.py --size 1024 [--runs 3] [--memory-limit 2G[,256M,64M]]
        [--before OLD_KINVIS] [--dir DIR]

Prints a Markdown table for benchmarks/README.md (a row per build and limit: throughput, its
ratio to the first limit's, the tile width and workers the memory model chose, the model's
bytes and the measured peak above what a 16³ job peaks at), and the machine it ran on.
"""
import argparse
import json
import os
import statistics
import subprocess
import sys

from bench_common import brick_digest, machine, sequential_read_seconds  # benchmarks/

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def run_preprocess(kinvis, raw, n, store, limit):
    """One `kinvis preprocess` from no store; its "done" event."""
    # Start from no store, so a run does not also pay for unlinking the previous one.
    if os.path.exists(store):
        os.remove(store)
    done = subprocess.run(
        [kinvis, "preprocess", raw, "--dims", str(n), str(n), str(n), "--type", "u16",
         "-o", store, "--force", "--json", "--memory-limit", limit],
        check=True, capture_output=True, text=True)
    return [json.loads(line) for line in done.stdout.splitlines() if '"done"' in line][-1]


def baseline_rss(kinvis, folder):
    """The peak RSS of a 16³ job: what the program costs whatever the job (libraries, HDF5)."""
    raw = os.path.join(folder, "baseline-16.raw")
    subprocess.run([kinvis, "generate", "--size", "16x16x16", "-o", raw, "--force", "-q"], check=True)
    return run_preprocess(kinvis, raw, 16, os.path.join(folder, "baseline-16.kvs"), "2G")["peak_rss_bytes"]


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--size", type=int, default=1024, help="edge of the cubic volume")
    parser.add_argument("--shape", default="blobs")
    parser.add_argument("--runs", type=int, default=3)
    parser.add_argument("--memory-limit", default="2G",
                        help="one limit, or several separated by commas (2G,256M,64M): the runs "
                             "take them in turn, and each is compared with the first")
    parser.add_argument("--dir", default=os.environ.get("KINVIS_BENCH_DIR", "/tmp/kinvis-bench"))
    parser.add_argument("--kinvis", default=os.path.join(ROOT, "build", "app", "kinvis"))
    parser.add_argument("--before", help="another kinvis build, run in turn with --kinvis (before/after)")
    args = parser.parse_args()

    os.makedirs(args.dir, exist_ok=True)
    n = args.size
    raw = os.path.join(args.dir, f"{args.shape}-{n}.u16.raw")
    if not os.path.exists(raw) or os.path.getsize(raw) != 2 * n**3:
        subprocess.run([args.kinvis, "generate", "--shape", args.shape, "--size", f"{n}x{n}x{n}",
                        "--type", "u16", "-o", raw, "--force", "--plain"], check=True)
    read_seconds = min(sequential_read_seconds(raw) for _ in range(2))

    limits = args.memory_limit.split(",")
    builds = [("before", args.before), ("after", args.kinvis)] if args.before else [("", args.kinvis)]
    store = os.path.join(args.dir, f"{args.shape}-{n}.kvs")
    results = {(name, limit): [] for name, _ in builds for limit in limits}
    baselines = {name: baseline_rss(kinvis, args.dir) for name, kinvis in builds}
    digests = set()
    # Rounds of every build at every limit in turn, so the machine's drift touches all alike.
    for run in range(args.runs):
        for limit in limits:
            for name, kinvis in builds:
                event = run_preprocess(kinvis, raw, n, store, limit)
                results[(name, limit)].append(event)
                digests.add(brick_digest(store))
                print(f"run {run + 1} {name} {limit}: {event['seconds']:.2f} s, "
                      f"{event['voxels_per_second'] / 1e6:.1f} M voxels/s, "
                      f"tiles of {event['bricks_per_tile']} bricks, "
                      f"peak RSS {event['peak_rss_bytes'] / 2**20:.0f} MiB", file=sys.stderr)
    info = json.loads(subprocess.run([args.kinvis, "info", store, "--json", "--verify"], check=True,
                                     capture_output=True, text=True).stdout)
    if len(digests) != 1 or not info["verify"]["ok"]:
        sys.exit(f"result check failed: digests {digests}, verify {info['verify']['ok']}")

    voxels = n**3
    print(f"machine: {machine()}; LP/TBB threads: {os.cpu_count()}")
    print(f"{args.shape} {n}³ u16 ({2 * voxels / 2**30:.2f} GiB), {args.runs} runs each; sequential read "
          f"{read_seconds:.2f} s ({voxels / read_seconds / 1e6:.0f} M voxels/s); stored bytes/voxel "
          f"{info['stored_bytes_per_voxel']:.2f}; bricks stored/empty (level 0) "
          f"{info['levels'][0]['bricks_stored']}/{info['levels'][0]['bricks_empty']}; digest {digests.pop()}")
    print("| build | --memory-limit | runs (s) | voxels/s (median) | against the first limit | tile (bricks) | "
          "threads | model | peak RSS | peak above the 16³ job |")
    print("| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |")
    for name, _ in builds:
        first = statistics.median(r["voxels_per_second"] for r in results[(name, limits[0])])
        for limit in limits:
            rows = results[(name, limit)]
            rate = statistics.median(r["voxels_per_second"] for r in rows)
            rss = statistics.median(r["peak_rss_bytes"] for r in rows)
            model = rows[0].get("modelled_bytes")
            runs = ", ".join(f"{r['seconds']:.2f}" for r in rows)
            print(f"| {name} | {limit} | {runs} | "
                  f"{rate / 1e6:.1f} M | {rate / first:.2f} | {rows[0]['bricks_per_tile']} | "
                  f"{rows[0].get('threads', '')} | "
                  f"{'' if model is None else '%.0f MiB' % (model / 2**20)} | {rss / 2**20:.0f} MiB | "
                  f"{(rss - baselines[name]) / 2**20:.0f} MiB |")


if __name__ == "__main__":
    main()
