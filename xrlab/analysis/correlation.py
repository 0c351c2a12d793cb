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
Holm adjusted p-values, and the pooled r's interval (:mod:`xrlab.analysis.stats`).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from xrlab import io as _io
from xrlab.errors import XrlabError
from xrlab.analysis import paper
from xrlab.analysis.features import (
    AUTHORS_FEATURES,
    AUTHORS_IMAGE_FEATURES,
    AUTHORS_IMU_COLUMNS,
    merge_on_time,
)
from xrlab.analysis.features.merge import smooth_trailing
from xrlab.analysis.stats import pearson_r  # NaN for a constant series, no warning
from xrlab.analysis.stats import average_authors_way, correlation_table, pooled

__all__ = ["SENSOR_GROUP", "FEATURES", "IMAGE_FEATURES", "sensor_features", "merged_errors_and_features",
           "correlation_analysis", "sign_summary", "feature_rotation_coupling"]

#: which group's RealSense stream is correlated with each device's error (the authors' choice)
SENSOR_GROUP = {"MQ3": "S1", "XR2U": "S1", "AVP": "S2", "HL2": "S2", "ML2": "S2", "ORB3": "S2"}
FEATURES = tuple(AUTHORS_FEATURES)
#: the per-frame image and SLAM features (the rest are IMU channels)
IMAGE_FEATURES = AUTHORS_IMAGE_FEATURES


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
    result : xrlab.analysis.study.StudyResult
        With per-pose errors kept for ``way`` (``keep_errors``).
    root : path
        The dataset (for the ORB logs).

    Returns
    -------
    merged : pandas.DataFrame
        ``device scenario group recording t <metric> <features>`` (rows the NaN policy left NaN
        are kept and counted in the report; the correlations omit them).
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
        e = g[["t", "value_m"]].rename(columns={"value_m": metric}).sort_values("t", kind="stable")
        # several pairs may end on one pose: the last one wins, as in the authors' save_error_csv
        e = e.drop_duplicates("t", keep="last")
        m, rep = merge_on_time(e, feats, on="t", direction="backward", tolerance=tolerance,
                               nan_policy="fill_short", max_fill=max_fill, columns=[metric])
        frames.append(m.assign(device=device, scenario=scenario, group=own, recording=recording))
        reports.append({"device": device, "scenario": scenario, "recording": recording, "frames": len(feats),
                        **rep.as_dict()})
    if not frames:
        raise XrlabError(f"{root}: no scenario with both {metric} errors and an ORB log")
    cols = ["device", "scenario", "group", "recording", "t", metric, *FEATURES]
    return pd.concat(frames, ignore_index=True)[cols], pd.DataFrame(reports)


def correlation_analysis(result, root, *, way="authors", metric="RPE", smooth_window=5, n_boot=500, seed=0,
                         tolerance=0.05):
    """The paper's correlation analysis with honest uncertainty.

    Returns
    -------
    dict
        ``per_scenario`` (r and interval per device x scenario x feature), ``authors_average``
        (plain mean of the per-scenario r per device x feature, the plotted value, with a
        bootstrap interval over scenarios), ``pooled`` (one r per device x feature over all
        scenarios, block bootstrap inside scenarios, adjusted p-values), ``merge_report``.
    """
    merged, report = merged_errors_and_features(result, root, way=way, metric=metric, tolerance=tolerance)
    per = correlation_table(merged, metric, list(FEATURES), by=("device", "scenario"), smooth_window=smooth_window,
                            n_boot=n_boot, seed=seed)
    avg = average_authors_way(per, n_boot=n_boot, seed=seed)
    pool = pooled(merged, metric, list(FEATURES), by=("device",), group_col="scenario", smooth_window=smooth_window,
                  n_boot=n_boot, seed=seed)
    return {"per_scenario": per, "authors_average": avg, "pooled": pool, "merge_report": report,
            "merged": merged}


def sign_summary(analysis, *, value="r_mean"):
    """Per feature: the paper's sign, how many devices show it (in ``value`` of the authors'
    average: ``r_mean`` or ``r_nanmean``), and the share of per-scenario r whose interval excludes 0.

    The paper's signs: negative for the image features and the keypoint count and for |Acc-Up|,
    positive for |Acc-Right|, |Acc-Front| and the angular velocities.
    """
    w = analysis["authors_average"].pivot(index="feature", columns="device", values=value)
    per = analysis["per_scenario"]
    share = ((per["ci_low"] > 0) | (per["ci_high"] < 0)).groupby(per["feature"]).mean()
    rows = []
    for _, s in paper.correlation_signs().iterrows():
        r = w.loc[s["feature"]] if s["feature"] in w.index else pd.Series(dtype=float)
        rows.append({"feature": s["feature"], "label": s["label"], "paper_sign": s["paper_sign"],
                     "devices_with_paper_sign": int((np.sign(r) == s["paper_sign"]).sum()),
                     "devices": int(r.notna().sum()),
                     "share_of_scenario_r_with_ci_excluding_0": share.get(s["feature"], np.nan)})
    return pd.DataFrame(rows)


def feature_rotation_coupling(merged, features=IMAGE_FEATURES, *, smooth_window=5):
    """How each image feature moves with the head's rotation rate, per recording.

    Pearson r, per sensor stream (group and scenario), between each feature and the angular
    speed ``|omega| = sqrt(AngVelx^2 + AngVely^2 + AngVelz^2)`` (rad/s, from the logged gyro
    channels), both smoothed as in :func:`correlation_analysis`. Each frame counts once (the
    ``merged`` table repeats a stream's frames for every device that uses it). A feature that
    rises with the rotation rate inherits a *positive* correlation with an error that grows with
    it, whatever its own effect on tracking: this is the confound to read the figure against.

    Returns ``group scenario motion environment <features>`` (motion, environment from the
    scenario id ``"R-FL-50"``).
    """
    frames = merged.drop_duplicates(["group", "scenario", "t"])
    rows = []
    for (group, scenario), g in frames.groupby(["group", "scenario"], sort=True):
        g = g.sort_values("t")
        speed = np.sqrt(g["AngVelx"] ** 2 + g["AngVely"] ** 2 + g["AngVelz"] ** 2).rename("speed")
        sm = smooth_trailing(pd.concat([speed, g[list(features)].astype(float)], axis=1), smooth_window)
        w = sm["speed"]
        row = {"group": group, "scenario": scenario, "motion": scenario.split("-")[0],
               "environment": scenario.split("-")[1] if "-" in scenario else ""}
        for f in features:
            x = sm[f]
            ok = np.isfinite(x) & np.isfinite(w)
            row[f] = pearson_r(x[ok].to_numpy(), w[ok].to_numpy()) if ok.sum() > 2 else np.nan
        rows.append(row)
    return pd.DataFrame(rows)
