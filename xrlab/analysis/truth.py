"""What xrlab estimates, held against the simulator's truth (``truth.json`` beside every simulated
recording).

- :func:`offsets_against_truth`: the clock offset of every device of every scenario and
  calibration recording, as the sound way of scoring estimates it
  (:func:`xrlab.analysis.study.sound_offset`) and, for ``Calib_<Device>`` recordings, as the
  dataset's calibration found it, against the true offset; :func:`offset_summary` per device.
- :func:`calibration_against_truth`: the dataset's calibration (every ``Calib_<Device>``
  recording) against the true extrinsic, with what the calibration states about its uncertainty.
- :func:`overall_against_truth`: the overall tables scored with the estimated calibration and
  offsets beside the ones scored with the truth (:func:`xrlab.analysis.study.score_dataset`'s
  ``truth=True``), and :func:`describe_overall_against_truth`, the sentences that say what it shows.

Conventions of the offsets (sign, latency, the sync residual, the true offset):
:mod:`xrlab.core.conventions`. Units: offsets in ms in the tables (seconds in ``truth.json``),
lever arms in mm, angles in degrees, scores in cm.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd

from xrlab import io as _io
from xrlab.analysis import study as _study
from xrlab.analysis.extrinsics import ensure_calibration
from xrlab.analysis.jobs import map_jobs
from xrlab.core import checks
from xrlab.core.rotations import rotation_angle
from xrlab.errors import ArgumentError, XrlabError

__all__ = [
    "OFFSET_TOLERANCE_MS",
    "NOT_ESTIMATED",
    "offsets_against_truth",
    "offset_summary",
    "calibration_against_truth",
    "overall_against_truth",
    "describe_overall_against_truth",
]

#: the clock-offset error the issue asks every estimate to stay within, ms
OFFSET_TOLERANCE_MS = 2.0
#: two-sided 95 % normal quantile: a data-driven offset's interval is ``offset +- Z95 sigma``
_Z95 = 1.959963984540054
#: the ``estimator`` labels of :func:`offsets_against_truth`: the sound way's data-driven offset, the
#: dataset calibration's, and ORB3's (none: every way matches its end-aligned stamps as they are)
_SOUND, _CALIBRATION, NOT_ESTIMATED = "sound", "calibration", "none (end-aligned stamps)"
_KINDS = ("scenario", "case_study", "calibration")


def _truth_doc(rec):
    """The parsed ``truth.json`` of a recording, or a string saying why there is none."""
    if rec.truth is None:
        return "no truth.json in the recording (not simulated)"
    try:
        doc = json.loads(Path(rec.truth).read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        return f"{rec.truth}: unreadable truth file ({type(exc).__name__}: {exc})"
    if not isinstance(doc, dict) or not isinstance(doc.get("devices"), dict):
        return f"{rec.truth}: no \"devices\" object: not a truth.json as xrlab.sim writes it"
    return doc


def _base_row(rec, dev):
    meta = _study.recording_meta(rec)
    return {"recording": rec.name, "kind": rec.kind, "group": rec.group, "motion": meta["motion"],
            "environment": meta["environment"], "pace_bpm": rec.pace_bpm, "scenario": meta["scenario"],
            "device": dev}


def _estimate_row(base, estimator, true_s, offset_s=np.nan, sigma_s=np.nan, interval_s=None, refused="",
                  extra=None):
    """One row: the estimate (s) against the truth (s), in ms, with its 95 % interval."""
    err = 1e3 * (offset_s - true_s)
    if interval_s is None:
        interval_s = (offset_s - _Z95 * sigma_s, offset_s + _Z95 * sigma_s)
    lo, hi = (1e3 * float(v) if v is not None else np.nan for v in interval_s)
    has_interval = np.isfinite(lo) and np.isfinite(hi)
    return {**base, "estimator": estimator, "offset_ms": 1e3 * offset_s, "true_offset_ms": 1e3 * true_s,
            "error_ms": err, "uncertainty_ms": 1e3 * sigma_s, "ci_low_ms": lo, "ci_high_ms": hi,
            "covered": (bool(lo <= 1e3 * true_s <= hi) if has_interval else pd.NA),
            "within_tolerance": (bool(abs(err) <= OFFSET_TOLERANCE_MS) if np.isfinite(err) else pd.NA),
            "refused": refused, **(extra or {})}


def _offset_job(rec, extrinsics, n_boot):
    """The rows of one recording (module level: picklable)."""
    doc = _truth_doc(rec)
    rows, refused = [], []
    if isinstance(doc, str):
        return rows, [{"recording": rec.name, "device": None, "reason": doc}]
    devices = sorted(rec.device_files) if rec.kind != "calibration" else [rec.device]
    for dev in devices:
        base = _base_row(rec, dev)
        if dev == "ORB3":
            rs = doc.get("realsense") or {}
            if "orb_time_offset_s" in rs:  # the sound way matches ORB3's end-aligned stamps as they are
                rows.append(_estimate_row(base, NOT_ESTIMATED, float(rs["orb_time_offset_s"]), 0.0,
                                          refused="", extra={"latency_ms": np.nan, "sync_residual_ms": np.nan}))
            continue
        truth = doc["devices"].get(dev)
        if not isinstance(truth, dict) or "time_offset_s" not in truth:
            refused.append({"recording": rec.name, "device": dev, "reason": f"{rec.truth}: no time_offset_s for {dev}"})
            continue
        true_s = float(truth["time_offset_s"])
        extra = {"latency_ms": 1e3 * float(truth.get("latency_s", np.nan)),
                 "sync_residual_ms": 1e3 * float(truth.get("sync_residual_mean_s", np.nan))}
        if dev in rec.duplicates or dev not in rec.gt_files or dev not in rec.device_files:
            why = rec.duplicate_reason(dev) or f"{rec.name}: {dev} lacks its log or its ground truth"
            rows.append(_estimate_row(base, _SOUND, true_s, refused=why, extra=extra))
            continue
        try:
            raw = _study.read_device(rec, dev)
            pair = _study.without_dropouts(raw)[0] if _study.SOUND.clean_reference else raw
            ref, est = _study.prepare_pair(pair, dev, extrinsics, _study.SOUND, where=rec.path)
            off = _study.sound_offset(ref, est, n_boot=n_boot)
            rows.append(_estimate_row(base, _SOUND, true_s, off.offset_s, off.uncertainty_s, extra=extra))
        except XrlabError as exc:  # the sound way then matches with 0 (its log says so)
            rows.append(_estimate_row(base, _SOUND, true_s, refused=str(exc), extra=extra))
        if rec.kind == "calibration":
            rows.append(_calibration_row(base, extrinsics.get(dev), true_s, extra))
    return rows, refused


def _calibration_row(base, entry, true_s, extra):
    """The dataset calibration's offset of its own ``Calib_<Device>`` recording against the truth."""
    info = entry.info if entry is not None else {}
    if "recording_time_offset_s" not in info:
        why = ("no calibration for the device" if entry is None else
               "the dataset's calibration has no per-recording clock offset (its own calibration.json)")
        return _estimate_row(base, _CALIBRATION, true_s, refused=why, extra=extra)
    sigma = info.get("recording_time_offset_std_s")
    return _estimate_row(base, _CALIBRATION, true_s, float(info["recording_time_offset_s"]),
                         np.nan if sigma is None else float(sigma),
                         interval_s=info.get("recording_time_offset_interval_95_s"), extra=extra)


