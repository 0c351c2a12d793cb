"""Per-timestamp correlation of each device's RPE with camera-frame and IMU features (paper 5.4).

The authors' procedure (reference-testbed.md 3.5), made explicit:

1. per scenario, the sensor stream of the group whose RealSense rode with the device: MQ3 and
   XR2U use group S1's; AVP, HL2, ML2 and ORB3 use group S2's (:data:`SENSOR_GROUP`);
2. per-frame features from the ORB-SLAM3 log (``xr/ORB_log.csv``: Brightness, Contrast, Entropy,
   Laplacian, NumberKeyPoints, ACCx..AngVelz), IMU channels taken as absolute values;
3. the device's RPE (at each pair's end pose, reference clock) attached to every frame with
   ``merge_asof`` backward within 0.05 s, the leading NaN rows trimmed and short NaN runs
   (< 10 frames) filled;
4. each feature smoothed by a trailing 5-sample moving average, the RPE not;
5. Pearson r per device and scenario, then the plain mean over scenarios (the plotted value),
   and a pooled r over all scenarios.

xrlab adds block-bootstrap intervals that respect the autocorrelation, Benjamini-Hochberg /
Holm adjusted p-values, and the pooled r's interval (:mod:`xrlab.stats`).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from . import io as _io
from .errors import XrlabError
from .features import AUTHORS_FEATURES, AUTHORS_IMU_COLUMNS, merge_on_time

__all__ = ["SENSOR_GROUP", "FEATURES", "sensor_features", "merged_errors_and_features", "correlation_analysis",
           "sign_summary"]

#: which group's RealSense stream is correlated with each device's error (the authors' choice)
SENSOR_GROUP = {"MQ3": "S1", "XR2U": "S1", "AVP": "S2", "HL2": "S2", "ML2": "S2", "ORB3": "S2"}
FEATURES = tuple(AUTHORS_FEATURES)


def sensor_features(orb_log_path):
    """Per-frame features of one recording from its ORB log: ``t`` (s) and :data:`FEATURES`
    (IMU channels as absolute values, gravity not removed, as the authors did)."""
    log, _report = _io.read_orb_log(orb_log_path)
    table = log.table
    missing = [c for c in ("TimeStamp",) + FEATURES if c not in table.columns]
    if missing:
        raise XrlabError(f"{orb_log_path}: ORB log lacks columns {missing}")
    out = table[["TimeStamp", *FEATURES]].rename(columns={"TimeStamp": "t"}).astype(float)
    for c in AUTHORS_IMU_COLUMNS:
        out[c] = out[c].abs()
    return out.sort_values("t").reset_index(drop=True)


def merged_errors_and_features(result, root, *, way="authors", metric="RPE", tolerance=0.05, max_fill=10):
    """One row per sensor frame per device and scenario: the device's error and the features.

    Parameters
    ----------
    result : xrlab.study.StudyResult
        With per-pose errors kept for ``way`` (``keep_errors``).
    root : path
        The dataset (for the ORB logs).

    Returns
    -------
    merged : pandas.DataFrame
        ``device scenario group t <metric> <features>``.
    report : pandas.DataFrame
        Per device and scenario: frames, rows trimmed, values filled, rows left NaN.
    """
    recs = {(r.group, r.scenario_id): r for r in _io.discover(Path(root)) if r.kind == "scenario"}
    errs = result.errors[(result.errors["way"] == way) & (result.errors["metric"] == metric)]
    if errs.empty:
        raise XrlabError(f"no per-pose {metric} errors for way={way!r}; score with keep_errors=({way!r},)")
    feature_cache, frames, reports = {}, [], []
    for (device, recording, scenario), g in errs.groupby(["device", "recording", "scenario"], sort=True):
        group = SENSOR_GROUP.get(device)
        own = g["group"].iloc[0]
        if group is not None and own != group:
            continue  # the device appears in both groups (AVP, ORB3): use the group whose sensors count
        key = (own, scenario)  # io.dataset's scenario_id and study's scenario are both "R-FL-50"
        rec = recs.get(key)
        if rec is None or rec.orb_log is None:
            continue
        if key not in feature_cache:
            feature_cache[key] = sensor_features(rec.orb_log)
        feats = feature_cache[key]
        e = g[["t", "value_m"]].rename(columns={"value_m": metric}).sort_values("t")
        e = e.groupby("t", as_index=False)[metric].mean()  # several pairs may end on one pose
        m, rep = merge_on_time(e, feats, on="t", direction="backward", tolerance=tolerance,
                               nan_policy="fill_short", max_fill=max_fill, columns=[metric])
        m = m.dropna(subset=[metric])
        frames.append(m.assign(device=device, scenario=scenario, group=own))
        reports.append({"device": device, "scenario": scenario, "frames": len(feats), "rows": len(m),
                        **{k: v for k, v in vars(rep).items() if isinstance(v, (int, float))}})
    if not frames:
        raise XrlabError(f"{root}: no scenario with both {metric} errors and an ORB log")
    cols = ["device", "scenario", "group", "t", metric, *FEATURES]
    return pd.concat(frames, ignore_index=True)[cols], pd.DataFrame(reports)


def correlation_analysis(result, root, *, way="authors", metric="RPE", smooth_window=5, n_boot=500, seed=0):
    """The paper's correlation analysis with honest uncertainty.

    Returns
    -------
    dict
        ``per_scenario`` (r and interval per device x scenario x feature), ``authors_average``
        (plain mean of the per-scenario r per device x feature, the plotted value, with a
        bootstrap interval over scenarios), ``pooled`` (one r per device x feature over all
        scenarios, block bootstrap inside scenarios, adjusted p-values), ``merge_report``.
    """
    from .stats import average_authors_way, correlation_table, pooled

    merged, report = merged_errors_and_features(result, root, way=way, metric=metric)
    per = correlation_table(merged, metric, list(FEATURES), by=("device", "scenario"), smooth_window=smooth_window,
                            n_boot=n_boot, seed=seed)
    avg = average_authors_way(per, n_boot=n_boot, seed=seed)
    from .features import smooth_trailing

    smoothed = smooth_trailing(merged, window=smooth_window, columns=list(FEATURES), by=["device", "scenario"])
    pool = pooled(smoothed, metric, list(FEATURES), by=("device",), group_col="scenario", n_boot=n_boot, seed=seed)
    return {"per_scenario": per, "authors_average": avg, "pooled": pool, "merge_report": report,
            "merged": merged}


def sign_summary(analysis, *, value="r_mean"):
    """For each feature, how many devices show the paper's sign (negative for image features,
    positive for |Acc-Right|, |Acc-Front| and angular velocities, negative for |Acc-Up|)."""
    from . import paper

    signs = paper.correlation_signs().set_index("feature")["paper_sign"]
    avg = analysis["authors_average"]
    rows = []
    for feat, g in avg.groupby("feature"):
        expected = np.sign(signs.get(feat, np.nan))
        v = g[value].to_numpy()
        rows.append({"feature": feat, "paper_sign": expected, "devices": len(v),
                     "devices_with_paper_sign": int(np.sum(np.sign(v) == expected)) if np.isfinite(expected) else np.nan})
    return pd.DataFrame(rows)
