"""Score the virtual testbed the authors' way, compare with the paper, and fit the device profiles.

The authors' scoring (reference-testbed §3.2-3.4), on in-memory recordings (no files, so the
profiles can be fitted without writing datasets); each trajectory is scored by
:func:`xrlab.analysis.study.score_trajectory` with :data:`xrlab.analysis.study.AUTHORS`, the same code the study
runs. What differs from ``xrlab.analysis.study`` is the ground truth: here the authors' published lever
arms (the simulator's truth), there the dataset's ``calibration.json``.

1. ground truth = the Vicon marker poses right-multiplied by ``[I | t]`` with the authors'
   calibrated lever arm ``t`` (:data:`xrlab.sim.rig.LEVER_ARMS`; ORB3: the AVP markers and
   (-0.064, 0.044, 0.056));
2. the device log made right-handed (Unity: ``(x, y, z) -> (x, y, -z)``,
   ``(qx, qy, qz, qw) -> (-qx, -qy, qz, qw)``; the AVP's ARKit log already is);
3. nearest-timestamp association within 0.05 s;
4. one SE(3) Umeyama fit per device trajectory; ORB3: piecewise Sim(3) over its tracking
   segments (lost runs and > 3 m/s relocalisation jumps);
5. APE = point distance per pose; RPE = evo ``point_distance`` over 0.1 m of the estimate's
   path, all pairs, tolerance 0.01 m;
6. per scenario the mean of each; overall = unweighted mean of the 16 per-scenario means, AVP
   and ORB3 from group S2 only.

Entry points (``xrlab simulate --compare``, benchmarks/bench_sim.py, the profile fit): :func:`authors_ground_truth`,
:func:`authors_right_handed`, :func:`score_pair`, :func:`score_orb`, :func:`score_recording`,
:func:`score_dataset`, :func:`overall_from_scores`, :func:`scenario_table`,
:func:`compare_with_paper`, :func:`quoted_comparison`, :func:`qualitative_checks`,
:func:`case_study_errors`, :func:`case_study_r2`, :func:`per_scenario_comparison`,
:func:`paper_vs_sim`, :func:`print_comparison`.
The paper's numbers come from :mod:`xrlab.analysis.paper`.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from xrlab.analysis.jobs import map_jobs
from xrlab.analysis.study import AUTHORS, score_trajectory
from xrlab.sim.rig import AVPGT_LEVER_ARM, LEVER_ARMS, ORB_LEVER_ARM

__all__ = [
    "MAX_DIFF_S", "RPE_DELTA_M", "authors_ground_truth", "authors_right_handed", "score_pair", "score_orb",
    "score_recording", "score_dataset", "scenario_table", "overall_from_scores", "compare_with_paper",
    "quoted_comparison", "qualitative_checks", "fit_profiles", "quick_scores", "case_study_errors",
    "case_study_r2", "AVPGT_LEVER_ARM_M", "per_scenario_comparison", "paper_vs_sim", "print_comparison",
]

MAX_DIFF_S = AUTHORS.max_diff_s      # 0.05 s
RPE_DELTA_M = AUTHORS.rpe_delta_m    # 0.1 m
_MOTION = {"rotate": "Rotate", "shift": "Shift", "inspect": "Inspect", "patrol": "Patrol"}
_ENV = {"featurerich": "Feature-rich", "featureless": "Featureless"}
_CODE = {"rotate": "R", "shift": "S", "inspect": "I", "patrol": "P", "featurerich": "FR", "featureless": "FL"}


def authors_ground_truth(marker, device):
    """The authors' ground truth of ``device``: marker poses right-multiplied by ``[I | lever arm]``.

    ``device`` is a device id (``"AVP"``, ``"MQ3"``...) or ``"ORB3"`` (the AVP markers with the
    RealSense lever arm). Translation only, as ``utils.get_traj_from_gt``.
    """
    t = ORB_LEVER_ARM if device == "ORB3" else LEVER_ARMS[device]
    T = np.eye(4)
    T[:3, 3] = t
    return marker.transform(T, right=True)


def authors_right_handed(traj):
    """A device log in a right-handed convention: Unity logs mirrored ``z -> -z`` (the standard
    conversion, :mod:`xrlab.core.frames` ``unity -> arkit``); others unchanged."""
    return traj.in_frame("arkit") if traj.frame == "unity" else traj


def score_pair(marker, log, device, *, return_results=False):
    """Score one XR device log against its marker trajectory, the authors' way.

    Parameters
    ----------
    marker : Trajectory
        The device's Vicon rigid body (frame ``"vicon"``).
    log : Trajectory
        The device's own log as read (ARKit or Unity convention).
    device : str
        Device id, selects the lever arm.

    Returns
    -------
    dict
        ``ape_mean_m``, ``rpe_mean_m``, ``ape_rmse_m``, ``n_matched``, ``n_pairs`` (and the two
        :class:`~xrlab.core.metrics.MetricResult` as ``ape``/``rpe`` with ``return_results``).
    """
    return _score(authors_ground_truth(marker, device), authors_right_handed(log), device, return_results)


def score_orb(avp_marker, orb_traj, *, return_results=False):
    """Score the ORB-SLAM3 trajectory (``xr/ORB_traj.csv``) against ``gt_ORB`` the authors' way:
    association within 0.05 s, piecewise Sim(3) over tracking segments (speed == 0 runs, > 3 m/s
    jumps), APE and RPE on the merged aligned trajectory. ``avp_marker`` is the AVP's Vicon
    trajectory (a dataset's ``gt/gt_ORB.csv`` already carries the lever arm: :func:`score_recording`
    scores it directly)."""
    return _score_orb_ref(authors_ground_truth(avp_marker, "ORB3"), orb_traj, return_results=return_results)


def _score_orb_ref(ref, orb_traj, *, return_results=False):
    return _score(ref.replace(frame="unknown"), orb_traj.replace(frame="unknown"), "ORB3", return_results)


def _score(ref, est, device, return_results):
    """The authors' way, by :func:`xrlab.analysis.study.score_trajectory` (``study.AUTHORS`` settings)."""
    e_ape, e_rpe, info = score_trajectory(ref, est, AUTHORS, device=device)
    out = {"ape_mean_m": float(e_ape.stats["mean"]), "rpe_mean_m": float(e_rpe.stats["mean"]),
           "ape_rmse_m": float(e_ape.stats["rmse"]), "n_matched": len(e_ape.errors), "n_pairs": len(e_rpe.errors)}
    if device == "ORB3":
        out["n_segments"] = int((info["segments"]["status"] == "aligned").sum())
    if return_results:
        out.update(ape=e_ape, rpe=e_rpe)
        if device == "ORB3":
            out["segments"] = info["segments"]
    return out