def offsets_against_truth(root, *, kinds=("scenario", "calibration"), n_boot=200, executor=None, progress=True,
                          work=None):
    """Every device's clock offset in every recording, estimated, against the simulator's truth.

    Parameters
    ----------
    root : path
        A simulated dataset (``truth.json`` in its recordings: ``xrlab simulate --out DIR``).
    kinds : sequence of str
        Recording kinds to compare (``"scenario"``, ``"case_study"``, ``"calibration"``).
    n_boot : int
        Block-bootstrap resamples of the data-driven estimate's uncertainty (the estimate itself is
        the sound way's whatever ``n_boot``: :func:`xrlab.analysis.study.sound_offset`).
    executor, progress
        :func:`xrlab.analysis.jobs.map_jobs`' (one job per recording, and the calibration's).
    work : path, optional
        Cache folder of the dataset's calibration (:func:`xrlab.analysis.extrinsics.ensure_calibration`).

    Returns
    -------
    pandas.DataFrame
        One row per recording x device x estimator: ``recording kind group motion environment
        pace_bpm scenario device estimator`` (``"sound"``: the data-driven offset the sound way
        matches with, estimated on the pair it scores; ``"calibration"``: the offset the dataset's
        calibration found on its own ``Calib_<Device>`` recording; ``"none (end-aligned stamps)"``:
        ORB3, whose end-aligned stamps every way matches as they are, so its offset is 0),
        ``offset_ms true_offset_ms error_ms`` (estimate - truth), ``uncertainty_ms`` (the stated
        standard deviation), ``ci_low_ms ci_high_ms`` (its 95 % interval: ``+- 1.96 sigma`` for the
        data-driven offset, the calibration's own Student-t interval), ``covered`` (the truth in
        it; NA without an interval), ``within_tolerance`` (``|error| <=``
        :data:`OFFSET_TOLERANCE_MS`), ``refused`` (why there is no estimate, ``""`` when there is
        one) and the truth's ``latency_ms``, ``sync_residual_ms``.
        ``attrs["not_compared"]`` lists the recordings (and devices) without a truth to compare
        with, as ``{"recording", "device", "reason"}``.

    Raises
    ------
    XrlabError
        No recording of ``kinds`` has a ``truth.json`` (not a simulated dataset), or the root is
        not a dataset.
    """
    root = Path(checks.path(root, "root"))
    if isinstance(kinds, str) or not kinds:
        raise ArgumentError("kinds", f"must be a non-empty sequence of {_KINDS}; got {kinds!r}")
    for k in kinds:
        checks.choice(k, "kinds", _KINDS)
    checks.integer(n_boot, "n_boot", low=0)
    recs = [r for r in _io.discover(root) if r.kind in kinds]
    if not any(r.truth is not None for r in recs):
        raise XrlabError(f"{root}: no {'/'.join(kinds)} recording with a truth.json ({len(recs)} found): the "
                         "offsets can be held to a truth only on a dataset the simulator wrote "
                         "(xrlab simulate --out DIR)")
    extrinsics, _ = ensure_calibration(root, executor=executor, progress=progress, work=work)
    results = map_jobs(_offset_job, [(r, extrinsics, n_boot) for r in recs], executor=executor,
                       progress=progress, desc="offsets")
    rows = [row for rs, _ in results for row in rs]
    out = pd.DataFrame(rows)
    out.attrs["not_compared"] = [e for _, ns in results for e in ns]
    return out


