#!/usr/bin/python3
"""Frame time against data size and particle budget for stores (issue 4's benchmark).

Makes generated stores once (reused when present) with `kinvis preprocess --generate`, which
computes the volume as it bricks it, so the largest needs no raw file: by default a torus at
256³ and 1024³ u16, and 2048x2048x1600 f32 (25 GiB raw, more than this machine's 24 GiB of
memory).
Then runs `kinvis bench` (one store per process, so peak RSS is that store's) several times per
case and reports medians:
  * the same particle budget on every store: frame time, peak RSS next to the cache budget,
    hit rate and bytes read per frame after warm-up;
  * frame time against the particle budget (10k ... 1M) on one store, also drawn as an SVG
    plot (benchmarks/volume_frame_time.svg).

    benchmarks/volume_bench.py [--dir DIR] [--runs 3] [--particles 100000] [--budget 1G]
                               [--sizes 256,1024,2048x2048x1600:f32] [--sweep-size 1024]

Prints Markdown tables for benchmarks/README.md, the machine, and whether the targets hold:
the largest store's frame time within 1.2x of the smallest's; hit rate >= 99 % after warm-up.
"""
import argparse
import json
import os
import statistics
import subprocess
import sys
import time

from bench_common import machine  # benchmarks/, beside this script

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
KINVIS = os.path.join(ROOT, "build", "app", "kinvis")


def dims_of(text):
    parts = [int(p) for p in text.split("x")]
    return parts * 3 if len(parts) == 1 else parts


def make_store(directory, spec):
    """spec: "N" or "XxYxZ", optionally ":TYPE" (default u16)."""
    size, _, scalar = spec.partition(":")
    scalar = scalar or "u16"
    dims = dims_of(size)
    name = "torus-" + "x".join(str(d) for d in dims) + f"-{scalar}.kvs"
    path = os.path.join(directory, name)
    if os.path.exists(path):
        return path
    print(f"making {path} ...", file=sys.stderr, flush=True)
    start = time.perf_counter()
    subprocess.run([KINVIS, "preprocess", "--generate", "torus", "--dims", *map(str, dims),
                    "--type", scalar, "-o", path, "--plain"], check=True)
    print(f"  {time.perf_counter() - start:.0f} s", file=sys.stderr, flush=True)
    return path


def bench(store, particles, budget, runs, frames, warmup):
    results = []
    for _ in range(runs):
        out = subprocess.run([KINVIS, "bench", store, "--particles", str(particles),
                              "--cache-budget", budget, "--frames", str(frames),
                              "--warmup-frames", str(warmup), "--json", "-q"],
                             check=True, capture_output=True, text=True)
        results.append(json.loads(out.stdout))
    median = {key: statistics.median(r[key] for r in results)
              for key in ("frame_ms_median", "simulate_ms_median", "draw_ms_median", "hit_rate",
                          "bytes_read_per_frame_mean", "bytes_read_per_frame_max",
                          "peak_rss_bytes", "peak_resident_bytes", "fine_sample_share")}
    median["runs"] = [round(r["frame_ms_median"], 1) for r in results]
    median["raw_bytes"] = results[0]["raw_bytes"]
    median["level"] = results[0]["level"]
    median["dims"] = results[0]["dims"]
    median["cache_budget_bytes"] = results[0]["cache_budget_bytes"]
    return median


def mib(value):
    return f"{value / 2**20:.0f} MiB"


