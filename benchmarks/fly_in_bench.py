#!/usr/bin/python3
"""The fly-in against the static overview (issue 15's benchmark).

Runs `kinvis bench STORE` with the static overview and with `--fly-in` (from the overview of the
whole store down to a region of its surface, where level 0's voxels span two pixels, over four
fifths of the measured frames, the last fifth held), several times each, one process per run, in
turn so that the machine's drift falls on both alike. Reports per case the medians of the frame
time's median and 99th percentile, and of the fly-in's last frame: the share of the particles in
view (in the frustum and in front) that sample level 0 and the share at the level the view wants
there; the bytes read, the hit rate and the peak RSS next to the cache budget. Draws the median
run's level-0 share and frame time against frame as an SVG (benchmarks/fly_in.svg).

    benchmarks/fly_in_bench.py [--store build/bench-stores/torus-2048x2048x1600-f32.kvs]
                               [--runs 3] [--frames 60] [--warmup 30] [--particles 100000]
                               [--budget 1G] [--context none|volume|isosurface]
                               [--svg benchmarks/fly_in.svg]

The store is made by benchmarks/volume_bench.py (its largest case) when missing. Targets: the
fly-in's median frame time within 1.2x of the overview's and its 99th percentile within 2x; at
the end at least 95 % of the particles in view at level 0; peak RSS under the budget plus the
overhead benchmarks/README.md states.
"""
import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile

from bench_common import machine  # benchmarks/, beside this script

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
KINVIS = os.path.join(ROOT, "build", "app", "kinvis")
STORE = os.path.join(ROOT, "build", "bench-stores", "torus-2048x2048x1600-f32.kvs")


def bench(kinvis, store, fly_in, args):
    command = [kinvis, "bench", store, "--particles", str(args.particles), "--frames",
               str(args.frames), "--warmup-frames", str(args.warmup), "--cache-budget", args.budget,
               "--json", "-q"]
    if args.context != "none":
        # As a preset, which builds from before bench had --context-mode read too.
        preset = os.path.join(tempfile.gettempdir(), f"kinvis-fly-in-{args.context}.json")
        with open(preset, "w") as file:
            json.dump({"context": {"mode": args.context}}, file)
        command += ["--preset", preset]
    if fly_in:
        command.append("--fly-in")
    out = subprocess.run(command, check=True, capture_output=True, text=True)
    return json.loads(out.stdout)