def score_recording(rec):
    """Score every device of one scenario recording.

    ``rec`` is an in-memory :class:`xrlab.sim.testbed.Recording` or an
    :class:`xrlab.io.dataset.Recording` found on disk (files read with :func:`xrlab.io.read`).
    Returns a list of dicts with ``group, motion, environment, pace_bpm, device`` and the scores.
    """
    rows = []
    if hasattr(rec, "spec"):  # in memory
        base = dict(group=rec.spec.group, motion=rec.spec.motion, environment=rec.spec.env, pace_bpm=rec.spec.bpm,
                    recording=rec.spec.name)
        for dev in rec.xr:
            rows.append({**base, "device": dev, **score_pair(rec.gt[dev], rec.xr[dev], dev)})
        if rec.sensors is not None and rec.sensors.orb_traj is not None:
            rows.append({**base, "device": "ORB3", **score_orb(rec.gt["AVP"], rec.sensors.orb_traj)})
        return rows
    from xrlab import io

    base = dict(group=rec.group, motion=rec.motion, environment=rec.environment, pace_bpm=rec.pace_bpm,
                recording=rec.name)
    for dev, path in rec.device_files.items():
        if dev == "ORB3":
            continue
        if dev not in rec.gt_files:
            continue
        rows.append({**base, "device": dev, **score_pair(io.read(rec.gt_files[dev]), io.read(path), dev)})
    if "ORB3" in rec.device_files and "ORB3" in rec.gt_files:
        ref = io.read(rec.gt_files["ORB3"])
        rows.append({**base, "device": "ORB3", **_score_orb_ref(ref, io.read(rec.device_files["ORB3"]))})
    return rows