def svg_plot(points, path):
    """Frame time (ms) against particles, log-log, as a small hand-made SVG."""
    import math

    width, height, margin = 560, 360, 60
    xs = [math.log10(p) for p, _ in points]
    ys = [math.log10(t) for _, t in points]
    x0, x1 = math.floor(min(xs)), math.ceil(max(xs))
    y0, y1 = math.floor(min(ys)), math.ceil(max(ys))
    sx = lambda v: margin + (v - x0) / (x1 - x0) * (width - 2 * margin)
    sy = lambda v: height - margin - (v - y0) / (y1 - y0) * (height - 2 * margin)
    out = [f'<svg xmlns="http://www.w3.org/2000/svg" width="{width}" height="{height}" '
           f'font-family="sans-serif" font-size="12">',
           f'<rect width="{width}" height="{height}" fill="white"/>']
    for e in range(x0, x1 + 1):
        out.append(f'<line x1="{sx(e)}" y1="{margin}" x2="{sx(e)}" y2="{height - margin}" stroke="#ddd"/>')
        out.append(f'<text x="{sx(e)}" y="{height - margin + 18}" text-anchor="middle">{10 ** e:g}</text>')
    for e in range(y0, y1 + 1):
        out.append(f'<line x1="{margin}" y1="{sy(e)}" x2="{width - margin}" y2="{sy(e)}" stroke="#ddd"/>')
        out.append(f'<text x="{margin - 6}" y="{sy(e) + 4}" text-anchor="end">{10 ** e:g}</text>')
    line = " ".join(f"{sx(x):.1f},{sy(y):.1f}" for x, y in zip(xs, ys))
    out.append(f'<polyline points="{line}" fill="none" stroke="#d95f02" stroke-width="2"/>')
    for x, y in zip(xs, ys):
        out.append(f'<circle cx="{sx(x):.1f}" cy="{sy(y):.1f}" r="3.5" fill="#d95f02"/>')
    out.append(f'<text x="{width / 2}" y="{height - 16}" text-anchor="middle">particles</text>')
    out.append(f'<text x="16" y="{height / 2}" transform="rotate(-90 16 {height / 2})" '
               f'text-anchor="middle">frame time (ms)</text>')
    out.append("</svg>")
    with open(path, "w") as f:
        f.write("\n".join(out) + "\n")


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--dir", default=os.path.join(ROOT, "build", "bench-stores"))
    parser.add_argument("--runs", type=int, default=3)
    parser.add_argument("--particles", type=int, default=100000)
    parser.add_argument("--budget", default="1G")
    parser.add_argument("--frames", type=int, default=60)
    parser.add_argument("--warmup", type=int, default=60)
    parser.add_argument("--sizes", default="256,1024,2048x2048x1600:f32")
    parser.add_argument("--sweep-size", default="1024")
    parser.add_argument("--sweep", default="10000,30000,100000,300000,1000000")
    args = parser.parse_args()
    os.makedirs(args.dir, exist_ok=True)

    print(f"machine: {machine()}; {time.strftime('%Y-%m-%d')}")
    rows = []
    for size in args.sizes.split(","):
        store = make_store(args.dir, size)
        rows.append((size, bench(store, args.particles, args.budget, args.runs, args.frames, args.warmup)))
    print(f"\nSame budget ({args.particles} particles, --cache-budget {args.budget}), medians of {args.runs} runs:\n")
    print("| store | raw size | level | frame (median) | runs | simulate | draw | hit rate | read/frame (mean, max) | peak resident | peak RSS |")
    print("| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |")
    for size, r in rows:
        print(f"| torus {size} | {r['raw_bytes'] / 2**30:.2f} GiB | {r['level']} | "
              f"{r['frame_ms_median']:.1f} ms | {r['runs']} | {r['simulate_ms_median']:.1f} ms | "
              f"{r['draw_ms_median']:.1f} ms | {r['hit_rate']:.4f} | "
              f"{r['bytes_read_per_frame_mean'] / 1024:.0f} KiB, {r['bytes_read_per_frame_max'] / 1024:.0f} KiB | "
              f"{mib(r['peak_resident_bytes'])} | {mib(r['peak_rss_bytes'])} |")
    smallest, largest = rows[0][1], rows[-1][1]
    ratio = largest["frame_ms_median"] / smallest["frame_ms_median"]
    overhead = max(r["peak_rss_bytes"] - r["cache_budget_bytes"] for _, r in rows)
    print(f"\nlargest / smallest frame time: {ratio:.2f} (target <= 1.2: {'met' if ratio <= 1.2 else 'NOT met'})")
    print(f"hit rate after warm-up: min {min(r['hit_rate'] for _, r in rows):.4f} (target >= 0.99)")
    print(f"peak RSS over the cache budget: at most {mib(overhead)}")

    sweep_store = make_store(args.dir, args.sweep_size)
    points = []
    print(f"\nFrame time against the particle budget ({args.sweep_size} store), medians of {args.runs} runs:\n")
    print("| particles | frame (median) | runs | simulate | draw | hit rate | peak RSS |")
    print("| --- | --- | --- | --- | --- | --- | --- |")
    for particles in map(int, args.sweep.split(",")):
        r = bench(sweep_store, particles, args.budget, args.runs, args.frames, args.warmup)
        points.append((particles, r["frame_ms_median"]))
        print(f"| {particles} | {r['frame_ms_median']:.1f} ms | {r['runs']} | {r['simulate_ms_median']:.1f} ms | "
              f"{r['draw_ms_median']:.1f} ms | {r['hit_rate']:.4f} | {mib(r['peak_rss_bytes'])} |")
    plot = os.path.join(ROOT, "benchmarks", "volume_frame_time.svg")
    svg_plot(points, plot)
    print(f"\nplot: {os.path.relpath(plot, ROOT)}")


if __name__ == "__main__":
    main()