def offset_summary(offsets):
    """Per device and estimator, how close :func:`offsets_against_truth`'s estimates came.

    Returns
    -------
    pandas.DataFrame
        ``device estimator n`` (estimates), ``max_abs_error_ms``, ``p95_abs_error_ms`` (95th
        percentile of ``|error|``), ``share_within_tolerance`` (``|error| <=``
        :data:`OFFSET_TOLERANCE_MS`), ``coverage_95`` (share of the estimates with an interval
        whose 95 % interval holds the truth; NaN without intervals), ``median_uncertainty_ms``,
        ``n_refused`` and ``refused`` (``"recording: reason"``, ``"; "``-joined).
    """
    rows = []
    for (dev, est), g in offsets.groupby(["device", "estimator"], sort=False):
        ok = g[g["refused"] == ""]
        err = ok["error_ms"].abs().to_numpy(float)
        cov = ok["covered"].dropna().astype(bool)
        rows.append({"device": dev, "estimator": est, "n": int(len(ok)),
                     "max_abs_error_ms": float(err.max()) if len(err) else np.nan,
                     "p95_abs_error_ms": float(np.percentile(err, 95)) if len(err) else np.nan,
                     "share_within_tolerance": float(np.mean(err <= OFFSET_TOLERANCE_MS)) if len(err) else np.nan,
                     "coverage_95": float(cov.mean()) if len(cov) else np.nan,
                     "median_uncertainty_ms": float(ok["uncertainty_ms"].median()) if len(ok) else np.nan,
                     "n_refused": int((g["refused"] != "").sum()),
                     "refused": "; ".join(f"{r.recording}: {r.refused}" for r in g.itertuples() if r.refused)})
    order = {d: i for i, d in enumerate(("AVP", "MQ3", "HL2", "ML2", "XR2U", "ORB3"))}
    out = pd.DataFrame(rows)
    if out.empty:
        return out
    return out.sort_values(["estimator", "device"], key=lambda s: s.map(order) if s.name == "device" else s,
                           kind="stable").reset_index(drop=True)


