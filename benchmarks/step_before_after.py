#!/usr/bin/env python3
"""The mesh and volume step times of two builds, measured in one run, in turn (A B A B ...),
so that the machine's drift (15-30 % over minutes) falls on both alike. For refactors, which
must leave the step within noise, and for optimisations, which must move it.

    benchmarks/step_before_after.py --before OLD_BUILD --after build --store STORE.kvs

A build is a build folder (app/kinvis, benchmarks/kinvis_mesh_bench) or a folder holding those
two files. Mesh: kinvis_mesh_bench's stepBenchmark at 100 000 particles under the curvature,
density and all-rules sets (medians of its repetitions). Volume: `kinvis bench STORE --json`
at 100 000 particles (the median frame, its simulation, and the step's phases). Each figure is
the median over the rounds; the last column is after / before.
"""
import argparse
import json
import pathlib
import statistics
import subprocess
import sys

from bench_common import machine

RULE_SETS = {"curvature": 1, "density": 4, "all": 5}  # stepBenchmark's rule-set index


def tool(build, name, subfolder):
    build = pathlib.Path(build)
    for candidate in (build / subfolder / name, build / name):
        if candidate.is_file():
            return str(candidate)
    sys.exit(f"step_before_after: no {name} in {build}")


def mesh_steps(bench):
    pattern = "stepBenchmark/100000/(" + "|".join(str(i) for i in RULE_SETS.values()) + ")/"
    out = subprocess.run([bench, f"--benchmark_filter={pattern}", "--benchmark_repetitions=3",
                          "--benchmark_report_aggregates_only=true", "--benchmark_min_time=0.5",
                          "--benchmark_format=json"], check=True, capture_output=True, text=True)
    figures = {}
    # The harness prints its machine line before the JSON.
    for row in json.loads(out.stdout[out.stdout.index("{"):])["benchmarks"]:
        if row.get("aggregate_name") != "median":
            continue
        index = int(row["run_name"].split("/")[2])
        name = next(n for n, i in RULE_SETS.items() if i == index)
        to_ms = {"ns": 1e-6, "us": 1e-3, "ms": 1.0, "s": 1e3}[row["time_unit"]]
        figures[f"mesh step, {name} (ms)"] = row["real_time"] * to_ms
    return figures


def volume_frame(kinvis, store, frames):
    out = subprocess.run([kinvis, "bench", store, "--particles", "100000", "--frames", str(frames),
                          "--warmup-frames", "20", "--json", "-q"],
                         check=True, capture_output=True, text=True)
    result = json.loads(out.stdout)
    figures = {"volume frame (ms)": result["frame_ms_median"],
               "volume simulate (ms)": result["simulate_ms_median"]}
    for phase, ms in result["step_phases_ms_median"].items():
        figures[f"volume step: {phase} (ms)"] = ms
    return figures


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--before", required=True)
    parser.add_argument("--after", required=True)
    parser.add_argument("--store", required=True, help="a store for the volume figures")
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--frames", type=int, default=30)
    args = parser.parse_args()
    builds = {"before": args.before, "after": args.after}
    runs = {label: {} for label in builds}
    for round_ in range(args.rounds):
        for label, build in builds.items():
            print(f"round {round_ + 1}/{args.rounds}: {label}", file=sys.stderr, flush=True)
            figures = mesh_steps(tool(build, "kinvis_mesh_bench", "benchmarks"))
            figures.update(volume_frame(tool(build, "kinvis", "app"), args.store, args.frames))
            for key, value in figures.items():
                runs[label].setdefault(key, []).append(value)
    print(f"Machine: {machine()}. {args.rounds} rounds, before and after in turn.\n")
    print("| figure | before (median) | after (median) | after / before | before runs | after runs |")
    print("| --- | --- | --- | --- | --- | --- |")
    for key in runs["before"]:
        before, after = runs["before"][key], runs["after"].get(key, [])
        if not after:
            continue
        b, a = statistics.median(before), statistics.median(after)
        ratio = a / b if b > 0 else float("nan")
        fmt = lambda values: ", ".join(f"{v:.2f}" for v in values)
        print(f"| {key} | {b:.2f} | {a:.2f} | {ratio:.3f} | {fmt(before)} | {fmt(after)} |")


if __name__ == "__main__":
    main()
