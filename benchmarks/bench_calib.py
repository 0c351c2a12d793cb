"""Benchmark: extrinsic calibration by least squares vs the authors' lever-arm grid search.

    python benchmarks/bench_calib.py [--quick] [--out benchmarks/results/bench_calib.md]

One simulated calibration run (:func:`xrlab.sim.calibration.simulate_calibration_run`: slow head-like
motion about all axes, mocap 100 Hz with 0.3 mm / 0.03 deg noise, device 72 Hz with 0.5 mm /
0.05 deg noise in its own world, the authors' MQ3 lever arm (0.024, 0.074, -0.130) m, a 14 deg
extrinsic rotation, a known world transform and a 0.2373 s clock offset) is calibrated by

- the authors' grid search (``grid_search_lever_arm``, 11^3 = 1331 points, 2/2/3 mm steps, per
  point: transform the reference, SE(3)-align the device, APE RMSE; association once, nearest,
  ``max_diff`` 0.05 s), given the true offset as the authors' synchronised clocks would;
- the same objective evaluated in closed form for every grid point (``method="vectorised"``);
- :func:`xrlab.core.calib.calibrate` (its default: the generalised least squares under a fitted
  noise model) in the authors' translation-only model, in the full model, and in the full model
  with the clock offset estimated from the data; and the ordinary least squares
  (``CalibrationOptions(noise="white")``), the right model for this white-noise run, for comparison.

This run has white noise and no drift: it measures the solver. Against a drifting device's truth
see ``benchmarks/bench_calib_truth.py``.

For each: wall and CPU time, the speed-up over the authors' grid (CPU time), the lever-arm
error against the truth, the rotation error, and the APE RMSE at the solution on the grid's
own objective (nearest association at the true offset, SE(3) alignment; metres, shown in mm).
BLAS is limited to one thread (the machine is shared; multi-threaded BLAS on 2 busy cores made
the least squares' SVDs ~20x slower).
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")

import argparse  # noqa: E402
import platform  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402
from tqdm import tqdm  # noqa: E402  (text bar: tqdm.auto warns in kernels without ipywidgets)

from xrlab.sim.calibration import MQ3_LEVER_ARM_M, rigid, simulate_calibration_run
from xrlab.core.calib import CalibrationOptions, calibrate, grid_search_lever_arm  # noqa: E402
from xrlab.core.rotations import rotation_angle  # noqa: E402

HERE = Path(__file__).resolve().parent


def _timed(fn, repeat):
    best_w = best_c = np.inf
    out = None
    for _ in range(repeat):
        w0, c0 = time.perf_counter(), time.process_time()
        out = fn()
        best_w = min(best_w, time.perf_counter() - w0)
        best_c = min(best_c, time.process_time() - c0)
    return out, best_w, best_c


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="30 s run instead of 60 s")
    ap.add_argument("--duration", type=float, default=None, help="run length, seconds (default 60; 30 with --quick)")
    ap.add_argument("--repeat", type=int, default=3, help="repeats of the fast methods (best time kept)")
    ap.add_argument("--out", default=str(HERE / "results" / "bench_calib.md"))
    ap.add_argument("--check", action="store_true", help="exit 1 when the README's claims fail: the default "
                    "translation-only calibration >= 10x faster than the grid (CPU), a lower APE than the grid, "
                    "lever-arm error <= 0.035 mm and rotation error <= 0.004 deg for the full model (the README "
                    "prints 0.03 mm, 0.003 deg)")
    args = ap.parse_args(argv)
    duration = args.duration or (30.0 if args.quick else 60.0)

    X = rigid((4.0, -12.0, 6.0), MQ3_LEVER_ARM_M)
    run = simulate_calibration_run(duration_s=duration, dev_rate_hz=72.0, extrinsic=X, time_offset_s=0.2373, seed=11)
    ref, dev, off = run.reference, run.device, run.time_offset_s
    # the authors' kind of ranges around the device (2 / 2 / 3 mm steps); the truth lies between grid
    # nodes (0.7, 0.8 and 1.2 mm from the nearest), as it would in practice
    ranges = ((0.0153, 0.0353), (0.0648, 0.0848), (-0.1462, -0.1162))

    def objective(t):
        """The grid's own objective at lever arm t (m): nearest association, SE(3) align, APE RMSE."""
        return grid_search_lever_arm(ref, dev, ranges=[(v, v) for v in t], steps=1, offset=off, method="loop").rmse_m

    rows = []
    grid, w, c = _timed(lambda: grid_search_lever_arm(ref, dev, ranges=ranges, offset=off, method="loop",
                                                      progress=lambda it: tqdm(it, desc="grid search", leave=False)), 1)
    rows.append(("authors' grid search, 11^3 points (loop: transform, align, APE per point)", grid.lever_arm_m, None,
                 w, c, grid.rmse_m))
    vec, w, c = _timed(lambda: grid_search_lever_arm(ref, dev, ranges=ranges, offset=off, method="vectorised"), args.repeat)
    rows.append(("same grid, objective in closed form (vectorised)", vec.lever_arm_m, None, w, c, vec.rmse_m))
    white = CalibrationOptions(noise="white")
    cases = [
        ("calibrate, translation-only (authors' model), offset given", dict(rotation=False, time_offset=off)),
        ("calibrate, full model (rotation), offset given", dict(rotation=True, time_offset=off)),
        ("calibrate, full model, offset estimated + refined", dict(rotation=True, time_offset="estimate")),
        ("ordinary least squares, translation-only, offset given", dict(rotation=False, time_offset=off, options=white)),
        ("ordinary least squares, full model, offset given", dict(rotation=True, time_offset=off, options=white)),
    ]
    cals = {}
    for label, kw in cases:
        cal, w, c = _timed(lambda kw=kw: calibrate(ref, dev, **kw), args.repeat)
        cals[label] = cal
        rows.append((label, cal.lever_arm_m, cal, w, c, objective(cal.lever_arm_m)))

    c_grid = rows[0][4]
    lines = [
        "# bench_calib",
        "",
        f"Simulated calibration run: {duration:.0f} s, mocap 100 Hz (0.3 mm, 0.03 deg), device 72 Hz (0.5 mm, 0.05 deg), "
        f"{len(dev)} device poses; true lever arm ({', '.join(f'{v * 1e3:.1f}' for v in run.lever_arm_m)}) mm, "
        f"extrinsic rotation {np.degrees(rotation_angle(X[:3, :3])):.2f} deg, clock offset {off * 1e3:.1f} ms. "
        f"Grid ranges x {ranges[0]}, y {ranges[1]}, z {ranges[2]} m, 11 steps each. "
        f"numpy {np.__version__}, BLAS threads {os.environ.get('OPENBLAS_NUM_THREADS')}; {platform.machine()}, "
        f"Python {platform.python_version()}; best of {args.repeat} for the fast rows, one run of the loop grid.",
        "",
        f"Command: `python benchmarks/bench_calib.py{' --quick' if args.quick else ''}`",
        "",
        "| method | wall (s) | CPU (s) | speed-up vs grid (CPU) | lever-arm error (mm, max abs axis) | "
        "rotation error (deg) | offset error (ms) | APE RMSE at solution (mm) |",
        "|---|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for label, la, cal, w, c, ape in rows:
        err = np.abs(la - run.lever_arm_m).max() * 1e3
        if cal is not None and cal.rotation_estimated:
            rot = f"{np.degrees(rotation_angle(cal.extrinsic[:3, :3].T @ X[:3, :3])):.4f}"
        else:
            rot = f"({np.degrees(rotation_angle(X[:3, :3])):.2f}: fixed to I)"
        offs = f"{(cal.time_offset_s - off) * 1e3:+.3f}" if cal is not None and cal.time_offset_estimated else "given"
        lines.append(f"| {label} | {w:.3f} | {c:.3f} | {c_grid / c:.0f}x | {err:.3f} | {rot} | {offs} | {ape * 1e3:.5f} |")
    lsq = rows[2]
    lsq_full = rows[3]
    ratio = c_grid / lsq[4]
    lines += [
        "",
        f"Targets: the default calibration (translation-only) {ratio:.0f}x faster than the authors' grid by CPU time "
        f"({'meets' if ratio >= 10 else 'MISSES'} >= 10x; full model {c_grid / lsq_full[4]:.0f}x; the ordinary least "
        f"squares {c_grid / rows[5][4]:.0f}x: the noise model costs the rest); APE RMSE at the "
        f"least-squares solution {lsq[5] * 1e3:.5f} mm vs {grid.rmse_m * 1e3:.5f} mm at the grid's best point "
        f"({'lower' if lsq[5] < grid.rmse_m else 'NOT lower'}). The closed-form grid evaluates the same objective "
        f"(equal to the loop to ~1e-13 m) {c_grid / rows[1][4]:.0f}x faster than the loop, so the brute force is slow "
        "because of its per-point pipeline, not because a grid must be; its answer is still quantised to the grid "
        "step and bounded by hand-picked ranges, and it has no rotation, no clock offset and no uncertainty.",
        "",
        "The APE RMSE column is the grid's objective (nearest association, up to 5 ms mismatch at 100 Hz, so it sits "
        "above the interpolated least-squares residual RMSE of "
        f"{cals[cases[0][0]].residual_rmse_m * 1e3:.3f} mm). CPU times of this process on a shared machine: expect "
        "some noise in the ratios.",
        "",
    ]
    text = "\n".join(lines)
    print(text)
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(text)
    print(f"wrote {out}")
    if args.check:
        full = cals[cases[1][0]]
        la_err = np.abs(full.lever_arm_m - run.lever_arm_m).max()
        rot_err = np.degrees(rotation_angle(full.extrinsic[:3, :3].T @ X[:3, :3]))
        fails = [m for ok, m in ((ratio >= 10, f"speed-up {ratio:.0f}x < 10x"),
                                 (lsq[5] < grid.rmse_m, "least-squares APE not lower than the grid's"),
                                 (la_err <= 0.035e-3, f"lever-arm error {la_err * 1e3:.4f} mm > 0.035 mm"),
                                 (rot_err <= 0.004, f"rotation error {rot_err:.5f} deg > 0.004 deg")) if not ok]
        print("check: " + ("; ".join(fails) if fails else "the README's calibration claims hold"))
        return 1 if fails else 0
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