def calibration_against_truth(root, *, executor=None, progress=True, work=None):
    """The dataset's calibration of every ``Calib_<Device>`` recording against its truth.

    Parameters
    ----------
    root : path
        A simulated dataset; the calibration is :func:`xrlab.analysis.extrinsics.ensure_calibration`'s.
    executor, progress, work
        As for :func:`xrlab.analysis.extrinsics.ensure_calibration`.

    Returns
    -------
    pandas.DataFrame
        One row per calibrated device with a truth: ``device recording``; the lever arm's error
        ``lever_arm_error_mm`` (full 6-DoF, against ``T_marker_device_rh_axes``), its stated
        standard errors ``lever_arm_std_mm`` (3), ``lever_arm_dof`` (Satterthwaite; None when
        infinite) and ``lever_arm_in_region_95`` (the truth inside the calibration's 95 %
        confidence region, ``d^T C^-1 d <= threshold`` with its ``lever_arm_region_95``; NA when
        the entry states no covariance); ``mahalanobis2`` (``d^T C^-1 d``) and
        ``region_threshold``; ``translation_only_error_mm`` and ``grid_error_mm`` (the authors'
        model by least squares and by their grid); ``rotation_error_deg``; the recording's clock
        offset ``offset_error_ms``, ``offset_std_ms`` and ``offset_covered_95``; ``residual_rmse_mm``.

    Raises
    ------
    XrlabError
        No ``Calib_<Device>`` recording with a ``truth.json``.
    """
    root = Path(checks.path(root, "root"))
    extrinsics, _ = ensure_calibration(root, executor=executor, progress=progress, work=work)
    rows = []
    for rec in _io.discover(root):
        if rec.kind != "calibration" or rec.device not in extrinsics:
            continue
        doc = _truth_doc(rec)
        if isinstance(doc, str) or rec.device not in doc["devices"]:
            continue
        rows.append(_calibration_truth_row(rec, extrinsics[rec.device], doc["devices"][rec.device]))
    if not rows:
        raise XrlabError(f"{root}: no calibrated Calib_<Device> recording with a truth.json: the calibration can "
                         "be held to a truth only on a dataset the simulator wrote (xrlab simulate --out DIR)")
    return pd.DataFrame(rows)


def _calibration_truth_row(rec, entry, truth):
    """One device's calibration entry against its ``truth.json`` device entry (mm, deg, ms)."""
    T = np.asarray(truth["T_marker_device_rh_axes"], dtype=float)
    info = entry.info
    d = entry.lever_arm_m - T[:3, 3]
    C = info.get("lever_arm_covariance_m2")
    region = info.get("lever_arm_region_95") or {}
    m2 = float(d @ np.linalg.solve(np.asarray(C, float), d)) if C is not None else np.nan
    threshold = region.get("threshold")
    if C is None:
        inside = pd.NA
    else:  # a threshold written as null is an infinite one (too few degrees of freedom to bound it)
        inside = bool(threshold is None or m2 <= float(threshold))
    grid = entry.lever_arm_grid_m
    std = info.get("lever_arm_std_m")
    off = info.get("recording_time_offset_s")
    true_off = float(truth["time_offset_s"])
    ci = info.get("recording_time_offset_interval_95_s")
    sd = info.get("recording_time_offset_std_s")
    return {
        "device": rec.device, "recording": rec.name,
        "lever_arm_error_mm": 1e3 * float(np.linalg.norm(d)),
        "lever_arm_std_mm": None if std is None else [1e3 * float(v) for v in std],
        "lever_arm_dof": info.get("lever_arm_dof"),
        "lever_arm_in_region_95": inside, "mahalanobis2": m2,
        "region_threshold": np.nan if threshold is None else float(threshold),
        "translation_only_error_mm": 1e3 * float(np.linalg.norm(entry.lever_arm_translation_only_m - T[:3, 3])),
        "grid_error_mm": np.nan if grid is None else 1e3 * float(np.linalg.norm(grid - T[:3, 3])),
        "rotation_error_deg": float(np.degrees(rotation_angle(entry.extrinsic[:3, :3].T @ T[:3, :3]))),
        "offset_error_ms": np.nan if off is None else 1e3 * (float(off) - true_off),
        "offset_std_ms": np.nan if sd is None else 1e3 * float(sd),
        "offset_covered_95": pd.NA if ci is None else bool(ci[0] <= true_off <= ci[1]),
        "residual_rmse_mm": 1e3 * float(info.get("residual_rmse_m", np.nan)),
    }


