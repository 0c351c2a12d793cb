"""The Apple Vision Pro as ground truth (paper section 6): score a target device against motion
capture and against a ground truth derived from the AVP's own tracking, and measure how well
the two agree.

The case-study rig holds the target (XR2U) rigidly on the AVP, both with markers
(``AVPGT_<Motion>_Featurerich_50/data0/``). The AVP-derived truth of the target is
``T_avpworld,target(t) = T_avpworld,avp(t) @ T_avp,target``, where the fixed AVP-to-target
transform ``T_avp,target`` comes from a calibration on the rig:

``method="mocap"`` (default)
    from the two marker bodies and the dataset's extrinsics:
    ``T_avp,target = X_avp^-1 (T_W,M_avp^-1 T_W,M_target) X_target``, averaged over the
    calibration recordings' time (the rig is rigid, so the mean is the estimate; its spread is
    reported);
``method="devices"``
    from the two device trajectories alone (:func:`xrlab.core.calib.calibrate_devices`, no motion
    capture: what a lab without one would do), on the case-study recording named by
    ``calibration_recording`` (default the rotate one);
``method="authors"``
    the authors' fixed, translation-only offset (``get_traj_from_avpgt``:
    :data:`xrlab.analysis.paper.AUTHORS_AVP_TO_XR2U_M`, metres in the AVP's right-handed device
    axes; rotation identity), as their analysis applied it.

The paper reports R^2 = 0.830 (RPE) and 0.387 (APE) without saying at which granularity; we
compute per timestamp, per 1-second window and per trajectory, both R^2 definitions of
:mod:`xrlab.analysis.stats` (regression line; identity line), and a 95 % interval of the regression R^2
(the square of :func:`xrlab.analysis.stats.correlate`'s block-bootstrap interval of r, blocks within each
recording; per trajectory, with four independent points, its Fisher interval). No granularity
is singled out: every one is reported.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from xrlab import io as _io
from xrlab.analysis import paper as _paper
from xrlab.errors import XrlabError
from xrlab.analysis.extrinsics import ensure_calibration
from xrlab.analysis.paper import AUTHORS_AVP_TO_XR2U_M
from xrlab.analysis.stats import bland_altman, correlate, fisher_ci, r2_identity
from xrlab.analysis.study import AUTHORS, WAYS, prepare_pair, read_device, score_trajectory
from xrlab.core.associate import associate
from xrlab.core.calib import calibrate_devices
from xrlab.core.rotations import invert_poses, nearest_rotation, rotation_angle

__all__ = ["rig_transform_from_mocap", "avp_derived_truth", "case_study_errors", "agreement_table", "run_case_study",
           "MAPPINGS", "r2_interval", "per_motion_means"]

#: the two AVP -> target mappings the case-study notebook compares: the mocap rig transform and
#: the authors' fixed translation
MAPPINGS = ("mocap", "authors")


def _mean_pose(T):
    """Chordal mean of ``(N, 4, 4)`` rigid poses: mean translation, SVD-projected mean rotation."""
    out = np.eye(4)
    out[:3, :3] = nearest_rotation(T[:, :3, :3].mean(axis=0))
    out[:3, 3] = T[:, :3, 3].mean(axis=0)
    return out


def rig_transform_from_mocap(gt_avp, gt_target, X_avp, X_target, *, max_diff=0.005):
    """The target device's pose in the AVP device frame, from both marker bodies.

    Parameters
    ----------
    gt_avp, gt_target : Trajectory
        Vicon poses of the two marker bodies (same clock).
    X_avp, X_target : ndarray (4, 4)
        Marker-to-device extrinsics (``T_marker,device``) of the AVP and of the target.

    Returns
    -------
    T : ndarray (4, 4)
        ``T_avp,target``.
    spread : dict
        ``translation_std_m`` (3) and ``rotation_std_deg`` over the samples used.
    """
    a, b = associate(gt_avp, gt_target, max_diff=max_diff)
    rel = invert_poses(a.poses()) @ b.poses()              # T_Mavp,Mtarget per sample
    T_all = invert_poses(X_avp)[None] @ rel @ X_target[None]
    T = _mean_pose(T_all)
    dev = invert_poses(T)[None] @ T_all
    spread = {"translation_std_m": T_all[:, :3, 3].std(axis=0).tolist(),
              "rotation_std_deg": float(np.degrees(np.sqrt(np.mean(rotation_angle(dev[:, :3, :3]) ** 2)))),
              "n": int(len(T_all))}
    return T, spread


def avp_derived_truth(avp_est, T_avp_target, *, name="AVP-derived"):
    """The target's ground truth from the AVP's own trajectory: ``T_avp(t) @ T_avp,target``."""
    return avp_est.transform(T_avp_target, right=True).replace(name=name)


def _load_case(rec, extrinsics, target, settings):
    """The raw marker poses of AVP and target (for the rig transform) and, for ``settings``, the
    target's device-centred ground truth and the two device trajectories: the files and the
    way's extrinsic (and the calibration's ``time_offset_s``) exactly as :mod:`xrlab.analysis.study` uses them."""
    for dev in ("AVP", target):
        if dev not in rec.device_files or dev not in rec.gt_files:
            raise XrlabError(f"{rec.path}: the case study needs xr/ and gt/ files of AVP and {target}")
    raw_avp, raw_t = read_device(rec, "AVP"), read_device(rec, target)
    _ref_avp, avp = prepare_pair(raw_avp, "AVP", extrinsics, settings, where=rec.path)
    truth_mocap, tgt = prepare_pair(raw_t, target, extrinsics, settings, where=rec.path)
    return raw_avp[0], raw_t[0], avp, tgt, truth_mocap


def case_study_errors(root, *, target="XR2U", settings=AUTHORS, method="mocap", calibration_recording=None,
                      progress=False):
    """Per-timestamp errors of the target against mocap and against the AVP-derived truth.

    Files, extrinsics and the calibration's constant ``time_offset_s`` are applied as in
    :func:`xrlab.analysis.study.score_recording`. The per-recording clock-offset estimate of the sound way
    (``ScoringSettings.estimate_offset``) is not made here: the devices are matched with the
    recordings' own (UDP-synchronised) clocks in both ways.

    Returns
    -------
    errors : pandas.DataFrame
        ``recording motion metric source t value_m`` with ``source`` in ``{"mocap", "avp"}``.
    rig : dict
        The AVP-to-target transform used (4x4 list), the method and its spread.
    """
    root = Path(root)
    recs = [r for r in _io.discover(root) if r.kind == "case_study"]
    if not recs:
        raise XrlabError(f"{root}: no AVPGT_<Motion>_... case-study recordings")
    extrinsics, _ = ensure_calibration(root, progress=progress)
    for dev in ("AVP", target):
        if dev not in extrinsics:
            raise XrlabError(f"{root}: calibration.json has no entry for {dev}")
    # the way's extrinsic moves the target's markers to its centre for the mocap truth
    # (study.prepare_pair); the rig transform between the two DEVICE frames always needs the full
    # extrinsics (a translation-only model leaves the marker axes, ~90 deg off the AVP's device
    # axes, in the product)
    X_full = {d: extrinsics[d].extrinsic for d in ("AVP", target)}
    loaded = {r.name: (r, _load_case(r, extrinsics, target, settings)) for r in recs}
    if method == "mocap":
        Ts, spreads = [], []
        for _name, (_r, (gt_avp, gt_t, _a, _t, _m)) in loaded.items():
            T, sp = rig_transform_from_mocap(gt_avp, gt_t, X_full["AVP"], X_full[target])
            Ts.append(T)
            spreads.append(sp)
        T_rig = _mean_pose(np.stack(Ts))
        rig = {"method": "mocap", "T_avp_target": T_rig.tolist(), "per_recording": spreads}
    elif method == "devices":
        names = sorted(loaded)
        pick = calibration_recording or next((n for n in names if "rot" in n.lower()), names[0])
        _r, (_ga, _gt, avp, tgt, _m) = loaded[pick]
        cal = calibrate_devices(avp, tgt)
        T_rig = np.asarray(cal.extrinsic)
        rig = {"method": "devices", "recording": pick, "T_avp_target": T_rig.tolist(),
               "residual_rmse_m": float(cal.residual_rmse_m)}
    elif method == "authors":
        T_rig = np.eye(4)
        T_rig[:3, 3] = AUTHORS_AVP_TO_XR2U_M
        rig = {"method": "authors", "T_avp_target": T_rig.tolist(),
               "note": "get_traj_from_avpgt: fixed translation in the AVP's device axes, rotation identity"}
    else:
        raise XrlabError(f"method must be 'mocap', 'devices' or 'authors', got {method!r}")
    frames = []
    for name, (rec, (_ga, _gt, avp, tgt, truth_mocap)) in sorted(loaded.items()):
        truth_avp = avp_derived_truth(avp, T_rig)
        motion = _paper.canonical_motion(rec.motion) if rec.motion else name
        for source, ref in (("mocap", truth_mocap), ("avp", truth_avp)):
            a, p, _info = score_trajectory(ref, tgt, settings, device=target)
            for metric, res in (("APE", a), ("RPE", p)):
                frames.append(pd.DataFrame({"recording": name, "motion": motion, "metric": metric, "source": source,
                                            "t": np.asarray(res.timestamps_est, float),
                                            "value_m": np.asarray(res.errors, float)}))
    return pd.concat(frames, ignore_index=True), rig


def _paired(errors, metric, granularity, window_s=1.0, tolerance_s=0.02):
    """Pair mocap-based and AVP-based errors: per timestamp (target stamps matched within
    ``tolerance_s``), per ``window_s`` window, or per trajectory (recording means)."""
    rows = []
    for rec, g in errors[errors["metric"] == metric].groupby("recording"):
        m = g[g["source"] == "mocap"].sort_values("t")[["t", "value_m", "motion"]]
        a = g[g["source"] == "avp"].sort_values("t")[["t", "value_m"]]
        if granularity == "trajectory":
            rows.append(pd.DataFrame({"recording": [rec], "motion": m["motion"].iloc[:1].to_numpy(),
                                      "mocap_m": [m["value_m"].mean()], "avp_m": [a["value_m"].mean()]}))
            continue
        j = pd.merge_asof(m, a, on="t", direction="nearest", tolerance=tolerance_s, suffixes=("_mocap", "_avp"))
        j = j.dropna(subset=["value_m_avp"])
        j = j.rename(columns={"value_m_mocap": "mocap_m", "value_m_avp": "avp_m"}).assign(recording=rec)
        if granularity == "window":
            j["window"] = np.floor((j["t"] - j["t"].iloc[0]) / window_s).astype(int)
            j = j.groupby(["recording", "motion", "window"], as_index=False)[["mocap_m", "avp_m"]].mean()
        elif granularity != "timestamp":
            raise XrlabError(f"granularity must be timestamp, window or trajectory, got {granularity!r}")
        rows.append(j)
    return pd.concat(rows, ignore_index=True)


def r2_interval(x, y, *, groups=None, block_bootstrap=True, n_boot=1000, alpha=0.05, seed=0):
    """The regression R^2 (= r^2) of paired values with a ``1 - alpha`` interval.

    The interval is the square of :func:`xrlab.analysis.stats.correlate`'s interval of Pearson r (block
    bootstrap-t within ``groups``; when ``block_bootstrap`` is False, for independent points,
    Fisher's with n): r -> r^2 is monotone on each side of 0, so an interval of r that contains 0
    gives ``[0, max(lo^2, hi^2)]``. Returns ``(r2, low, high)``; NaN where
    ``correlate`` gives no interval (fewer than 4 pairs).
    """
    res = correlate(x, y, block_bootstrap=block_bootstrap, n_boot=n_boot, alpha=alpha, seed=seed, groups=groups)
    lo, hi = res.ci_low, res.ci_high
    if not block_bootstrap and np.isfinite(res.r) and res.n >= 4:  # independent points: Fisher with n
        lo, hi = fisher_ci(res.r, res.n, alpha)
    if not (np.isfinite(lo) and np.isfinite(hi)):
        return res.r ** 2, np.nan, np.nan
    if lo >= 0:
        return res.r ** 2, lo ** 2, hi ** 2
    if hi <= 0:
        return res.r ** 2, hi ** 2, lo ** 2
    return res.r ** 2, 0.0, max(lo ** 2, hi ** 2)


def agreement_table(errors, *, granularities=("timestamp", "window", "trajectory"), window_s=1.0, n_boot=1000):
    """R^2 (regression, with its 95 % interval, and identity), Pearson r, Bland-Altman bias and
    limits, for APE and RPE at each granularity, beside the paper's R^2.

    The interval (:func:`r2_interval`) is a block bootstrap over time within each recording per
    timestamp and per window; per trajectory (one point per recording, independent) Fisher's.

    Returns
    -------
    table : pandas.DataFrame
        ``metric granularity n r2_regression r2_ci_low r2_ci_high r2_identity r bias_cm
        loa_low_cm loa_high_cm paper_r2``.
    paired : dict[(metric, granularity), DataFrame]
        The paired values behind each row (for the agreement plots).
    """
    out, paired = [], {}
    for metric in ("RPE", "APE"):
        for gran in granularities:
            p = _paired(errors, metric, gran, window_s=window_s)
            paired[(metric, gran)] = p
            x, y = p["mocap_m"].to_numpy(), p["avp_m"].to_numpy()
            ba = bland_altman(y, x)
            r2, lo, hi = r2_interval(x, y, groups=None if gran == "trajectory" else p["recording"].to_numpy(),
                                     block_bootstrap=gran != "trajectory", n_boot=n_boot)
            out.append({"metric": metric, "granularity": gran, "n": len(p),
                        "r2_regression": float(r2), "r2_ci_low": float(lo), "r2_ci_high": float(hi),
                        "r2_identity": float(r2_identity(x, y)),
                        "r": float(np.corrcoef(x, y)[0, 1]) if len(p) > 2 else np.nan,
                        "bias_cm": 100 * float(ba["bias"]), "loa_low_cm": 100 * float(ba["loa_low"]),
                        "loa_high_cm": 100 * float(ba["loa_high"]),
                        "paper_r2": _paper.CASE_STUDY["r2"].get(metric, np.nan)})
    return pd.DataFrame(out), paired


def per_motion_means(errors):
    """Mean error per motion, metric and reference (cm), motions in the paper's order:
    ``motion metric mocap_cm avp_cm avp_minus_mocap_pct`` (negative: the AVP-derived truth
    understates the error)."""
    m = errors.groupby(["motion", "metric", "source"])["value_m"].mean().unstack("source") * 100
    m = m.rename(columns={"avp": "avp_cm", "mocap": "mocap_cm"}).reset_index()
    m["avp_minus_mocap_pct"] = 100 * (m["avp_cm"] - m["mocap_cm"]) / m["mocap_cm"]
    order = {mo: i for i, mo in enumerate(_paper.MOTIONS)}
    m = m.assign(_o=m["motion"].map(order)).sort_values(["metric", "_o"]).drop(columns="_o")
    return m.reset_index(drop=True)[["motion", "metric", "mocap_cm", "avp_cm", "avp_minus_mocap_pct"]]


def run_case_study(root, *, target="XR2U", way="authors", method="mocap", mappings=None, n_boot=1000):
    """Everything the case-study notebook shows, for each AVP -> target mapping.

    Parameters
    ----------
    method : str
        The mapping whose errors and paired values are returned (``errors``, ``paired``, ``rig``).
    mappings : sequence of str, optional
        The mappings whose agreement tables are stacked in ``table`` (column ``mapping``);
        default ``method`` first, then the others of :data:`MAPPINGS`.

    Returns
    -------
    dict
        ``errors, table, paired, rig`` for ``method`` (``table`` with a ``mapping`` column);
        ``tables`` (mapping -> agreement table), ``rigs`` (mapping -> rig dict), ``all_tables``
        (every mapping's, stacked), ``per_motion`` (per mapping, :func:`per_motion_means`,
        stacked with ``mapping``).
    """
    order = list(dict.fromkeys([method] + list(mappings if mappings is not None else MAPPINGS)))
    out = {"tables": {}, "rigs": {}}
    per_motion = []
    for mapping in order:
        errors, rig = case_study_errors(root, target=target, settings=WAYS[way], method=mapping)
        table, paired = agreement_table(errors, n_boot=n_boot)
        out["tables"][mapping], out["rigs"][mapping] = table.assign(mapping=mapping), rig
        per_motion.append(per_motion_means(errors).assign(mapping=mapping))
        if mapping == method:
            out.update(errors=errors, paired=paired, rig=rig, table=out["tables"][mapping])
    out["all_tables"] = pd.concat(list(out["tables"].values()), ignore_index=True)
    out["per_motion"] = pd.concat(per_motion, ignore_index=True)
    return out
