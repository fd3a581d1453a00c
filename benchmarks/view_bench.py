#!/usr/bin/python3
"""The viewer's frame time next to render's (issue 14's benchmark).

Runs `kinvis view` in a 640x360 window under Xvfb (Mesa llvmpipe through GLX, or a GPU's GLX
where there is one) with a script: warm-up frames, then measured frames, then a report of the
window's frame times (kinvis view's `report` action: median and 99th percentile). One process
per run, several runs per case, medians of the runs. Cases:
  * the built-in distorted ball at 10k, 100k and 1M particles, against `kinvis render` of the
    same settings to a movie (its time per frame: the difference of two lengths of render over
    the difference of their frames, so start-up and warm-up cancel);
  * a generated 1024³ torus store (made once, reused: --dir) at 10k and 100k particles, with
    the default 1 GiB cache, against `kinvis bench` (render's frame loop, headless): at the
    level the cache holds (chosen automatically: the working set resident after warm-up), and
    at level 0, whose bricks outnumber what the cache holds, so bricks stream every frame: the
    99th percentile of the viewer's frame time there is the issue's "while bricks stream"
    figure.

  * --transfer: the transfer-function editor's cost on a generated CT-like head store
    (256x256x224 i16): after warm-up the script sets a function opaque on soft tissue instead
    of the store's own (bone) and reports the time it took to apply (the report's transfer_ms,
    uploads included) and, 30 frames (one second of animation) later, the share of particles
    where the new function is opaque; with no context, an isosurface and volume rendering.

    benchmarks/view_bench.py [--runs 3] [--particles 10000,100000,1000000] [--store-size 1024]
                             [--store-particles 10000,100000] [--dir DIR] [--skip-store]
                             [--skip-ball] [--transfer] [--kinvis PATH]

Prints Markdown tables for benchmarks/README.md and the machine.
"""
import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time

from bench_common import machine  # benchmarks/, beside this script

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
KINVIS = os.path.join(ROOT, "build", "app", "kinvis")
SIZE = "640x360"


def frames_for(particles):
    """(warm-up, measured) frames: fewer where a frame takes seconds."""
    return (10, 20) if particles >= 1000000 else (30, 60)


def view(arguments, particles, work):
    warm, measured = frames_for(particles)
    script = os.path.join(work, "bench.script")
    report = os.path.join(work, "report.json")
    if os.path.exists(report):
        os.remove(report)
    with open(script, "w") as f:
        f.write(f"wait {warm}\nreset-statistics\nwait {measured}\nreport {report}\nquit\n")
    subprocess.run(["xvfb-run", "-a", "-s", "-screen 0 1280x1024x24", KINVIS, "view", *arguments,
                    "--size", SIZE, "--particles", str(particles), "--script", script, "-q"],
                   check=True, capture_output=True, text=True)
    with open(report) as f:
        return json.load(f)


def render_frame_ms(particles, work):
    """render's time per frame on the ball, start-up and warm-up cancelled out."""
    warm, measured = frames_for(particles)
    times = []
    for frames in (warm, warm + measured):
        out = os.path.join(work, f"render-{frames}.mp4")
        start = time.perf_counter()
        subprocess.run([KINVIS, "render", "--size", SIZE, "--particles", str(particles),
                        "--frames", str(frames), "-o", out, "--force", "-q"], check=True)
        times.append(time.perf_counter() - start)
    return 1000 * (times[1] - times[0]) / measured


def bench_frame_ms(store, particles, level):
    warm, measured = frames_for(particles)
    out = subprocess.run([KINVIS, "bench", store, "--particles", str(particles), "--size", SIZE,
                          "--volume-level", level, "--frames",
                          str(measured), "--warmup-frames", str(warm), "--json", "-q"],
                         check=True, capture_output=True, text=True)
    return json.loads(out.stdout)["frame_ms_median"]


def make_store(directory, size):
    path = os.path.join(directory, f"torus-{size}x{size}x{size}-u16.kvs")
    if not os.path.exists(path):
        os.makedirs(directory, exist_ok=True)
        print(f"making {path} ...", file=sys.stderr, flush=True)
        subprocess.run([KINVIS, "preprocess", "--generate", "torus", "--dims", str(size),
                        str(size), str(size), "--type", "u16", "-o", path, "--plain"], check=True)
    return path