def overall_against_truth(estimated, truth, *, true_extrinsics=None, true_offsets=None, ways=_study.DEFAULT_WAYS,
                          statistic="mean"):
    """The overall tables (mean per device, RPE and APE) scored two ways side by side: with the
    estimated calibration and clock offsets, and with the truth.

    Parameters
    ----------
    estimated, truth : pandas.DataFrame
        Scores frames of one dataset: :func:`xrlab.analysis.study.load_or_score` (or
        ``score_dataset``) with ``truth=False`` and with ``truth=True``.
    true_extrinsics, true_offsets : pandas.DataFrame, optional
        The same with ``truth="extrinsics"`` (the clocks as estimated) and ``truth="offsets"``
        (the calibration as estimated): each gives the share of one of the two.
    ways : sequence of str
        The ways to compare (each must be in every frame).
    statistic : str

    Returns
    -------
    pandas.DataFrame
        ``way device metric estimated_cm truth_cm change_pct`` (``100 (estimated / truth - 1)``:
        how much the estimated calibration and offsets move the number from what the truth gives)
        and, when given, ``calibration_pct`` (``100 (true_offsets / truth - 1)``: the estimated
        calibration alone) and ``clock_pct`` (``100 (true_extrinsics / truth - 1)``: the estimated
        clocks alone), in the ways' order, then metric (RPE, APE) and the paper's device order.
    """
    if isinstance(ways, str) or not ways:
        raise ArgumentError("ways", f"must be a non-empty sequence of way names; got {ways!r}")
    frames = {"estimated_cm": estimated, "truth_cm": truth, "_offsets_cm": true_offsets,
              "_extrinsics_cm": true_extrinsics}
    parts = []
    for w in ways:
        m = None
        for col, scores in frames.items():
            if scores is None:
                continue
            t = _study.overall_table(scores, way=w, statistic=statistic)[["device", "metric", "value_cm"]]
            t = t.rename(columns={"value_cm": col})
            m = t if m is None else m.merge(t, on=["device", "metric"], how="outer")
        parts.append(m.assign(way=w))
    out = pd.concat(parts, ignore_index=True)
    out["change_pct"] = 100.0 * (out["estimated_cm"] / out["truth_cm"] - 1.0)
    extra = []
    for col, name in (("_offsets_cm", "calibration_pct"), ("_extrinsics_cm", "clock_pct")):
        if col in out:
            out[name] = 100.0 * (out[col] / out["truth_cm"] - 1.0)
            extra.append(name)
    order = {d: i for i, d in enumerate(("AVP", "MQ3", "HL2", "ML2", "XR2U", "ORB3"))}
    out["_w"] = out["way"].map({w: i for i, w in enumerate(ways)})
    out["_m"] = out["metric"].map({"RPE": 0, "APE": 1})
    out["_d"] = out["device"].map(order)
    out = out.sort_values(["_w", "_m", "_d"]).drop(columns=["_w", "_m", "_d"]).reset_index(drop=True)
    cols = ["way", "device", "metric", "estimated_cm", "truth_cm", "change_pct", *extra]
    return out[cols].assign(statistic=statistic)


def describe_overall_against_truth(table, *, threshold_pct=1.0):
    """Sentences (markdown) that say what :func:`overall_against_truth`'s table shows, from its numbers.

    Per way: the largest change and where, how many of the device x metric values move by more
    than ``threshold_pct`` %, how many the estimated calibration and offsets raise and lower (by
    more than 0.1 %) and, when the table has ``calibration_pct`` and ``clock_pct``, which of the two
    moves them more.
    """
    lines = []
    for way, g in table.groupby("way", sort=False):
        g = g.dropna(subset=["change_pct"])
        if g.empty:
            lines.append(f"- **{way}**: no value scored both ways.")
            continue
        big = g.iloc[int(np.argmax(g["change_pct"].abs().to_numpy()))]
        n_big = int((g["change_pct"].abs() > threshold_pct).sum())
        n_up, n_down = int((g["change_pct"] > 0.1).sum()), int((g["change_pct"] < -0.1).sum())
        text = (f"- **{way}**: the estimated calibration and offsets change the overall values by "
                f"{_pct(g['change_pct'].min())} to {_pct(g['change_pct'].max())} against the truth; "
                f"{n_big} of {len(g)} device × metric values move by more than {threshold_pct:g} %, the most "
                f"{big['device']} {big['metric']} ({big['estimated_cm']:.2f} cm estimated, {big['truth_cm']:.2f} cm "
                f"with the truth, {_pct(big['change_pct'])}); by more than 0.1 %, {n_up} are larger with the estimates "
                f"and {n_down} smaller.")
        if {"calibration_pct", "clock_pct"} <= set(g.columns):
            cal, clk = g["calibration_pct"].abs(), g["clock_pct"].abs()
            who = ("the calibration" if cal.mean() > clk.mean() else "the clock offsets")
            c, k = g.loc[cal.idxmax()], g.loc[clk.idxmax()]
            text += (f" Alone, the estimated calibration moves them by up to {cal.max():.1f} % ({c['device']} "
                     f"{c['metric']}), the estimated clocks by up to {clk.max():.1f} % ({k['device']} {k['metric']}): "
                     f"{who} matter more here (mean |change| {cal.mean():.2f} % against {clk.mean():.2f} %).")
        lines.append(text)
    return "\n".join(lines)


def _pct(v):
    """A signed percentage to one decimal, without a negative zero."""
    r = round(float(v), 1)
    return f"{r + 0.0:+.1f} %"