#: the authors' AVP-device -> XR2U-device offset (``get_traj_from_avpgt``), AVP device axes, m
AVPGT_LEVER_ARM_M = AVPGT_LEVER_ARM


def _per_pose_errors(ref, est):
    res = _score(ref, est, None, True)
    e_ape, e_rpe = res["ape"], res["rpe"]
    a = pd.Series(e_ape.errors, index=np.round(e_ape.timestamps_est, 6))
    r = pd.Series(e_rpe.errors, index=np.round(e_rpe.timestamps_est, 6))
    # RPE sits at the pair's end pose; several pairs can end on one pose: keep the last (as the
    # authors' error CSV does)
    return a.groupby(level=0).last(), r.groupby(level=0).last()


def case_study_errors(rec):
    """Per-pose XR2U errors of a case-study recording against both references (paper §6).

    The mocap reference is the authors' ground truth (XR2U markers + lever arm); the AVP
    reference is the AVP's own log right-multiplied by ``[I | (0.010, 0.094, -0.060)]`` (the
    authors' ``get_traj_from_avpgt``, AVP device axes). Both are scored the authors' way.
    ``rec``: an in-memory :class:`xrlab.sim.testbed.Recording` or an :class:`xrlab.io.dataset.Recording`.

    Returns
    -------
    pandas.DataFrame
        ``motion, metric ("APE"/"RPE"), t (XR2U timestamp, s), mocap_m, avpgt_m``: the poses
        (APE) and pair ends (RPE) that both references score.
    """
    if hasattr(rec, "spec"):
        motion, gt_x, xr_x, xr_a = rec.spec.motion, rec.gt["XR2U"], rec.xr["XR2U"], rec.xr["AVP"]
    else:
        from xrlab import io

        motion = rec.motion
        gt_x, xr_x, xr_a = io.read(rec.gt_files["XR2U"]), io.read(rec.device_files["XR2U"]), io.read(
            rec.device_files["AVP"])
    est = authors_right_handed(xr_x)
    T = np.eye(4)
    T[:3, 3] = AVPGT_LEVER_ARM_M
    avp_ref = authors_right_handed(xr_a).transform(T, right=True)
    a1, r1 = _per_pose_errors(authors_ground_truth(gt_x, "XR2U"), est)
    a2, r2 = _per_pose_errors(avp_ref, est)
    out = []
    for metric, x, y in (("APE", a1, a2), ("RPE", r1, r2)):
        j = pd.concat([x.rename("mocap_m"), y.rename("avpgt_m")], axis=1, join="inner").dropna()
        out.append(j.rename_axis("t").reset_index().assign(metric=metric, motion=motion))
    return pd.concat(out, ignore_index=True)[["motion", "metric", "t", "mocap_m", "avpgt_m"]]


