"""Benchmark: calibration against the simulator's truth, on realistic calibration recordings.

    python benchmarks/bench_calib_truth.py [--seeds 0,1,2,3,4] [--duration 60] [--check]
                                           [--out benchmarks/results/bench_calib_truth.md]

The simulator's own ``Calib_<Device>`` recordings (``xrlab.sim``: the slow calibration motion,
each of the five headsets with its tracking drift, scale error, jitter, latency and the clock the
UDP sync left; the same recordings ``xrlab simulate`` writes), for every seed given, calibrated
as ``xrlab calibrate GT XR --time-offset estimate`` does, by every estimator xrlab has
(:func:`xrlab.sim.calibration_truth.calibration_errors`):

- the generalised least squares (the default), the ordinary least squares it replaced
  (``noise="white"``), the translation-only model, the authors' 11^3 grid;
- the floor: the best linear unbiased estimator with the true noise covariance and everything
  but the lever arm handed to it, i.e. what no estimator can beat on these recordings (its
  expected error ``floor rms sd`` and, on each recording, its actual error).

Per recording: the lever-arm error against ``truth.json``, whether the stated 95 % region holds
the truth, the clock-offset error and whether its 95 % interval holds it. ``--check`` fails
(exit 1) unless: no recording is refused; every clock offset is within 2 ms; the generalised
least squares' RMS lever-arm error is at most 0.8 x the ordinary least squares' and at most
1.3 x the floor's; its 95 % regions hold the truth in at least 85 % of the recordings (the
share is measured, and printed, on 25 recordings: one miss moves it by 4 %).
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")

import argparse  # noqa: E402
import platform  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402
from tqdm import tqdm  # noqa: E402

from xrlab.report.tables import markdown_table  # noqa: E402
from xrlab.sim.calibration_truth import METHODS, calibration_errors  # noqa: E402
from xrlab.sim.specs import all_specs  # noqa: E402
from xrlab.sim.testbed import simulate_recording  # noqa: E402

HERE = Path(__file__).resolve().parent


def measure(seeds, duration_s):
    """Every recording's rows of :func:`calibration_errors`, as one frame."""
    specs = [s for s in all_specs() if s.kind == "calib"]
    rows = []
    for seed, spec in tqdm([(seed, spec) for seed in seeds for spec in specs], desc="calibrating", unit="run"):
        rec = simulate_recording(spec, seed=seed, duration_s=duration_s, sensors=False)
        dev = spec.devices[0]
        for r in calibration_errors(rec, dev):
            rows.append({"seed": seed, "device": dev, **r})
    return pd.DataFrame(rows)


def summary(df):
    """One row per method: RMS, max and median lever-arm error (mm), recordings within 2 mm, the
    95 % regions' coverage, the clock offsets' largest error (ms), within 2 ms, and coverage."""
    out = []
    for m in METHODS:
        d = df[df.method == m]
        ok = d[d.refused.isna()]
        e = ok.lever_arm_error_mm.to_numpy()
        off = ok.time_offset_error_ms.dropna().to_numpy()
        cover = ok.in_95.dropna()
        ocover = ok.offset_in_95.dropna()
        out.append({
            "method": m, "recordings": len(d), "refused": int(d.refused.notna().sum()),
            "lever_rms_mm": float(np.sqrt(np.mean(e ** 2))) if len(e) else np.nan,
            "lever_median_mm": float(np.median(e)) if len(e) else np.nan,
            "lever_max_mm": float(e.max()) if len(e) else np.nan,
            "within_2mm": f"{int(np.sum(e <= 2.0))}/{len(e)}",
            "region_95_holds_truth": f"{int(cover.sum())}/{len(cover)}" if len(cover) else "-",
            "offset_max_abs_ms": float(np.abs(off).max()) if len(off) else np.nan,
            "offset_within_2ms": f"{int(np.sum(np.abs(off) <= 2.0))}/{len(off)}" if len(off) else "-",
            "offset_interval_95_holds_truth": f"{int(ocover.sum())}/{len(ocover)}" if len(ocover) else "-",
            "floor_rms_sd_mm": float(np.sqrt(np.mean(d.floor_rms_sd_mm.to_numpy() ** 2))) if "floor_rms_sd_mm" in d
            and d.floor_rms_sd_mm.notna().any() else np.nan,
        })
    return pd.DataFrame(out)


