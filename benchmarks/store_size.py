#!/usr/bin/env python3
"""A store's size, and what it costs to write and to use, for two builds in one run (issue 17).

    benchmarks/store_size.py --before OLD_BUILD --after build [--runs 3] [--workdir DIR]

Cases: CGAL's CT of a skull (skull_2.9.inr, float32 64³, from Debian's libcgal-demo), the
generated CT-like head (int16 HU, 256×256×224) and the generated blobs (uint16 512³). For each
build and case, in turn (A B A B ...) so the machine's drift falls on both: the preprocessing
time, the bytes per source voxel (all and per field, from `info --json`), the time of
`info --verify` (every chunk read, checked and decoded) and `kinvis bench STORE` at 100 000
particles (the median frame and its simulation: the runtime step on each build's own store).
A build is a build folder (app/kinvis) or a folder holding a kinvis binary.
"""
import argparse
import json
import pathlib
import statistics
import subprocess
import sys
import tarfile
import time

from bench_common import machine

FIELDS = ("scalar", "gradient", "curvature", "direction", "opacity")


def kinvis_of(build):
    build = pathlib.Path(build)
    for candidate in (build / "app" / "kinvis", build / "kinvis", build):
        if candidate.is_file():
            return str(candidate)
    sys.exit(f"store_size: no kinvis in {build}")


def cases(workdir):
    skull = workdir / "skull_2.9.inr"
    if not skull.exists():
        with tarfile.open("/usr/share/doc/libcgal-dev/data.tar.gz") as archive:
            member = next(m for m in archive.getmembers() if m.name.endswith("skull_2.9.inr"))
            skull.write_bytes(archive.extractfile(member).read())
    return {
        "CGAL skull_2.9.inr (f32 64³)": [str(skull)],
        "head (i16 256×256×224)": ["--generate", "head", "--dims", "256", "256", "224",
                                   "--type", "i16"],
        "blobs (u16 512³)": ["--generate", "blobs", "--dims", "512", "512", "512"],
    }


def timed(command):
    start = time.perf_counter()
    subprocess.run(command, check=True, capture_output=True, text=True)
    return time.perf_counter() - start


def sizes(kinvis, store):
    info = json.loads(subprocess.run([kinvis, "info", store, "--json"], check=True,
                                     capture_output=True, text=True).stdout)
    voxels = info["dims"][0] * info["dims"][1] * info["dims"][2]
    per_field = [0] * len(FIELDS)
    for level in info["levels"]:
        for i, name in enumerate(FIELDS):
            per_field[i] += level["field_bytes"][name]
    return info["stored_bytes"] / voxels, [b / voxels for b in per_field]


def frame(kinvis, store):
    out = subprocess.run([kinvis, "bench", store, "--particles", "100000", "--frames", "30",
                          "--warmup-frames", "20", "--json", "-q"],
                         check=True, capture_output=True, text=True)
    result = json.loads(out.stdout)
    return result["frame_ms_median"], result["simulate_ms_median"]


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--before", required=True)
    parser.add_argument("--after", required=True)
    parser.add_argument("--runs", type=int, default=3)
    parser.add_argument("--workdir", default="/tmp/kinvis-store-size")
    args = parser.parse_args()
    workdir = pathlib.Path(args.workdir)
    workdir.mkdir(parents=True, exist_ok=True)
    builds = {"before": kinvis_of(args.before), "after": kinvis_of(args.after)}
    rows = []
    for case, source in cases(workdir).items():
        figures = {label: {"preprocess": [], "verify": [], "frame": [], "simulate": []}
                   for label in builds}
        for run in range(args.runs):
            for label, kinvis in builds.items():
                print(f"{case}: run {run + 1}/{args.runs}, {label}", file=sys.stderr, flush=True)
                store = str(workdir / f"{label}.kvs")
                figures[label]["preprocess"].append(
                    timed([kinvis, "preprocess", *source, "-o", store, "--force", "-q"]))
                figures[label]["verify"].append(timed([kinvis, "info", store, "--verify"]))
                frame_ms, simulate_ms = frame(kinvis, store)
                figures[label]["frame"].append(frame_ms)
                figures[label]["simulate"].append(simulate_ms)
                figures[label]["size"] = sizes(kinvis, store)
        rows.append((case, figures))
    print(f"Machine: {machine()}. {args.runs} runs each, before and after in turn; medians.\n")
    print("| case | build | bytes / voxel | " + " | ".join(FIELDS) +
          " | preprocess (s) | verify (s) | frame (ms) | simulate (ms) |")
    print("| --- " * (8 + len(FIELDS)) + "|")
    for case, figures in rows:
        for label, f in figures.items():
            total, per_field = f["size"]
            median = {k: statistics.median(f[k]) for k in ("preprocess", "verify", "frame",
                                                           "simulate")}
            print(f"| {case} | {label} | {total:.2f} | " +
                  " | ".join(f"{b:.2f}" for b in per_field) +
                  f" | {median['preprocess']:.2f} | {median['verify']:.3f} | "
                  f"{median['frame']:.1f} | {median['simulate']:.1f} |")
    print("\nafter / before:")
    for case, figures in rows:
        b, a = figures["before"], figures["after"]
        ratio = lambda key: statistics.median(a[key]) / statistics.median(b[key])
        print(f"- {case}: size {a['size'][0] / b['size'][0]:.3f}, preprocess "
              f"{ratio('preprocess'):.3f}, verify {ratio('verify'):.3f}, frame "
              f"{ratio('frame'):.3f}, simulate {ratio('simulate'):.3f}")


if __name__ == "__main__":
    main()