def case_study_r2(errors):
    """R^2 of the AVP-referenced errors against the mocap-referenced ones, per metric, pooled over
    the case-study recordings (``errors`` from :func:`case_study_errors`, concatenated).

    Two definitions (the paper does not say which it used): ``r2_pearson`` (squared correlation,
    per timestamp) and ``r2_identity`` (``1 - SS(avp - mocap) / SS(mocap - mean)``: agreement
    with the identity line); plus the per-trajectory means (``n_recordings`` points) variant.
    """
    rows = []
    for metric, g in errors.groupby("metric", sort=False):
        x, y = g.mocap_m.to_numpy(), g.avpgt_m.to_numpy()
        m = g.groupby("motion")[["mocap_m", "avpgt_m"]].mean()
        rows.append(dict(metric=metric, n=len(g), r2_pearson=float(np.corrcoef(x, y)[0, 1] ** 2),
                         r2_identity=float(1 - ((y - x) ** 2).sum() / ((x - x.mean()) ** 2).sum()),
                         r2_pearson_means=float(np.corrcoef(m.mocap_m, m.avpgt_m)[0, 1] ** 2) if len(m) > 2 else np.nan,
                         n_recordings=len(m)))
    return pd.DataFrame(rows)


def score_dataset(root, *, progress=False):
    """Score every scenario recording under ``root`` (via :func:`xrlab.io.discover`) -> tidy DataFrame."""
    from xrlab.io import discover

    recs = [r for r in discover(root) if r.kind == "scenario"]
    if progress:
        from tqdm.auto import tqdm

        recs = tqdm(recs, desc="scoring", unit="rec")
    rows = []
    for r in recs:
        rows += score_recording(r)
    return pd.DataFrame(rows)


def scenario_table(scores):
    """Per-scenario means in cm, tidy (``device, motion, environment, pace_bpm, scenario_id,
    scenario, metric, value_cm``), with the authors' group rule: AVP and ORB3 from S2 only."""
    df = pd.DataFrame(scores)
    keep = ~df["device"].isin(["AVP", "ORB3"]) | (df["group"] == "S2")
    df = df[keep]
    rows = []
    for r in df.itertuples(index=False):
        sid = f"{_CODE[r.motion]}-{_CODE[r.environment]}"
        for metric, col in (("RPE", "rpe_mean_m"), ("APE", "ape_mean_m")):
            rows.append(dict(device=r.device, motion=_MOTION[r.motion], environment=_ENV[r.environment],
                             pace_bpm=int(r.pace_bpm), scenario_id=sid, scenario=f"{sid}-{int(r.pace_bpm)}",
                             metric=metric, value_cm=100.0 * getattr(r, col)))
    out = pd.DataFrame(rows)
    return out.groupby(["device", "motion", "environment", "pace_bpm", "scenario_id", "scenario", "metric"],
                       as_index=False, sort=False)["value_cm"].mean()


def overall_from_scores(scores):
    """The overall table (cm): unweighted mean over scenarios of the per-scenario means."""
    st = scenario_table(scores)
    return st.groupby(["device", "metric"], as_index=False, sort=False)["value_cm"].mean()


def compare_with_paper(root_or_scores, *, progress=False):
    """Paper versus simulation, overall table: ``device, metric, paper_cm, sim_cm, ratio, within_15pct``.

    ``root_or_scores``: a dataset folder (scored with :func:`score_dataset`) or a scores table.
    """
    from xrlab.analysis import paper

    scores = root_or_scores if isinstance(root_or_scores, pd.DataFrame) else score_dataset(root_or_scores,
                                                                                          progress=progress)
    ov = overall_from_scores(scores)
    cmp = paper.compare_with_paper(ov, paper.overall_table()[["device", "metric", "value_cm"]], on=["device", "metric"])
    cmp = cmp.rename(columns={"run_cm": "sim_cm"}).drop(columns=["diff_cm"])
    cmp["within_15pct"] = (cmp["ratio"] - 1).abs() <= 0.15
    order = {d: i for i, d in enumerate(("AVP", "MQ3", "ML2", "XR2U", "HL2", "ORB3"))}
    cmp = cmp.sort_values(["metric", "device"], key=lambda s: s.map(order) if s.name == "device" else s,
                          ascending=[False, True])
    return cmp.reset_index(drop=True)


