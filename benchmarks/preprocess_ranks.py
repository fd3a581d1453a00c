#!/usr/bin/python3
"""Preprocessing as several processes: `mpirun -n N kinvis preprocess` (issue 17's benchmark).

Runs, in turn, one process with every core, one process with one thread, and `mpirun -n R`
(one thread a rank unless --threads says otherwise) on the same raw volume, several rounds,
and reports each one's wall time (mpirun's start included), throughput and where rank 0's time
went (the value scan, level 0, the coarse levels). Every run must write the same bricks (the
digest of every level's index rows, chunk CRCs included) and pass `info --verify`. Also
measures the disk: a sequential read of the input (from the page cache, as the runs read it)
and a sequential write of 1 GiB with fdatasync, to set the runs' I/O against.

    benchmarks/preprocess_ranks.py --size 1024 --ranks 2 [--runs 3] [--raw FILE] [--dir DIR]

Prints a Markdown table for benchmarks/README.md and the machine it ran on.
"""
import argparse
import json
import os
import statistics
import subprocess
import sys
import time

from bench_common import brick_digest, machine, sequential_read_seconds  # benchmarks/

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
MPI_ENV = {"OMPI_ALLOW_RUN_AS_ROOT": "1", "OMPI_ALLOW_RUN_AS_ROOT_CONFIRM": "1"}


def sequential_write_seconds(folder, size=1 << 30):
    path = os.path.join(folder, "write-rate.bin")
    block = os.urandom(16 << 20)
    start = time.perf_counter()
    with open(path, "wb", buffering=0) as f:
        for _ in range(size // len(block)):
            f.write(block)
        os.fdatasync(f.fileno())
    seconds = time.perf_counter() - start
    os.remove(path)
    return seconds


def run(command, store):
    """One run from no store; its wall time, rank 0's "done" event and its stages' seconds."""
    for leftover in [store] + [f"{store}.part-{r}" for r in range(64)]:
        if os.path.exists(leftover):
            os.remove(leftover)
    start = time.perf_counter()
    done = subprocess.run(command, check=True, capture_output=True, text=True,
                          env={**os.environ, **MPI_ENV})
    wall = time.perf_counter() - start
    events = [json.loads(line) for line in done.stdout.splitlines() if line.startswith("{")]
    stages = {e["stage"]: e["elapsed_s"] for e in events if e.get("event") == "stage_done"}
    return wall, [e for e in events if e.get("event") == "done"][-1], stages


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--size", type=int, default=1024, help="edge of the cubic u16 volume")
    parser.add_argument("--ranks", type=int, default=2)
    parser.add_argument("--runs", type=int, default=3)
    parser.add_argument("--raw", help="the volume (default: blobs of --size in --dir, generated once)")
    parser.add_argument("--dir", default=os.environ.get("KINVIS_BENCH_DIR", "/tmp/kinvis-bench"))
    parser.add_argument("--kinvis", default=os.path.join(ROOT, "build", "app", "kinvis"))
    parser.add_argument("--mpirun", default="mpirun")
    args = parser.parse_args()

    os.makedirs(args.dir, exist_ok=True)
    n = args.size
    raw = args.raw or os.path.join(args.dir, f"blobs-{n}.u16.raw")
    if not os.path.exists(raw) or os.path.getsize(raw) != 2 * n**3:
        subprocess.run([args.kinvis, "generate", "--shape", "blobs", "--size", f"{n}x{n}x{n}",
                        "--type", "u16", "-o", raw, "--force", "--plain"], check=True)
    read_seconds = min(sequential_read_seconds(raw) for _ in range(2))
    write_seconds = sequential_write_seconds(args.dir)

    store = os.path.join(args.dir, f"ranks-{n}.kvs")
    job = ["preprocess", raw, "--dims", str(n), str(n), str(n), "--type", "u16", "-o", store,
           "--json"]
    cores = os.cpu_count()
    configs = [
        (f"1 process, {cores} threads", [args.kinvis] + job),
        ("1 process, 1 thread", [args.kinvis] + job + ["--threads", "1"]),
        (f"mpirun -n {args.ranks}, {max(1, cores // args.ranks)} thread(s) a rank",
         [args.mpirun, "-n", str(args.ranks), "--oversubscribe", "--bind-to", "none", args.kinvis] + job),
    ]
    results = {name: [] for name, _ in configs}
    digests = set()
    for round_ in range(args.runs):
        for name, command in configs:
            wall, done, stages = run(command, store)
            results[name].append((wall, done, stages))
            digests.add(brick_digest(store))
            print(f"run {round_ + 1} {name}: {wall:.2f} s wall, rank 0 {done['seconds']:.2f} s, "
                  f"stages {stages}", file=sys.stderr)
    info = json.loads(subprocess.run([args.kinvis, "info", store, "--json", "--verify"], check=True,
                                     capture_output=True, text=True).stdout)
    if len(digests) != 1 or not info["verify"]["ok"]:
        sys.exit(f"result check failed: digests {digests}, verify {info['verify']['ok']}")

    voxels = n**3
    source = 2 * voxels
    stored = info["file_bytes"]
    print(f"machine: {machine()}; cores: {cores}")
    print(f"blobs {n}³ u16 ({source / 2**30:.2f} GiB, in the page cache): sequential read "
          f"{read_seconds:.2f} s ({source / read_seconds / 2**20:.0f} MiB/s); write of 1 GiB with "
          f"fdatasync {write_seconds:.2f} s ({2**30 / write_seconds / 2**20:.0f} MiB/s); store "
          f"{stored / 2**20:.0f} MiB; digest {digests.pop()}, the same for every run")
    print("| run | wall (s), each round | median | M voxels/s | against 1 process | scan | level 0 | "
          "coarse levels | read / written (MiB/s) |")
    print("| --- | --- | --- | --- | --- | --- | --- | --- | --- |")
    first = statistics.median(w for w, _, _ in results[configs[0][0]])
    for name, _ in configs:
        rows = results[name]
        wall = statistics.median(w for w, _, _ in rows)
        stage = lambda key: statistics.median(s.get(key, 0) for _, _, s in rows)
        coarse = statistics.median(
            sum(v for k, v in s.items() if k.startswith("level ") and k != "level 0") for _, _, s in rows)
        print(f"| {name} | {', '.join(f'{w:.2f}' for w, _, _ in rows)} | {wall:.2f} | "
              f"{voxels / wall / 1e6:.1f} | {first / wall:.2f}× | {stage('scan'):.2f} | "
              f"{stage('level 0'):.2f} | {coarse:.2f} | "
              f"{source / wall / 2**20:.0f} / {stored / wall / 2**20:.0f} |")


if __name__ == "__main__":
    main()