def check(df, summ):
    """The ``--check`` failures (an empty list when everything holds)."""
    s = summ.set_index("method")
    gls = df[df.method == "generalised least squares"]
    fails = []
    if gls.refused.notna().any():
        fails.append(f"{int(gls.refused.notna().sum())} recordings refused: {gls.refused.dropna().tolist()[:2]}")
    if (gls.time_offset_error_ms.abs() > 2.0).any():
        fails.append(f"a clock offset off by {gls.time_offset_error_ms.abs().max():.2f} ms > 2 ms")
    g, w, f = (s.loc[m, "lever_rms_mm"] for m in ("generalised least squares", "ordinary least squares", "floor"))
    if not g <= 0.8 * w:
        fails.append(f"generalised least squares RMS {g:.2f} mm > 0.8 x ordinary least squares' {w:.2f} mm")
    if not g <= 1.3 * f:
        fails.append(f"generalised least squares RMS {g:.2f} mm > 1.3 x the floor's {f:.2f} mm")
    cover = gls.in_95.dropna().astype(bool)
    if cover.mean() < 0.85:
        fails.append(f"95 % regions hold the truth in {cover.mean():.0%} < 85 % of the recordings")
    return fails


def _markdown(df, summ, args, seconds):
    lines = [
        "# Calibration against the simulator's truth (realistic calibration recordings)",
        "",
        f"`python benchmarks/bench_calib_truth.py --seeds {args.seeds} --duration {args.duration:g}`; "
        f"{platform.processor() or platform.machine()}, Python {platform.python_version()}, {seconds:.0f} s.",
        "",
        "Errors against `truth.json`: lever arm (mm, length of the error vector), clock offset (ms); "
        "'95 % region/interval holds truth': the estimator's stated 95 % confidence region of the lever arm "
        "(interval of the offset). The floor: the best linear unbiased estimator given the true noise "
        "covariance and every other unknown (its 'lever_rms_mm' is its actual error on these recordings, "
        "'floor_rms_sd_mm' the RMS of its expected error).",
        "",
        "## Summary",
        "",
        markdown_table(summ.round(2)),
        "",
        "## Per recording",
        "",
    ]
    wide = df.pivot_table(index=["seed", "device"], columns="method", values="lever_arm_error_mm", sort=False)
    wide = wide[[m for m in METHODS if m in wide.columns]]
    gls = df[df.method == "generalised least squares"].set_index(["seed", "device"])
    wide["GLS region holds truth"] = gls.in_95
    wide["GLS offset error (ms)"] = gls.time_offset_error_ms
    wide["floor rms sd (mm)"] = df[df.method == "floor"].set_index(["seed", "device"]).floor_rms_sd_mm
    lines += ["Lever-arm error (mm) of each method:", "", markdown_table(wide.reset_index().round(2), max_rows=500), ""]
    return "\n".join(lines)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", default="0,1,2,3,4", help="comma-separated simulator seeds (default 0,1,2,3,4)")
    ap.add_argument("--duration", type=float, default=60.0, help="recording length, s (default 60)")
    ap.add_argument("--out", default=str(HERE / "results" / "bench_calib_truth.md"))
    ap.add_argument("--check", action="store_true", help="exit 1 unless the claims in the docstring hold")
    args = ap.parse_args(argv)
    seeds = [int(s) for s in args.seeds.split(",")]
    t0 = time.perf_counter()
    df = measure(seeds, args.duration)
    summ = summary(df)
    text = _markdown(df, summ, args, time.perf_counter() - t0)
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(text + "\n")
    print(summ.to_string(index=False))
    print(f"wrote {args.out}")
    if args.check:
        fails = check(df, summ)
        for f in fails:
            print(f"CHECK FAILED: {f}", file=sys.stderr)
        return 1 if fails else 0
    return 0


if __name__ == "__main__":
    sys.exit(main())