def quoted_comparison(scores):
    """The per-scenario numbers quoted in the paper's text, paper beside simulation.

    Columns: ``device, metric, scenario, from_label, to_label, paper_from_cm, paper_to_cm,
    paper_change, sim_from_cm, sim_to_cm, sim_change`` (change in % or as a ratio, per ``kind``).
    """
    from xrlab.analysis import paper

    st = scenario_table(scores)
    rev = {v: k for k, v in _ENV.items()}

    def val(device, metric, motion, env, pace):
        m = st[(st.device == device) & (st.metric == metric) & (st.motion == motion)
               & (st.environment == env) & (st.pace_bpm == pace)]
        return float(m.value_cm.iloc[0]) if len(m) else np.nan

    rows = []
    for q in paper.QUOTED_CHANGES:
        if q.motion is None:
            continue
        if q.varied == "pace":
            a = val(q.device, q.metric, q.motion, q.environment, 50)
            b = val(q.device, q.metric, q.motion, q.environment, 75)
        elif q.varied == "environment":
            a = val(q.device, q.metric, q.motion, "Feature-rich", q.pace_bpm)
            b = val(q.device, q.metric, q.motion, "Featureless", q.pace_bpm)
        else:  # device comparison in one scenario
            a = val(q.from_label, q.metric, q.motion, q.environment, q.pace_bpm)
            b = val(q.to_label, q.metric, q.motion, q.environment, q.pace_bpm)
        chg = (lambda x, y: 100 * (y / x - 1)) if q.kind == "percent" else (lambda x, y: y / x)
        env = q.environment or "*"
        rows.append(dict(device=q.device, metric=q.metric, motion=q.motion,
                         scenario=f"{_CODE[{v: k for k, v in _MOTION.items()}[q.motion]]}-"
                                  f"{_CODE.get(rev.get(env, ''), '*')}-{q.pace_bpm or '*'}",
                         from_label=q.from_label, to_label=q.to_label, paper_from_cm=q.from_cm, paper_to_cm=q.to_cm,
                         paper_change=chg(q.from_cm, q.to_cm), sim_from_cm=a, sim_to_cm=b, sim_change=chg(a, b),
                         kind=q.kind))
    return pd.DataFrame(rows)


def qualitative_checks(table):
    """The paper's qualitative findings, checked on a per-scenario table: ``check, value, target, ok``.

    ``table`` is a tidy per-scenario table (:func:`scenario_table`, or the paper's own
    :func:`xrlab.analysis.paper.per_scenario_table`, on which every check passes) or a scores table.

    - pace: 75 BPM > 50 BPM in >= 3/4 of the device x condition cells (RPE and APE; paper 40/48);
    - environment: featureless hurts the two-camera devices most -- the featureless/feature-rich
      ratio of the mean APE is largest for XR2U, and of the mean RPE for a two-camera device
      (XR2U or ORB3); on the paper's numbers XR2U APE 1.33x, ORB3 RPE 1.16x;
    - rotation has the lowest mean APE of the four motions for every device;
    - the overall RPE and APE rankings equal the paper's.
    """
    from xrlab.analysis import paper

    st = table if "value_cm" in table.columns else scenario_table(table)
    rows = []
    for metric in ("RPE", "APE"):
        g = st[st.metric == metric].pivot_table(index=["device", "motion", "environment"], columns="pace_bpm",
                                                 values="value_cm")
        n = int((g[75] > g[50]).sum())
        rows.append(dict(check=f"pace: 75 > 50 BPM cells ({metric})", value=f"{n}/{len(g)}",
                         target=f">= {int(np.ceil(0.75 * len(g)))}/{len(g)} (paper 40/48)", ok=n >= 0.75 * len(g)))
    for metric, want in (("APE", {"XR2U"}), ("RPE", {"XR2U", "ORB3"})):
        ratio = {}
        for dev, g in st[st.metric == metric].groupby("device"):
            ratio[dev] = float(g[g.environment == "Featureless"].value_cm.mean()
                               / g[g.environment == "Feature-rich"].value_cm.mean())
        order = sorted(ratio, key=ratio.get, reverse=True)
        rows.append(dict(check=f"featureless/feature-rich {metric} ratio, largest",
                         value=", ".join(f"{d} {ratio[d]:.2f}" for d in order),
                         target=" or ".join(sorted(want)) + " first", ok=order[0] in want))
    ape_ = st[st.metric == "APE"].groupby(["device", "motion"]).value_cm.mean().unstack()
    lowest = ape_.idxmin(axis=1) == "Rotate"
    rot = st[(st.metric == "APE") & (st.motion == "Rotate")].value_cm
    trans = st[(st.metric == "APE") & (st.motion != "Rotate") & (st.device != "ORB3")].value_cm
    rows.append(dict(check="rotate has the lowest APE (devices)", value=f"{int(lowest.sum())}/{len(lowest)}; rotate "
                     f"{rot.min():.2f}-{rot.max():.2f} cm, XR others {trans.min():.2f}-{trans.max():.2f} cm",
                     target="all (paper: rotate 0.43-3.78, XR others 3.71-18.19 cm)", ok=bool(lowest.all())))
    ov = st.groupby(["device", "metric"], as_index=False).value_cm.mean()
    pov = paper.overall_table()
    for metric in ("RPE", "APE"):
        sim_rank = ov[ov.metric == metric].sort_values("value_cm").device.tolist()
        pap_rank = pov[pov.metric == metric].sort_values("value_cm").device.tolist()
        pap_rank = [d for d in pap_rank if d in sim_rank]
        rows.append(dict(check=f"ranking {metric}", value=" < ".join(sim_rank), target=" < ".join(pap_rank),
                         ok=sim_rank == pap_rank))
    return pd.DataFrame(rows)


