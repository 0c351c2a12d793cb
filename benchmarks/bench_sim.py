"""Benchmark the virtual testbed: default dataset generation time and size, the cost of
``--frames full``, and (optionally) the paper-versus-simulation tables of the generated data.

Usage::

    python benchmarks/bench_sim.py                      # default dataset + frames=full on one recording
    python benchmarks/bench_sim.py --out build/simdata   # keep the dataset there
    python benchmarks/bench_sim.py --compare            # also score it the authors' way
    python benchmarks/bench_sim.py --skip-default       # only the frames=full cost

Prints markdown tables. Wall time depends on what else runs on the machine: the load average
at the start and the CPU time of the workers are printed beside it.
"""

from __future__ import annotations

import argparse
import os
import resource
import shutil
import sys
import tempfile
import time
from pathlib import Path


def _du(path):
    files = [p for p in Path(path).rglob("*") if p.is_file()]
    return sum(p.stat().st_size for p in files), len(files)


def _cpu_children():
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    s = resource.getrusage(resource.RUSAGE_SELF)
    return r.ru_utime + r.ru_stime + s.ru_utime + s.ru_stime


def bench_default(out, workers):
    from xrlab.sim import generate_dataset

    load = os.getloadavg()[0]
    c0, t0 = _cpu_children(), time.perf_counter()
    generate_dataset(out, seed=0, progress=False, executor=workers)
    wall = time.perf_counter() - t0
    cpu = _cpu_children() - c0
    size, n = _du(out)
    n_png = len(list(Path(out).rglob("*.png")))
    print("\n## Default dataset (seed 0, 60 s trials, frames=sample: a stereo pair every 5 s)\n")
    print("| recordings | files | PNGs | size (MB) | wall (s) | CPU (s) | workers | load avg at start |")
    print("|---|---|---|---|---|---|---|---|")
    print(f"| 41 | {n} | {n_png} | {size / 1e6:.0f} | {wall:.1f} | {cpu:.1f} | {workers} | {load:.2f} |")
    print(f"\nbudget: <= 180 s and <= 500 MB -> {'OK' if wall <= 180 and size <= 500e6 else 'OVER'}")
    return wall, size


def bench_full(tmp, duration=60.0):
    from xrlab.sim.generate import generate_recording
    from xrlab.sim.specs import select_specs

    spec = next(s for s in select_specs() if s.name == "S2_Petrol_Featurerich_75")
    rows = []
    for frames in ("none", "sample", "full"):
        d = Path(tmp) / frames
        c0, t0 = _cpu_children(), time.perf_counter()
        generate_recording(spec, d, seed=0, duration_s=duration, frames=frames)
        wall = time.perf_counter() - t0
        cpu = _cpu_children() - c0
        size, n = _du(d)
        n_png = len(list(d.rglob("*.png")))
        rows.append((frames, n_png, size, wall, cpu))
    print(f"\n## Cost of --frames per scenario recording ({spec.name}, {duration:.0f} s, one process)\n")
    print("| frames | PNGs | size (MB) | wall (s) | CPU (s) |")
    print("|---|---|---|---|---|")
    for f, n_png, size, wall, cpu in rows:
        print(f"| {f} | {n_png} | {size / 1e6:.1f} | {wall:.1f} | {cpu:.1f} |")
    (_, _, s0, w0, _), (_, _, sf, wf, cf) = rows[0], rows[-1]
    print(f"\n--frames full for the 32 scenario recordings (extrapolated): +{32 * (sf - s0) / 1e9:.1f} GB, "
          f"+{32 * (wf - w0) / 60:.0f} min on one core (~{32 * (wf - w0) / 120:.0f} min with 2 workers)")
    return rows


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=None, help="dataset folder (default: a temporary one, removed)")
    ap.add_argument("--jobs", type=int, default=None, help="worker processes (default: one per CPU)")
    ap.add_argument("--compare", action="store_true", help="score the dataset and print paper vs simulation")
    ap.add_argument("--skip-default", action="store_true")
    ap.add_argument("--skip-full", action="store_true")
    args = ap.parse_args(argv)
    workers = args.jobs or os.cpu_count() or 1
    tmp = tempfile.mkdtemp(prefix="bench_sim_")
    out = Path(args.out) if args.out else Path(tmp) / "dataset"
    try:
        if not args.skip_default:
            bench_default(out, workers)
            if args.compare:
                from xrlab.sim.fit import print_comparison

                t0 = time.perf_counter()
                print("\n## Paper vs simulation (scored the authors' way)\n")
                print_comparison(out)
                print(f"\n(scoring took {time.perf_counter() - t0:.0f} s)")
        if not args.skip_full:
            bench_full(Path(tmp) / "frames")
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
