"""Whole-dataset scoring: every scenario folder and device of a testbed dataset into one tidy
DataFrame, and the paper's tables from it.

Two ways of scoring, each labelled in every output:

``authors``
    The testbed's exact settings (reference-testbed.md 3.2-3.4): ground truth = the device's
    Vicon rigid body right-multiplied by the translation-only lever arm; nearest-time
    association within 0.05 s; one SE(3) Umeyama fit per device trajectory, piecewise Sim(3)
    across tracking loss for ORB3 (whose ``xr/ORB_traj.csv`` stamps the authors' processing has
    already end-aligned to the ground truth);
    APE = point distance per pose; RPE = evo's ``point_distance`` over 0.1 m of path with all
    pairs; the statistic is the **mean** (the authors' "RMSE" columns are means); the overall
    table is the unweighted mean of the 16 per-scenario means, AVP and ORB3 from group S2 only.
``sound``
    What the paper's text describes, done carefully: the full 6-DoF extrinsic, the ground truth
    interpolated (lerp + slerp) at the device's stamps after a data-driven clock-offset
    estimate, one SE(3) fit for every system (ORB3 included), RPE as the translation of the
    relative-pose error over 0.1 m sub-trajectories (all pairs), both mean and RMSE, both
    groups, and bootstrap confidence intervals over scenarios.

Units: every ``value_m`` is metres; ``value_cm`` is the same number in centimetres for tables.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from xrlab.analysis import cache as _cache
from xrlab.core import checks
from xrlab import io as _io
from xrlab.analysis import paper as _paper
from xrlab.analysis.jobs import map_jobs
from xrlab.core.align import align, align_piecewise
from xrlab.errors import ArgumentError, XrlabError
from xrlab.analysis.extrinsics import calibration_doc, calibration_path, ensure_calibration
from xrlab.core.metrics import ape, rpe
from xrlab.core.associate import associate

__all__ = [
    "ScoringSettings",
    "AUTHORS",
    "SOUND",
    "WAYS",
    "StudyResult",
    "score_trajectory",
    "read_device",
    "score_recording",
    "score_dataset",
    "load_or_score",
    "overall_table",
    "scenario_table",
    "factor_changes",
    "effect_counts",
    "quoted_comparison",
]

STATISTICS = ("mean", "rmse", "median", "std", "max", "n")


@dataclass(frozen=True)
class ScoringSettings:
    """How to score one device trajectory (see the module docstring for the two presets).

    Attributes
    ----------
    name : str
        Label written in every output row (``"authors"``, ``"sound"``).
    extrinsic : {"translation_only", "full"}
        Which calibration of the dataset's ``calibration.json`` moves the marker pose to the device.
    association : {"nearest", "interpolate"}
    max_diff_s : float
        Association tolerance, seconds.
    estimate_offset : bool
        Estimate each recording's residual clock offset from the motion (``xrlab.core.offset``)
        and use it in the association.
    rpe_relation : str
        ``"point_distance"`` (authors) or ``"trans"`` (the relative-pose translation error).
    rpe_delta_m : float
        Sub-trajectory length, metres of path (0.1 m in the paper).
    orb_alignment : {"piecewise_sim3", "se3"}
    orb_end_align : bool
        Shift ORB3's stamps by ``gt_last - orb_last`` (the authors' clock hack). Off in both
        presets: the ``xr/ORB_traj.csv`` of the dataset layout is the output of their
        ``process_raw_SLAM_data``, which already did it (on the whole log, lost frames included);
        applying it again to the tracked rows only would shift a run whose tracking ends early.
    """

    name: str
    extrinsic: str = "translation_only"
    association: str = "nearest"
    max_diff_s: float = 0.05
    estimate_offset: bool = False
    rpe_relation: str = "point_distance"
    rpe_delta_m: float = 0.1
    orb_alignment: str = "piecewise_sim3"
    orb_end_align: bool = False


AUTHORS = ScoringSettings("authors")
SOUND = ScoringSettings("sound", extrinsic="full", association="interpolate", estimate_offset=True,
                        rpe_relation="trans", orb_alignment="se3")
WAYS = {"authors": AUTHORS, "sound": SOUND}


@dataclass
class StudyResult:
    """The output of :func:`score_dataset`.

    Attributes
    ----------
    scores : pandas.DataFrame
        Tidy: one row per recording x device x way x metric x statistic, with columns
        ``recording kind group motion environment pace_bpm scenario scenario_id device way metric
        statistic value_m value_cm``. ``scenario`` is ``"R-FL-50"`` style, ``scenario_id`` ``"R-FL"``.
    errors : pandas.DataFrame
        Per-pose (APE) and per-pair (RPE, at the pair's end pose) errors of the ways listed in
        ``keep_errors``: ``recording group scenario device way metric t value_m`` (``t`` on the
        reference clock, seconds).
    log : pandas.DataFrame
        One row per recording x device x way: poses matched, offsets used, ORB segments,
        ``problem`` (why it was not scored, or a note on how it was) and ``scored``.

    Every frame's ``attrs["not_scored"]`` lists what could not be scored, as
    ``{"recording", "device", "way", "reason"}`` dicts (``device``/``way`` None when the whole
    recording or file was not understood): a device log missing beside its ground truth (or the
    reverse), an unreadable file, a failed alignment, a misnamed recording folder.
    """

    scores: pd.DataFrame
    errors: pd.DataFrame
    log: pd.DataFrame


# --------------------------------------------------------------------------- one trajectory
def score_trajectory(ref, est, settings, *, device=None, offset_s=0.0):
    """Score one device trajectory against its device-centred ground truth.

    Parameters
    ----------
    ref : Trajectory
        Ground truth of the device centre (marker pose times the extrinsic), right-handed.
    est : Trajectory
        The device's poses, right-handed (Unity logs converted with ``in_frame("arkit")``).
    settings : ScoringSettings
    device : str, optional
        ``"ORB3"`` switches to the ORB alignment settings.
    offset_s : float
        Clock offset used for matching (``t_reference = t_device + offset_s``).

    Returns
    -------
    ape_result, rpe_result : MetricResult
    info : dict
        ``n_ref n_est n_matched`` and, for piecewise alignment, ``segments`` (DataFrame).
    """
    method = "interpolate" if settings.association == "interpolate" else "nearest"
    kw = {"max_gap": 0.1} if method == "interpolate" else {}
    r, e = associate(ref, est, max_diff=settings.max_diff_s, offset=offset_s, method=method, **kw)
    info = {"n_ref": len(ref), "n_est": len(est), "n_matched": len(r)}
    if device == "ORB3" and settings.orb_alignment == "piecewise_sim3":
        e_al, segments = align_piecewise(e, r, "sim3", check_handedness=False)
        info["segments"] = segments
        # failed or lost segments are left out, never replaced by the truth: keep the reference
        # poses of the aligned ones by index (a time test would keep both copies of an estimate
        # pose that nearest association matched twice)
        r = r[e_al.meta["aligned_index"]]
        e = e_al
        info["n_segments"] = int(len(segments))
        info["n_failed_segments"] = int((segments["status"] == "failed").sum())
    else:
        e, _ = align(e, r, "se3", check_handedness=False)
    a = ape(r, e, relation="point_distance")
    p = rpe(r, e, delta=settings.rpe_delta_m, delta_unit="m", all_pairs=True, relation=settings.rpe_relation)
    return a, p, info


def _stats_rows(result, metric):
    s = result.stats
    return [(metric, k, float(s[k])) for k in STATISTICS]


# --------------------------------------------------------------------------- one recording
def read_device(rec, dev):
    """The raw files of one device of a recording (:class:`xrlab.io.Recording`): ``(marker or
    gt_ORB poses, device poses)``, the device's in a right-handed convention (a Unity log is
    mirrored to ARKit axes), as every way of scoring starts from them."""
    if dev == "ORB3":
        # xr/ORB_traj.csv holds the TrackMode == 2 rows only; relocalisation jumps are found
        # from the trajectory itself by the piecewise alignment (speed > 3 m/s)
        return (_io.read(rec.gt_files["ORB3"], format="tum", frame="vicon"),
                _io.read(rec.device_files["ORB3"], format="tum"))
    est = _io.read(rec.device_files[dev], format=rec.device_format(dev))
    return _io.read(rec.gt_files[dev], format="vicon"), est.in_frame("arkit") if est.frame == "unity" else est


_read_device = read_device  # the name casestudy and older code use


def _load_device(rec, dev, extrinsics, settings, raw):
    """(device-centred ground truth, estimate) for one way of scoring, from the raw files ``raw``."""
    gt, est = raw
    if dev == "ORB3":
        ref = gt
        if settings.extrinsic == "full" and "ORB3" in extrinsics:
            # gt_ORB.csv carries the lever arm; the body rotation comes from the calibration file
            ref = ref.transform(extrinsics["ORB3"].extrinsic, right=True)
        if settings.orb_end_align:
            est = est.shifted(ref.timestamps[-1] - est.timestamps[-1])
        return ref, est
    if dev not in extrinsics:
        raise XrlabError(f"{rec.path}: no calibration for {dev} in the dataset's calibration.json "
                         "(add a Calib_<Device> recording or the device's published offset)")
    cal = extrinsics[dev]
    X = cal.extrinsic if settings.extrinsic == "full" else cal.translation_only
    ref = gt.transform(X, right=True)
    if cal.time_offset_s:
        est = est.shifted(cal.time_offset_s)
    return ref, est


def _estimate_offset(ref, est):
    from xrlab.core.offset import estimate_time_offset

    try:
        off = estimate_time_offset(ref, est, max_offset=0.5, refine=True, n_boot=0)
    except XrlabError as exc:  # too little rotation: keep the UDP-synchronised clocks, and say so in the log
        return 0.0, f"offset not estimated ({exc}); 0 used"
    return float(off.offset_s), ""


def _missing_file_reason(rec, dev):
    where = f"{rec.name}/{rec.trial}" if rec.trial else rec.name
    if dev not in rec.device_files:
        return (f"no device log for {dev} in {where}/xr/ (its ground truth gt/{rec.gt_files[dev].name} "
                "is there): add the log, or remove the ground truth if the device was not recorded")
    return (f"no ground-truth file for {dev} in {where}/gt/ (its log xr/{rec.device_files[dev].name} "
            "is there): add the motion-capture file")


def score_recording(rec, extrinsics, ways=(AUTHORS, SOUND), keep_errors=("authors",)):
    """Score every device of one scenario or case-study recording.

    A device with a ground-truth file but no log (or the reverse), an unreadable file or a
    failed scoring step gets a log entry with ``scored=False`` and the reason in ``problem``.

    Returns
    -------
    rows : list of tuple
        ``(device, way, metric, statistic, value_m)``.
    errors : list of pandas.DataFrame
        Per-pose/per-pair errors for the ways in ``keep_errors``.
    log : list of dict
        One per device x way: ``recording device way problem scored`` and, when scored, the
        counts and offset used.
    """
    rows, errors, log = [], [], []
    for dev in sorted(set(rec.device_files) | set(rec.gt_files)):
        if dev in rec.device_files and dev in rec.gt_files:
            try:  # read once, scored every way; a file that cannot be read is not retried per way
                raw, read_problem = read_device(rec, dev), None
            except XrlabError as exc:
                raw, read_problem = None, str(exc)
        else:
            raw, read_problem = None, _missing_file_reason(rec, dev)
        for st in ways:
            entry = {"recording": rec.name, "device": dev, "way": st.name, "problem": "", "scored": False}
            if raw is None:  # the log keeps one row per way (notebooks select rows by way)
                entry["problem"] = read_problem
                log.append(entry)
                continue
            try:
                ref, est = _load_device(rec, dev, extrinsics, st, raw)
                offset = 0.0
                if st.estimate_offset and dev != "ORB3":
                    offset, note = _estimate_offset(ref, est)
                    entry["problem"] = note
                a, p, info = score_trajectory(ref, est, st, device=dev, offset_s=offset)
            except XrlabError as exc:
                entry["problem"] = str(exc)
                log.append(entry)
                continue
            entry.update({k: v for k, v in info.items() if k != "segments"}, offset_s=offset, scored=True)
            log.append(entry)
            rows += [(dev, st.name) + r for r in _stats_rows(a, "APE") + _stats_rows(p, "RPE")]
            if st.name in keep_errors:
                for metric, res in (("APE", a), ("RPE", p)):
                    errors.append(pd.DataFrame({
                        "device": dev, "way": st.name, "metric": metric,
                        "t": np.asarray(res.timestamps_ref, dtype=float),
                        "value_m": np.asarray(res.errors, dtype=float),
                    }))
    if not rec.device_files and not rec.gt_files:
        log.append({"recording": rec.name, "device": None, "way": None, "scored": False,
                    "problem": f"{rec.path}: no device logs in xr/ and no ground truth in gt/"})
    return rows, errors, log


def _score_job(rec, extrinsics, way_names, keep_errors):
    ways = [WAYS[w] for w in way_names]
    return score_recording(rec, extrinsics, ways, keep_errors)


#: recording-folder prefixes of each kind (a folder starting so that does not parse was meant as one)
_KIND_PREFIXES = {"scenario": ("s1", "s2"), "case_study": ("avpgt",), "calibration": ("calib",)}


def _discovery_omissions(found, kinds):
    """``not_scored`` entries for what discovery could not use: recording folders whose name does
    not parse (for the kinds asked) and device files in ``gt/``/``xr/`` it did not understand."""
    prefixes = {p for k in kinds for p in _KIND_PREFIXES.get(k, ())}
    out = []
    for path, why in found.skipped:
        if re.split(r"[_\-]", Path(path).name)[0].lower() in prefixes:
            out.append({"recording": Path(path).name, "device": None, "way": None,
                        "reason": f"{path}: not scored: {why}"})
    for rec in found:
        if rec.kind not in kinds:
            continue
        for path, why in rec.skipped:
            if Path(path).parent.name in ("gt", "xr"):
                out.append({"recording": rec.name, "device": None, "way": None,
                            "reason": f"{Path(path).parent.name}/{Path(path).name}: not used: {why}"})
    return out


def _not_scored(found, kinds, log):
    """The ``attrs["not_scored"]`` list: discovery omissions, then every log row not scored."""
    out = _discovery_omissions(found, kinds)
    for r in log:
        if not r.get("scored", False):
            out.append({"recording": r["recording"], "device": r.get("device"), "way": r.get("way"),
                        "reason": r.get("problem") or "not scored"})
    return out


def _meta(rec):
    motion = _paper.canonical_motion(rec.motion) if rec.motion else None
    env = _paper.canonical_environment(rec.environment) if rec.environment else None
    scen = _paper.scenario_label(motion, env, rec.pace_bpm) if motion and env and rec.pace_bpm else None
    return {"recording": rec.name, "kind": rec.kind, "group": rec.group, "motion": motion,
            "environment": env, "pace_bpm": rec.pace_bpm, "scenario": scen,
            "scenario_id": _paper.scenario_id(motion, env) if motion and env else None}


def score_dataset(root, *, ways=("authors", "sound"), kinds=("scenario",), keep_errors=("authors",),
                  executor=None, progress=True, work=None):
    """Score every recording of a testbed dataset (the dataset folder is only read).

    Parameters
    ----------
    root : path
        Dataset root (``S1_Rotation_Featurerich_50/data0/...`` folders, and ``calibration.json``
        when the dataset has its own; otherwise xrlab calibrates the ``Calib_*`` recordings and
        keeps the result in the cache folder: :func:`xrlab.analysis.extrinsics.ensure_calibration`).
    ways : sequence of str
        Keys of :data:`WAYS`.
    kinds : sequence of str
        Recording kinds to score (``"scenario"``, ``"case_study"``).
    keep_errors : sequence of str
        Ways whose per-pose errors are returned (they are large).
    executor : concurrent.futures.Executor, optional
        Where to run the per-recording jobs (default: a local process pool; ``"inline"`` runs in
        this process; a ``dask.distributed`` client's ``get_executor()`` runs them on a cluster).
    progress : bool
        tqdm progress bar.
    work : path, optional
        Folder for caches and derived files (default :func:`xrlab.config.cache_dir`); refused
        when it is a file or cannot be written.

    Returns
    -------
    StudyResult
        Its frames' ``attrs["not_scored"]`` name every recording/device that could not be
        scored, with why.
    """
    root = Path(checks.path(root, "root"))
    if isinstance(ways, str) or not ways:  # checked before any work
        raise ArgumentError("ways", f"must be a non-empty sequence of {tuple(WAYS)}, e.g. ('authors',); got {ways!r}")
    for w in ways:
        checks.choice(w, "ways", tuple(WAYS))
    if work is not None:
        work = _cache.work_dir(work, option="work=")
    _check_root(root)
    extrinsics, source = ensure_calibration(root, executor=executor, progress=progress, work=work)
    res = _score(root, extrinsics, ways=ways, kinds=kinds, keep_errors=keep_errors, executor=executor,
                 progress=progress)
    res.log.attrs["calibration"] = {"source": source, "path": str(calibration_path(root, work=work))}
    return res


def _check_root(root):
    if not Path(root).is_dir():
        raise XrlabError(f"{root}: dataset root is not a folder; set XRLAB_DATA or generate one with "
                         "`xrlab simulate --out DIR`")


def _score(root, extrinsics, *, ways, kinds, keep_errors, executor, progress):
    """:func:`score_dataset` with the calibration given."""
    found = _io.discover(root)
    recs = [r for r in found if r.kind in kinds]
    if not recs:
        raise XrlabError(f"{root}: no {'/'.join(kinds)} recordings found (expected folders like "
                         "S1_Rotation_Featurerich_50/data0/); generate one with `xrlab simulate --out DIR`")
    jobs = [(r, extrinsics, tuple(ways), tuple(keep_errors)) for r in recs]
    results = map_jobs(_score_job, jobs, executor=executor, progress=progress, desc="scoring")
    score_frames, error_frames, logs = [], [], []
    for rec, (rows, errs, log) in zip(recs, results):
        meta = _meta(rec)
        if rows:
            df = pd.DataFrame(rows, columns=["device", "way", "metric", "statistic", "value_m"])
            score_frames.append(df.assign(**meta))
        for e in errs:
            error_frames.append(e.assign(recording=rec.name, group=rec.group, scenario=meta["scenario"]))
        logs += [{**meta, **entry} for entry in log]
    cols = ["recording", "kind", "group", "motion", "environment", "pace_bpm", "scenario", "scenario_id",
            "device", "way", "metric", "statistic", "value_m"]
    scores = pd.concat(score_frames, ignore_index=True)[cols] if score_frames else pd.DataFrame(columns=cols)
    scores["value_cm"] = np.where(scores["statistic"] == "n", scores["value_m"], scores["value_m"] * 100.0)
    errors = pd.concat(error_frames, ignore_index=True) if error_frames else pd.DataFrame(
        columns=["device", "way", "metric", "t", "value_m", "recording", "group", "scenario"])
    not_scored = _not_scored(found, kinds, logs)
    result = StudyResult(scores, errors, pd.DataFrame(logs))
    for df in (result.scores, result.errors, result.log):
        df.attrs["not_scored"] = [dict(e) for e in not_scored]
    return result


# --------------------------------------------------------------------------- cached scoring
def load_or_score(root, *, ways=("authors", "sound"), kinds=("scenario",), keep_errors=("authors",),
                  executor=None, progress=True, refresh=False, work=None):
    """:func:`score_dataset`, cached so that several notebooks (and ``xrlab study``) share it.

    The entry lives in the cache folder (``work``, else :func:`xrlab.config.cache_dir`), never
    in the dataset, as data only (``.npz`` read without pickle; :mod:`xrlab.analysis.cache`). It is keyed
    on the dataset's absolute path and the arguments (``ways``, ``kinds``, ``keep_errors``) and
    is valid while the dataset's files (paths, sizes and modification times), the calibration
    used and the whole xrlab source (:func:`xrlab.analysis.cache.package_hash`) are unchanged; otherwise,
    or when it cannot be read, the dataset is scored again and the entry replaced. The file is
    written atomically, so concurrent notebooks never read a half-written one; an unwritable
    cache folder gives one :class:`~xrlab.errors.CacheWarning` and the result is returned uncached.
    Old ``<root>/.xrlab-cache/*.pkl`` entries are never opened.

    Parameters
    ----------
    root : path
        Dataset root.
    ways, kinds, keep_errors, executor, progress, work
        As for :func:`score_dataset`.
    refresh : bool
        Score again even when a valid entry exists.

    Returns
    -------
    StudyResult
        ``result.log.attrs["cache"]`` says whether it came from the cache (``"hit"``) or was
        computed (``"miss"``, with the ``reason``: no entry, refresh, what changed, or why the
        entry could not be read), the cache file and whether it was ``written``.
    """
    import hashlib
    import json

    root = Path(root)
    if work is not None:
        work = _cache.work_dir(work, option="work=")
    _check_root(root)
    # the calibration is part of the input: make sure it exists before fingerprinting
    extrinsics, source = ensure_calibration(root, executor=executor, progress=progress, work=work)
    args = [list(ways), list(kinds), list(keep_errors)]
    where = str(root.resolve())
    path = _cache.entry_path("study", {"root": where, "args": args}, ".npz", work=work)
    fingerprint, n_files = _cache.tree_fingerprint(root)
    cal = hashlib.sha256(json.dumps(calibration_doc(extrinsics, source), sort_keys=True).encode()).hexdigest()[:16]
    stamp = {"format": _cache.FORMAT, "root": where, "args": args, "data": fingerprint, "calibration": cal,
             "code": _cache.package_hash()}
    calibration = {"source": source, "path": str(calibration_path(root, work=work))}
    reason = "refresh asked for"
    if not refresh:
        frames, reason = _cache.load_frames(path, stamp)
        if frames is not None and set(frames) == {"scores", "errors", "log"}:
            result = StudyResult(frames["scores"], frames["errors"], frames["log"])
            result.log.attrs["calibration"] = calibration
            result.log.attrs["cache"] = {"status": "hit", "path": str(path), "files": n_files}
            return result
        reason = reason or "entry without the three frames"
    result = _score(root, extrinsics, ways=ways, kinds=kinds, keep_errors=keep_errors, executor=executor,
                    progress=progress)
    written = _cache.save_frames(path, {"scores": result.scores, "errors": result.errors, "log": result.log}, stamp)
    result.log.attrs["calibration"] = calibration
    result.log.attrs["cache"] = {"status": "miss", "path": str(path), "files": n_files, "reason": reason,
                                 "written": bool(written)}
    return result


# --------------------------------------------------------------------------- tables
def _select(scores, way, statistic):
    df = scores[(scores["way"] == way) & (scores["statistic"] == statistic) & (scores["kind"] == "scenario")]
    if df.empty:
        raise XrlabError(f"no scores for way={way!r}, statistic={statistic!r}")
    return df


def scenario_table(scores, *, way="authors", statistic="mean"):
    """Per-scenario values (16 scenarios x device x metric), the authors' group rule for ``authors``.

    ``authors``: S1 values written first, then S2 overwrites devices present in both (so AVP and
    ORB3 come from S2, as in their notebook). ``sound``: the mean over both groups.

    Returns a DataFrame ``device motion environment pace_bpm scenario_id scenario metric value_cm way statistic``;
    its ``attrs["not_scored"]`` lists the omissions of ``scores`` that concern this way.
    """
    df = _select(scores, way, statistic)
    keys = ["device", "motion", "environment", "pace_bpm", "scenario_id", "scenario", "metric"]
    if way == "authors":
        df = df.sort_values("group").drop_duplicates(keys, keep="last")  # S2 overwrites S1
        out = df[keys + ["value_cm"]]
    else:
        out = df.groupby(keys, as_index=False, observed=True)["value_cm"].mean()
    out = out.assign(way=way, statistic=statistic).reset_index(drop=True)
    out.attrs = {"not_scored": _omissions_of(scores, way)}
    return out


def _omissions_of(scores, way):
    """The ``not_scored`` entries of a scores frame that concern ``way`` (or every way)."""
    return [dict(e) for e in scores.attrs.get("not_scored", []) if e.get("way") in (way, None)]


def overall_table(scores, *, way="authors", statistic="mean", ci=False, n_boot=2000, seed=0):
    """Mean over the 16 per-scenario values per device and metric, and % of AVP (the paper's table).

    With ``ci=True`` adds a percentile bootstrap 95 % interval over scenarios (``ci_low_cm``,
    ``ci_high_cm``). ``n_scenarios`` counts the scenarios a device was scored in, and
    ``attrs["not_scored"]`` lists what could not be scored (see :class:`StudyResult`).
    """
    sc = scenario_table(scores, way=way, statistic=statistic)
    g = sc.groupby(["device", "metric"], observed=True)["value_cm"]
    out = g.mean().rename("value_cm").reset_index()
    out["n_scenarios"] = g.size().to_numpy()
    if ci:
        from xrlab.analysis.stats import bootstrap_ci

        rng = np.random.default_rng(seed)  # one stream over the groups, in groupby order
        lo, hi = [], []
        for (_d, _m), v in g:
            v = v.to_numpy(np.float64)
            if np.isfinite(v).all():
                b = bootstrap_ci(v, np.mean, n_boot=n_boot, alpha=0.05, seed=rng)
                lo.append(b.ci_low)
                hi.append(b.ci_high)
            else:  # no interval with a missing scenario value; draw as many as for a full one
                rng.integers(0, len(v), size=(n_boot, len(v)))
                lo.append(np.nan)
                hi.append(np.nan)
        out["ci_low_cm"], out["ci_high_cm"] = lo, hi
    avp = out[out["device"] == "AVP"].set_index("metric")["value_cm"]
    out["pct_of_avp"] = 100.0 * out["value_cm"] / out["metric"].map(avp)
    order = {d: i for i, d in enumerate(_paper.DEVICES)}
    out = out.sort_values(["metric", "device"], key=lambda s: s.map(order) if s.name == "device" else s)
    out = out.assign(way=way, statistic=statistic).reset_index(drop=True)
    out.attrs = {"not_scored": _omissions_of(scores, way)}
    return out


def factor_changes(scores, factor, *, way="authors", statistic="mean"):
    """Per device x condition, the % change from one level of ``factor`` to the other.

    ``factor="pace"``: 50 -> 75 BPM per (motion, environment); ``factor="environment"``:
    feature-rich -> featureless per (motion, pace). Columns ``device metric <condition keys>
    from_cm to_cm change_pct increased``; ``increased`` is NA (nullable boolean) where one of the
    two levels was not recorded.

    ``scores`` may also be a per-scenario table without a ``way`` column (e.g.
    :func:`xrlab.analysis.paper.per_scenario_table`), used as it is (``way`` is then None in the
    output), so the paper's changes come from the same code as the run's.
    """
    if "way" not in scores.columns and "value_cm" in scores.columns:
        sc = scores
    else:
        sc = scenario_table(scores, way=way, statistic=statistic)
    if factor == "pace":
        keys, col, a, b = ["device", "metric", "motion", "environment"], "pace_bpm", 50, 75
    elif factor == "environment":
        keys, col, a, b = ["device", "metric", "motion", "pace_bpm"], "environment", "Feature-rich", "Featureless"
    else:
        raise XrlabError(f"factor must be 'pace' or 'environment', got {factor!r}")
    w = sc.pivot_table(index=keys, columns=col, values="value_cm", observed=True).reindex(columns=[a, b])
    out = pd.DataFrame({"from_cm": w[a], "to_cm": w[b]}).reset_index()
    out["change_pct"] = 100.0 * (out["to_cm"] - out["from_cm"]) / out["from_cm"]
    # NA where one side is missing, so effect_counts counts only cells with both levels
    both = out["from_cm"].notna() & out["to_cm"].notna()
    out["increased"] = (out["to_cm"] > out["from_cm"]).astype("boolean").mask(~both)
    return out.assign(factor=factor, way=way if sc is not scores else None)


def effect_counts(scores, *, way="authors"):
    """How many device x condition cells rise with pace and with featurelessness, per metric
    (the paper: 40/48 for pace, 28/48 RPE and 31/48 APE for environment).

    :func:`xrlab.analysis.paper.effect_counts` (the count the notebooks and the paper's
    :data:`~xrlab.analysis.paper.QUOTED_COUNTS` use) on this run's :func:`scenario_table`, or on
    ``scores`` itself when it is a per-scenario table without a ``way`` column (as in
    :func:`factor_changes`). Columns ``factor metric cells_increased cells way``, metrics sorted.
    """
    sc = scores if "way" not in scores.columns and "value_cm" in scores.columns else scenario_table(scores, way=way)
    out = pd.concat([_paper.effect_counts(sc, factor).sort_values("metric", kind="stable")
                     for factor in ("pace", "environment")], ignore_index=True)
    out = out.rename(columns={"n_higher": "cells_increased", "n_cells": "cells"})
    return out[["factor", "metric", "cells_increased", "cells"]].assign(way=way)


def quoted_comparison(scores, *, way="authors"):
    """Every per-scenario number quoted in the paper's text beside this run's value.

    Returns the rows of :func:`xrlab.analysis.paper.quoted_changes` with ``run_from_cm``, ``run_to_cm``
    and ``run_computed`` (the same % or ratio computed from this run). Device-level rows (the
    overall table ratios) use :func:`overall_table`.
    """
    q = _paper.quoted_changes().copy()
    sc = scenario_table(scores, way=way).set_index(["device", "metric", "scenario"])["value_cm"]
    ov = overall_table(scores, way=way).set_index(["device", "metric"])["value_cm"]

    def value(device, metric, scenario):
        try:
            return float(sc.loc[(device, metric, scenario)])
        except KeyError:
            return np.nan

    run_from, run_to = [], []
    for _, r in q.iterrows():
        if r["varied"] == "device" and (not isinstance(r["scenario"], str)):
            run_from.append(float(ov.get((r["from_label"], r["metric"]), np.nan)))
            run_to.append(float(ov.get((r["device"], r["metric"]), np.nan)))
            continue
        scen = r["scenario"]
        if r["varied"] == "device":
            run_from.append(value(r["from_label"], r["metric"], scen))
            run_to.append(value(r["device"], r["metric"], scen))
        elif r["varied"] == "pace":
            run_from.append(value(r["device"], r["metric"], scen.replace("*", "50")))
            run_to.append(value(r["device"], r["metric"], scen.replace("*", "75")))
        elif r["varied"] == "environment":
            run_from.append(value(r["device"], r["metric"], scen.replace("*", "FR")))
            run_to.append(value(r["device"], r["metric"], scen.replace("*", "FL")))
        else:
            run_from.append(np.nan)
            run_to.append(np.nan)
    q["run_from_cm"] = run_from
    q["run_to_cm"] = run_to
    pct = 100.0 * (q["run_to_cm"] - q["run_from_cm"]) / q["run_from_cm"]
    ratio = q["run_to_cm"] / q["run_from_cm"]
    q["run_computed"] = np.where(q["kind"] == "ratio", ratio, pct)
    return q.assign(way=way)