def per_scenario_comparison(table):
    """Paper beside simulation for every per-scenario mean: ``device, scenario, metric, paper_cm,
    sim_cm, ratio`` (``table``: a per-scenario table or a scores table)."""
    from xrlab.analysis import paper

    st = table if "value_cm" in table.columns else scenario_table(table)
    keys = ["device", "motion", "environment", "pace_bpm", "scenario_id", "scenario", "metric"]
    m = paper.per_scenario_table()[keys + ["value_cm"]].merge(st[keys + ["value_cm"]], on=keys, how="outer",
                                                                suffixes=("_paper", "_sim"))
    m = m.rename(columns={"value_cm_paper": "paper_cm", "value_cm_sim": "sim_cm"})
    m["ratio"] = m["sim_cm"] / m["paper_cm"]
    return m


def paper_vs_sim(root_or_scores, *, progress=False):
    """Every paper-versus-simulation table of a dataset: a dict with ``overall``
    (:func:`compare_with_paper`), ``quoted`` (:func:`quoted_comparison`), ``checks``
    (:func:`qualitative_checks`), ``per_scenario`` (:func:`per_scenario_comparison`) and ``scores``."""
    scores = root_or_scores if isinstance(root_or_scores, pd.DataFrame) else score_dataset(root_or_scores,
                                                                                          progress=progress)
    return {"overall": compare_with_paper(scores), "quoted": quoted_comparison(scores),
            "checks": qualitative_checks(scores), "per_scenario": per_scenario_comparison(scores), "scores": scores}


def print_comparison(root_or_scores, *, progress=False, file=None):
    """Print the overall table, the quoted per-scenario numbers and the qualitative checks, paper
    beside simulation; returns the tables of :func:`paper_vs_sim`."""
    t = paper_vs_sim(root_or_scores, progress=progress)
    with pd.option_context("display.width", 200, "display.max_columns", 30, "display.max_colwidth", 80):
        print("Overall (cm): mean of the 16 per-scenario means; AVP and ORB3 from S2", file=file)
        print(t["overall"].round(3).to_string(index=False), file=file)
        print("\nPer-scenario numbers quoted in the paper's text (cm; change in % or ratio)", file=file)
        q = t["quoted"].drop(columns=["motion"]).round(2)
        print(q.to_string(index=False), file=file)
        print("\nQualitative findings", file=file)
        print(t["checks"].to_string(index=False), file=file)
    return t