def svg_plot(run, path):
    """Level-0 share of the particles in view (left axis) and frame time (right) per frame."""
    frames = run["per_frame"]
    share = frames["visible_level0_share"]
    wanted = frames["visible_wanted_share"]
    ms = frames["frame_ms"]
    width, height, margin = 620, 360, 60
    n = len(ms)
    top_ms = max(ms) * 1.1
    sx = lambda i: margin + i / max(n - 1, 1) * (width - 2 * margin)
    sy = lambda v: height - margin - v * (height - 2 * margin)  # 0 .. 1
    sm = lambda v: height - margin - v / top_ms * (height - 2 * margin)
    out = [f'<svg xmlns="http://www.w3.org/2000/svg" width="{width}" height="{height}" '
           f'font-family="sans-serif" font-size="12">',
           f'<rect width="{width}" height="{height}" fill="white"/>']
    for k in range(0, 11, 2):
        v = k / 10
        out.append(f'<line x1="{margin}" y1="{sy(v)}" x2="{width - margin}" y2="{sy(v)}" stroke="#ddd"/>')
        out.append(f'<text x="{margin - 6}" y="{sy(v) + 4}" text-anchor="end">{k * 10}%</text>')
        out.append(f'<text x="{width - margin + 6}" y="{sy(v) + 4}">{v * top_ms:.0f}</text>')
    for i in range(0, n, 10):
        out.append(f'<text x="{sx(i)}" y="{height - margin + 18}" text-anchor="middle">{i}</text>')
    flying = n * 4 // 5
    out.append(f'<line x1="{sx(flying)}" y1="{margin}" x2="{sx(flying)}" y2="{height - margin}" '
               f'stroke="#999" stroke-dasharray="4 3"/>')
    for values, scale, colour, label in ((share, sy, "#1b9e77", "in view at level 0"),
                                         (wanted, sy, "#7570b3", "in view at the wanted level"),
                                         (ms, sm, "#d95f02", "frame time (ms, right)")):
        line = " ".join(f"{sx(i):.1f},{scale(v):.1f}" for i, v in enumerate(values))
        out.append(f'<polyline points="{line}" fill="none" stroke="{colour}" stroke-width="2"/>')
    for k, (colour, label) in enumerate((("#1b9e77", "particles in view at level 0"),
                                         ("#7570b3", "in view at the level the view wants"),
                                         ("#d95f02", "frame time, ms (right axis)"))):
        y = margin - 36 + 13 * k
        out.append(f'<rect x="{margin + 4}" y="{y - 8}" width="14" height="3" fill="{colour}"/>')
        out.append(f'<text x="{margin + 24}" y="{y - 3}">{label}</text>')
    out.append(f'<text x="{width / 2}" y="{height - 16}" text-anchor="middle">frame (the dashed '
               f'line: the camera arrives)</text>')
    out.append("</svg>")
    with open(path, "w") as f:
        f.write("\n".join(out) + "\n")


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--store", default=STORE)
    parser.add_argument("--runs", type=int, default=3)
    parser.add_argument("--frames", type=int, default=60)
    parser.add_argument("--warmup", type=int, default=30)
    parser.add_argument("--particles", type=int, default=100000)
    parser.add_argument("--budget", default="1G", help="the cache budget (kinvis bench --cache-budget)")
    parser.add_argument("--context", default="none", choices=["none", "volume", "isosurface"],
                        help="what bench draws around the particles (kinvis bench --context-mode)")
    parser.add_argument("--kinvis", action="append",
                        help="a kinvis executable to run (repeat for several builds, run in turn; "
                             "default build/app/kinvis); the plot shows the last")
    parser.add_argument("--svg", default=os.path.join(ROOT, "benchmarks", "fly_in.svg"))
    args = parser.parse_args()
    if not os.path.exists(args.store) and args.store == STORE:
        from volume_bench import make_store  # makes the generated torus store (6-8 minutes)
        make_store(os.path.dirname(STORE), "2048x2048x1600:f32")
    builds = args.kinvis or [KINVIS]
    cases = [(build, camera) for build in builds for camera in ("overview", "fly-in")]
    runs = {case: [] for case in cases}
    for r in range(args.runs):
        for case in cases:
            print(f"run {r + 1}/{args.runs}: {case[0]} {case[1]}", file=sys.stderr, flush=True)
            runs[case].append(bench(case[0], args.store, case[1] == "fly-in", args))
    med = lambda case, f: statistics.median(f(run) for run in runs[case])
    # The held frames (the last fifth): the share of the particles in view at level 0 over them.
    held = lambda r, key: statistics.median(r["per_frame"][key][len(r["per_frame"][key]) * 4 // 5:])
    print(f"machine: {machine()}")
    print("| build | camera | frame median | draw median | frame p99 | in view at level 0 (last frame; median "
          "of the held frames) | in view at the wanted level (last frame) | MB read per frame | "
          "hit rate | peak RSS | budget |")
    print("| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |")
    for case in cases:
        each = ", ".join(f"{r['frame_ms_median']:.1f}" for r in runs[case])
        print(f"| {case[0]} | {case[1]} | {med(case, lambda r: r['frame_ms_median']):.1f} ms ({each}) "
              f"| {med(case, lambda r: r['draw_ms_median']):.1f} ms "
              f"| {med(case, lambda r: r['frame_ms_p99']):.1f} ms "
              f"| {100 * med(case, lambda r: r['per_frame']['visible_level0_share'][-1]):.1f} %; "
              f"{100 * med(case, lambda r: held(r, 'visible_level0_share')):.1f} % "
              f"| {100 * med(case, lambda r: r['per_frame']['visible_wanted_share'][-1]):.1f} % "
              f"| {med(case, lambda r: r['bytes_read_per_frame_mean']) / 1e6:.2f} "
              f"| {med(case, lambda r: r['hit_rate']):.3f} "
              f"| {med(case, lambda r: r['peak_rss_bytes']) / 2**20:.0f} MiB "
              f"| {runs[case][0]['cache_budget_bytes'] / 2**20:.0f} MiB |")
    for build in builds:
        overview, fly_in = (build, "overview"), (build, "fly-in")
        ratio = med(fly_in, lambda r: r["frame_ms_median"]) / med(overview, lambda r: r["frame_ms_median"])
        p99 = med(fly_in, lambda r: r["frame_ms_p99"]) / med(overview, lambda r: r["frame_ms_median"])
        level0 = med(fly_in, lambda r: r["per_frame"]["visible_level0_share"][-1])
        print(f"\n{build}: fly-in median / overview median: {ratio:.2f} (target <= 1.2); fly-in p99 / "
              f"overview median: {p99:.2f} (target <= 2); in view at level 0 at the end: "
              f"{100 * level0:.1f} % (target >= 95 %)")
        context = runs[fly_in][0].get("context")
        if context:
            print(f"{build}: context at the end of the fly-in: {context}")
    last = runs[(builds[-1], "fly-in")]
    fly = sorted(last, key=lambda r: r["frame_ms_median"])[len(last) // 2]
    svg_plot(fly, args.svg)
    print(f"plot: {args.svg}")


if __name__ == "__main__":
    main()