def transfer_table(directory, runs, work):
    head = os.path.join(directory, "head-256x256x224-i16.kvs")
    if not os.path.exists(head):
        os.makedirs(directory, exist_ok=True)
        subprocess.run([KINVIS, "preprocess", "--generate", "head", "--dims", "256", "256",
                        "224", "--type", "i16", "-o", head, "-q"], check=True)
    script = os.path.join(work, "transfer.script")
    first = os.path.join(work, "transfer-1.json")
    report = os.path.join(work, "transfer-30.json")
    with open(script, "w") as f:
        f.write(f"wait 10\ntf -100:0 -50:1 100:1 150:0\nwait 1\nreport {first}\nwait 29\n"
                f"report {report}\nquit\n")
    print()
    print("| context | particles | apply (median) | opaque share 1 frame after | 30 frames after "
          "| runs |")
    print("|---|---|---|---|---|---|")
    for context in ("none", "isosurface", "volume"):
        results = []
        for _ in range(runs):
            for path in (first, report):
                if os.path.exists(path):
                    os.remove(path)
            subprocess.run(["xvfb-run", "-a", "-s", "-screen 0 1280x1024x24", KINVIS, "view",
                            head, "--context-mode", context, "--size", SIZE, "--script", script,
                            "-q"], check=True, capture_output=True, text=True)
            with open(first) as f:
                one = json.load(f)
            with open(report) as f:
                results.append(json.load(f))
            results[-1]["opaque_share_1"] = one["opaque_share"]
        print(f"| {context} | {results[0]['particles']} | "
              f"{statistics.median(r['transfer_ms'] for r in results):.1f} ms | "
              f"{statistics.median(r['opaque_share_1'] for r in results):.3f} | "
              f"{statistics.median(r['opaque_share'] for r in results):.3f} | "
              + ", ".join("%.1f" % r["transfer_ms"] for r in results) + " |", flush=True)


def each(runs):
    return ", ".join("%.1f" % r["frame_ms"]["median"] for r in runs)


def median_of(runs, key, field="median"):
    return statistics.median(r[key][field] for r in runs)


def main():
    global KINVIS
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--runs", type=int, default=3)
    parser.add_argument("--particles", default="10000,100000,1000000")
    parser.add_argument("--store-particles", default="10000,100000")
    parser.add_argument("--store-size", type=int, default=1024)
    parser.add_argument("--dir", default=os.path.join(ROOT, "build", "bench-stores"))
    parser.add_argument("--skip-store", action="store_true")
    parser.add_argument("--skip-ball", action="store_true")
    parser.add_argument("--transfer", action="store_true",
                        help="only the transfer-function editor's table")
    parser.add_argument("--kinvis", default=KINVIS,
                        help="the kinvis executable to measure (another build's, for before/after)")
    args = parser.parse_args()
    KINVIS = args.kinvis
    budgets = [int(p) for p in args.particles.split(",")]
    print(f"machine: {machine()}")
    with tempfile.TemporaryDirectory() as work:
        print(f"viewer's OpenGL: {view([], 1000, work)['renderer']}")
        if args.transfer:
            transfer_table(args.dir, args.runs, work)
            return
        print()
        print("| data | particles | viewer frame (median) | p99 | simulate | draw | render frame | runs |")
        print("|---|---|---|---|---|---|---|---|")
        for particles in [] if args.skip_ball else budgets:
            runs = [view([], particles, work) for _ in range(args.runs)]
            rendered = statistics.median(render_frame_ms(particles, work) for _ in range(args.runs))
            print(f"| ball | {particles} | {median_of(runs, 'frame_ms'):.1f} ms | "
                  f"{median_of(runs, 'frame_ms', 'p99'):.1f} ms | "
                  f"{median_of(runs, 'simulate_ms'):.1f} ms | {median_of(runs, 'draw_ms'):.1f} ms | "
                  f"{rendered:.1f} ms | "
                  f"{each(runs)} |", flush=True)
        if args.skip_store:
            return
        store = make_store(args.dir, args.store_size)
        name = f"torus {args.store_size}³"
        budgets = [int(p) for p in args.store_particles.split(",")]
        print()
        print("| data | particles | bricks | viewer frame (median) | p99 | MiB read a frame | bench frame | runs |")
        print("|---|---|---|---|---|---|---|---|")
        for particles in budgets:
            # Resident: the level the cache holds (chosen automatically), nothing left to read
            # after warm-up. Streaming: level 0, whose bricks under 10k particles already
            # outnumber what the cache holds, so bricks are read every frame.
            for case, level in (("resident", "-1"), ("streaming", "0")):
                extra = [store, "--context-mode", "none", "--volume-level", level]
                runs = [view(extra, particles, work) for _ in range(args.runs)]
                benched = statistics.median(bench_frame_ms(store, particles, level)
                                            for _ in range(args.runs))
                read = statistics.median(r["measured_bytes_read"] / max(r["frame_ms"]["frames"], 1)
                                         for r in runs)
                print(f"| {name} | {particles} | {case}, level {runs[0]['level']} | "
                      f"{median_of(runs, 'frame_ms'):.1f} ms | "
                      f"{median_of(runs, 'frame_ms', 'p99'):.1f} ms | {read / 2**20:.0f} | "
                      f"{benched:.1f} ms | "
                      f"{each(runs)} |", flush=True)


if __name__ == "__main__":
    main()