# --------------------------------------------------------------------------------------------- fitting
def quick_scores(*, seeds=(0,), duration_s=None, profiles=None, devices_only=False, workers=1, progress=False,
                 specs=None):
    """Simulate (in memory, no files, no rendering unless ORB3 is needed) and score all 32
    scenario recordings for each seed -> scores DataFrame (column ``seed`` added)."""
    from xrlab.sim.specs import select_specs

    specs = specs or select_specs(include_case_study=False, include_calibration=False)
    # ORB3 (the sensors) only where the table takes it from: group S2
    jobs = [(s, seed, duration_s, profiles, (not devices_only) and s.group == "S2") for seed in seeds for s in specs]
    if workers and workers > 1:
        from concurrent.futures import ProcessPoolExecutor

        with ProcessPoolExecutor(workers) as ex:
            parts = map_jobs(_score_job, jobs, executor=ex, progress=progress, desc="scoring")
    else:
        parts = map_jobs(_score_job, jobs, executor="inline", progress=progress, desc="scoring")
    return pd.DataFrame([r for p in parts for r in p])


def _score_job(spec, seed, duration_s, profiles, sensors):
    from xrlab.sim.testbed import simulate_recording

    rec = simulate_recording(spec, seed=seed, duration_s=duration_s, profiles=profiles, sensors=sensors, frames="none")
    return [{**r, "seed": seed} for r in score_recording(rec)]


def fit_profiles(*, seeds=(0, 1), duration_s=None, iterations=4, devices=None, workers=2, gain=1.0,
                 profiles=None, progress=True):
    """Fit each device's ``jitter`` (RPE) and ``drift`` (APE) scale so that the overall table matches
    the paper: multiplicative fixed-point updates ``x <- x (target / sim)^gain`` averaged over seeds.

    Returns ``(profiles, history)``; write them with :func:`xrlab.sim.profiles.save_profiles`.
    ``profiles["_fit"]["result_cm_rpe_ape"]`` records the last iteration's measurement (before
    its own update), per device ``[RPE, APE]`` in cm.
    """
    from xrlab.analysis import paper
    from xrlab.sim.profiles import load_profiles

    profiles = profiles or load_profiles()
    target = paper.overall_table().set_index(["device", "metric"])["value_cm"]
    devices = devices or ["AVP", "MQ3", "ML2", "XR2U", "HL2", "ORB3"]
    history = []
    for it in range(iterations):
        sc = quick_scores(seeds=seeds, duration_s=duration_s, profiles=profiles, workers=workers,
                          devices_only="ORB3" not in devices)
        frames = [overall_from_scores(g).assign(seed=seed) for seed, g in sc.groupby("seed")]
        ov = pd.concat(frames).groupby(["device", "metric"]).value_cm.mean()
        history.append(ov.rename(f"iter{it}"))
        if progress:
            print(f"iteration {it}:", " ".join(f"{d} {ov.get((d, 'RPE'), np.nan):.2f}/{ov.get((d, 'APE'), np.nan):.2f}"
                                               for d in devices), flush=True)
        for d in devices:
            if (d, "RPE") not in ov:
                continue
            fr = target[(d, "RPE")] / ov[(d, "RPE")]
            fa = target[(d, "APE")] / ov[(d, "APE")]
            profiles[d]["jitter"] *= fr ** gain
            profiles[d]["drift"] *= fa ** gain
    if history:
        profiles.setdefault("_fit", {})["result_cm_rpe_ape"] = {
            d: [round(float(ov[(d, "RPE")]), 2), round(float(ov[(d, "APE")]), 2)] for d in devices if (d, "RPE") in ov}
    return profiles, pd.concat(history, axis=1)
