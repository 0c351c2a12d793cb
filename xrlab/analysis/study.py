"""Whole-dataset scoring: every scenario folder and device of a testbed dataset into one tidy
DataFrame, and the paper's tables from it.

Three ways of scoring (:data:`WAYS`), each labelled in every output (the ``way`` column):

``authors``
    The authors' own code, bugs included (reference-testbed.md 3.1-3.4, 3.6, 3.7): ground truth
    = the device's Vicon rigid body cleaned by their rules (:func:`xrlab.core.authors.drop_non_increasing`
    on both logs, :func:`~xrlab.core.authors.drop_fast_steps` at 6 m/s on the marker poses) and
    right-multiplied by the lever arm of **their grid** on the dataset's ``Calib_<Device>``
    recordings (``lever_arm_grid_m``, or their published offsets); nearest-time association within
    0.05 s; one SE(3) Umeyama fit per device trajectory, the aligned pair associated again before
    the metrics (their ``utils.calculate_APE``/``calculate_RE`` do; the headsets' evaluation itself
    is not published); for ORB3 their piecewise Sim(3)
    (:func:`xrlab.core.authors.align_regions_sim3`: regions cut at lost runs and 3 m/s jumps on the
    raw trajectory, boundary poses copied, 5-9-pose regions fitted, a failed fit replaced by the
    ground truth, the last pose dropped, merged and associated again), ORB3's ground truth not
    cleaned (their ``load_trajectory`` reads it as it is); ORB3's ``xr/ORB_traj.csv`` stamps are
    already end-aligned by their processing. APE = point distance per pose; RPE = evo's
    ``point_distance`` over 0.1 m of path with all pairs; the statistic is the **mean** (the
    authors' "RMSE" columns are means); the overall table is the unweighted mean of the 16
    per-scenario means, AVP and ORB3 from group S2 only.
``authors_fixed``
    The same settings with the bugs fixed: xrlab's least-squares translation-only lever arm
    (``lever_arm_translation_only_m``), no ground-truth cleaning, the aligned pair associated once,
    and for ORB3 :func:`xrlab.core.align.align_piecewise` on the associated pair (segments under
    10 poses and failed fits left out, never replaced by the truth; no boundary copies; the last
    pose and a final lost run kept).
``sound``
    What the paper's text describes, done carefully: the full 6-DoF extrinsic, the ground truth
    interpolated (lerp + slerp) at the device's stamps after a data-driven clock-offset
    estimate (:func:`sound_offset`; sign and latency: :mod:`xrlab.core.conventions`), one SE(3)
    fit for every system (ORB3 included), RPE as the translation of the
    relative-pose error over 0.1 m sub-trajectories (all pairs), both mean and RMSE, both
    groups, and bootstrap confidence intervals over scenarios. Motion-capture dropouts (zero
    rows, held values, jumps no head makes: :func:`xrlab.core.hygiene.find_dropouts`) are
    dropped from each ground-truth file first, and counted (``attrs["cleaned"]``).

The clock offsets each way applies: the dataset calibration's ``time_offset_s`` (0 in a derived
calibration and in the authors' published one) in every way, plus, in the sound way, each
recording's data-driven estimate; the authors' ways match the recorded clocks (offset 0), as their
code does. With ``truth=True`` (:func:`score_dataset`, a simulated dataset) every way is scored
with each recording's true extrinsics and true clock offsets instead, read from its
``truth.json`` (:func:`xrlab.analysis.extrinsics.truth_extrinsics`; ``truth="extrinsics"`` or
``"offsets"``: one of the two): how much the calibration and the clock matter
(:func:`xrlab.analysis.truth.overall_against_truth`).

Entry points: :func:`score_dataset` and its cached form :func:`load_or_score` (a dataset's
files), :func:`score_loaded` (recordings already in memory, e.g. the simulator's:
:mod:`xrlab.sim.fit`); both give the same :class:`StudyResult`. Every table of a run comes from
its ``scores`` frame: :func:`scenario_table` (the authors' "AVP and ORB3 from S2 only" rule),
:func:`overall_table`, :func:`factor_changes`, :func:`effect_counts`,
:func:`quoted_comparison`, :func:`qualitative_checks`.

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
from xrlab.core import authors as _authors
from xrlab.core.align import align, align_piecewise
from xrlab.core.rotations import pose_matrix
from xrlab.errors import ArgumentError, XrlabError
from xrlab.analysis.extrinsics import (TRUTH_SOURCE, calibration_doc, calibration_path, ensure_calibration,
                                      truth_extrinsics)
from xrlab.analysis.stats import bootstrap_ci
from xrlab.core.metrics import ape, rpe
from xrlab.core.associate import associate
from xrlab.core.hygiene import DROPOUT_KINDS, find_dropouts
from xrlab.core.offset import OffsetSearch, estimate_time_offset

__all__ = [
    "ScoringSettings",
    "AUTHORS",
    "AUTHORS_FIXED",
    "SOUND",
    "WAYS",
    "DEFAULT_WAYS",
    "StudyResult",
    "score_trajectory",
    "read_device",
    "right_handed",
    "score_recording",
    "score_dataset",
    "load_or_score",
    "overall_table",
    "scenario_table",
    "factor_changes",
    "effect_counts",
    "quoted_comparison",
    "qualitative_checks",
    "way_differences",
    "prepare_pair",
    "without_dropouts",
    "sound_offset",
    "SOUND_MAX_OFFSET_S",
    "recording_meta",
    "score_devices",
    "LoadedRecording",
    "score_loaded",
]

STATISTICS = ("mean", "rmse", "median", "std", "max", "n")


@dataclass(frozen=True)
class ScoringSettings:
    """How to score one device trajectory (see the module docstring for the three presets).

    Attributes
    ----------
    name : str
        Label written in every output row (``"authors"``, ``"authors_fixed"``, ``"sound"``).
    extrinsic : {"translation_only", "grid", "full"}
        Which calibration of the dataset's ``calibration.json`` moves the marker pose to the
        device: ``lever_arm_translation_only_m`` (xrlab's least squares, rotation identity),
        ``lever_arm_grid_m`` (the authors' grid, rotation identity; where an entry has none, the
        translation-only one with a note in the log) or the full 6-DoF ``extrinsic``.
    gt_cleaning_mps : float or None
        The authors' ground-truth cleaning of the headsets (not ORB3): their
        ``check_monotionic_increaseing`` on both logs and ``check_gt_abnormal_traj`` at this
        speed (m/s) on the marker poses (:mod:`xrlab.core.authors`); None: none.
    reassociate : bool
        Headsets (single SE(3) fit): associate the aligned pair again before the metrics, as their
        ``utils.calculate_APE`` / ``calculate_RE`` do with their inputs. Their headset evaluation
        is not published; this is the chain of their published helpers (reference-testbed.md 3.7).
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
    orb_alignment : {"authors_regions", "piecewise_sim3", "se3"}
        ORB3: the authors' piecewise Sim(3) with its rules and bugs
        (:func:`xrlab.core.authors.align_regions_sim3`), xrlab's bug-fixed one
        (:func:`xrlab.core.align.align_piecewise`), or one SE(3) fit.
    orb_end_align : bool
        Shift ORB3's stamps by ``gt_last - orb_last`` (the authors' clock hack). Off in both
        presets: the ``xr/ORB_traj.csv`` of the dataset layout is the output of their
        ``process_raw_SLAM_data``, which already did it (on the whole log, lost frames included);
        applying it again to the tracked rows only would shift a run whose tracking ends early.
    clean_reference : bool
        Drop motion-capture dropouts (zero rows, held values, jumps no head makes) from the
        ground truth before anything else (:func:`xrlab.core.hygiene.find_dropouts`, default
        limits); counted in the log (``ref_dropped_*``) and in ``attrs["cleaned"]``. On in
        ``SOUND`` only.
    s2_overwrites_s1 : bool
        The per-scenario table's group rule: S2's value replaces S1's where a device is in both
        (the authors' dict overwrite; AVP and ORB3 from S2), else the mean over the groups.
    """

    name: str
    extrinsic: str = "translation_only"
    gt_cleaning_mps: float | None = None
    reassociate: bool = False
    association: str = "nearest"
    max_diff_s: float = 0.05
    estimate_offset: bool = False
    rpe_relation: str = "point_distance"
    rpe_delta_m: float = 0.1
    orb_alignment: str = "piecewise_sim3"
    orb_end_align: bool = False
    clean_reference: bool = False
    s2_overwrites_s1: bool = True


AUTHORS = ScoringSettings("authors", extrinsic="grid", gt_cleaning_mps=_authors.EVALUATION_SPEED_MPS,
                          reassociate=True, orb_alignment="authors_regions")
AUTHORS_FIXED = ScoringSettings("authors_fixed")
SOUND = ScoringSettings("sound", extrinsic="full", association="interpolate", estimate_offset=True,
                        rpe_relation="trans", orb_alignment="se3", clean_reference=True,
                        s2_overwrites_s1=False)
WAYS = {"authors": AUTHORS, "authors_fixed": AUTHORS_FIXED, "sound": SOUND}
#: the ways :func:`score_dataset` and :func:`load_or_score` score by default (all three)
DEFAULT_WAYS = ("authors", "authors_fixed", "sound")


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
    ``attrs["cleaned"]`` lists every ground-truth file from which a way with
    ``clean_reference`` dropped rows: ``{"recording", "device", "way", "file", "rows" (per kind),
    "n_dropped", "n_rows", "share_of_time"}`` (``file`` as ``gt/<name>``, or the trajectory's
    name when it was not read from a file).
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
        ``n_ref n_est n_matched`` and, for piecewise alignment, ``segments`` (DataFrame),
        ``n_segments``, ``n_failed_segments`` (the authors' regions: those replaced by their
        ground truth) and a ``note`` when any was.
    """
    if device == "ORB3" and settings.orb_alignment == "authors_regions":
        # their pipeline associates per region, on the raw trajectories (no clock offset)
        r, e, regions = _authors.align_regions_sim3(ref, est, max_diff=settings.max_diff_s)
        replaced = int((regions["status"] == "replaced_by_truth").sum())
        info = {"n_ref": len(ref), "n_est": len(est), "n_matched": len(r), "segments": regions,
                "n_segments": int(len(regions)), "n_failed_segments": replaced}
        if replaced:
            info["note"] = (f"authors' rules: {replaced} of {len(regions)} regions replaced by their ground truth "
                            "(a failed Sim(3) fit scores zero error)")
        return (ape(r, e, relation="point_distance"),
                rpe(r, e, delta=settings.rpe_delta_m, delta_unit="m", all_pairs=True, relation=settings.rpe_relation),
                info)
    method = "interpolate" if settings.association == "interpolate" else "nearest"
    kw = {"max_gap": 0.1} if method == "interpolate" else {}
    r, e = associate(ref, est, max_diff=settings.max_diff_s, offset=offset_s, method=method, **kw)
    info = {"n_ref": len(ref), "n_est": len(est), "n_matched": len(r)}
    if device == "ORB3" and settings.orb_alignment == "piecewise_sim3":
        e_al, segments = align_piecewise(r, e, method="sim3", check_handedness=False)
        info["segments"] = segments
        # failed or lost segments are left out, never replaced by the truth: keep the reference
        # poses of the aligned ones by index (a time test would keep both copies of an estimate
        # pose that nearest association matched twice)
        r = r[e_al.meta["aligned_index"]]
        e = e_al
        info["n_segments"] = int(len(segments))
        info["n_failed_segments"] = int((segments["status"] == "failed").sum())
    else:
        e, _ = align(r, e, method="se3", check_handedness=False)
        if settings.reassociate:
            # their utils.calculate_APE / calculate_RE associate their inputs again (0.05 s), driven by
            # the estimate: where the ground truth drove the first association (a device log with more
            # poses), a pose matched twice is re-paired with its nearer reference pose
            r, e = associate(r, e, max_diff=settings.max_diff_s, method="nearest")
            info["n_matched"] = len(r)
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
    return _io.read(rec.gt_files[dev], format="vicon"), right_handed(est)


def right_handed(traj):
    """A device log in a right-handed convention: a Unity log (left-handed, y up) mirrored
    ``z -> -z`` to ARKit axes (:meth:`xrlab.core.trajectory.Trajectory.in_frame`); others unchanged."""
    return traj.in_frame("arkit") if traj.frame == "unity" else traj


def prepare_pair(raw, dev, extrinsics, settings, *, where="recording"):
    """The device-centred ground truth and the estimate that one way of scoring compares.

    Parameters
    ----------
    raw : tuple of Trajectory
        ``(marker poses or gt_ORB poses, device poses)`` as :func:`read_device` returns them
        (the device's in a right-handed convention).
    dev : str
        Device id; ``"ORB3"``'s ground truth already carries the RealSense lever arm.
    extrinsics : dict[str, xrlab.analysis.extrinsics.DeviceExtrinsics]
        The dataset's calibration (marker -> device, metres; ``time_offset_s`` in seconds).
    settings : ScoringSettings
        Selects the extrinsic (full, translation-only or the grid's), the authors' ground-truth
        cleaning and ORB3's end alignment.
    where : str or path
        Named in the error when ``dev`` has no calibration.

    Returns
    -------
    ref, est : Trajectory
        ``ref`` = marker poses (cleaned by the authors' rules when ``settings.gt_cleaning_mps``
        is set) right-multiplied by the extrinsic; ``est`` shifted by the calibration's
        ``time_offset_s`` (:data:`xrlab.core.conventions.TIME_OFFSET`) when it is not 0, in every
        way and for ORB3 too (a dataset's calibration file holds 0; the truth,
        :func:`xrlab.analysis.extrinsics.truth_extrinsics`, each recording's true offset).
        ``ref.meta["scoring_notes"]`` lists what the cleaning removed and any stand-in used.
    """
    gt, est = raw
    if dev == "ORB3":
        ref = gt
        orb = extrinsics.get("ORB3")
        if settings.extrinsic == "full" and orb is not None:
            # gt_ORB.csv carries the lever arm; the body rotation comes from the calibration file
            ref = ref.transform(orb.extrinsic, right=True)
        if settings.orb_end_align:
            est = est.shifted(ref.timestamps[-1] - est.timestamps[-1])
        if orb is not None and orb.time_offset_s:  # the truth's end-alignment error (truth_extrinsics)
            est = est.shifted(orb.time_offset_s)
        return ref, est
    if dev not in extrinsics:
        raise XrlabError(f"{where}: no calibration for {dev} in the dataset's calibration.json (it has "
                         f"{', '.join(sorted(extrinsics)) or 'no devices'}; add a Calib_<Device> recording or the "
                         "device's published offset)")
    cal = extrinsics[dev]
    notes = []
    if settings.gt_cleaning_mps is not None:
        gt, est, notes = _authors_cleaning(gt, est, settings.gt_cleaning_mps)
    if settings.extrinsic == "full":
        X = cal.extrinsic
    elif settings.extrinsic == "grid" and cal.lever_arm_grid_m is not None:
        X = pose_matrix(t=cal.lever_arm_grid_m)
    else:
        if settings.extrinsic == "grid":
            notes.append(f"no grid lever arm (lever_arm_grid_m) for {dev} in the calibration: its least-squares "
                         "translation-only lever arm used instead")
        X = cal.translation_only
    ref = gt.transform(X, right=True)
    if notes:
        ref = ref.replace(meta={**ref.meta, "scoring_notes": notes})
    if cal.time_offset_s:
        est = est.shifted(cal.time_offset_s)
    return ref, est


def _authors_cleaning(gt, est, speed_mps):
    """The authors' cleaning as their calibration notebook's ``prepare_traj_pair`` orders it:
    ground truth non-increasing stamps, then fast steps; device non-increasing stamps."""
    gt, n_gt_order = _authors.drop_non_increasing(gt)
    gt, n_flagged, n_fast = _authors.drop_fast_steps(gt, speed_mps)
    est, n_est_order = _authors.drop_non_increasing(est)
    notes = []
    if n_gt_order or n_est_order:
        notes.append(f"authors' cleaning: {n_gt_order} ground-truth and {n_est_order} device rows with "
                     "non-increasing time deleted")
    if n_fast:
        notes.append(f"authors' cleaning: {n_fast} ground-truth poses deleted around {n_flagged} steps "
                     f">= {speed_mps:g} m/s")
    return gt, est, notes


#: the sound way's search range for a recording's residual clock offset, seconds: the recordings
#: are UDP-synchronised (milliseconds are left), and a periodic motion makes a wider search ambiguous
SOUND_MAX_OFFSET_S = 0.5


def sound_offset(ref, est, *, n_boot=0):
    """The data-driven clock offset the sound way matches one device of a recording with.

    Parameters
    ----------
    ref, est : Trajectory
        The pair :func:`prepare_pair` gives for :data:`SOUND` (a clock offset only needs their
        rotations: any extrinsic gives the same estimate to the optimiser's tolerance).
    n_boot : int
        Block-bootstrap resamples of the uncertainty (0, the scoring's setting, states the
        curvature estimate only; more add the bootstrap's, and do not move the offset).

    Returns
    -------
    xrlab.core.offset.TimeOffset
        :func:`xrlab.core.offset.estimate_time_offset` within ``+-`` :data:`SOUND_MAX_OFFSET_S`,
        refined by the rotation fit (conventions: :mod:`xrlab.core.conventions`).

    Raises
    ------
    SyncError
        Too little rotation, a weak or an ambiguous correlation peak (the scoring then matches
        with 0 and says so in the log).
    """
    return estimate_time_offset(ref, est, max_offset=SOUND_MAX_OFFSET_S, refine=True,
                                search=OffsetSearch(n_boot=n_boot))


def _estimate_offset(ref, est):
    try:
        off = sound_offset(ref, est)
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


def score_devices(pairs, extrinsics, *, ways=(AUTHORS, SOUND), keep_errors=("authors",), recording="",
                  where=None, truth=False):
    """Score every device of one recording from its trajectories, every way in ``ways``.

    Parameters
    ----------
    pairs : dict[str, tuple of Trajectory or str]
        Device id -> ``(marker or gt_ORB poses, right-handed device poses)`` as
        :func:`read_device` returns them, or a string saying why the device cannot be scored
        (a missing or unreadable file): it is logged with ``scored=False``.
    extrinsics : dict[str, xrlab.analysis.extrinsics.DeviceExtrinsics]
        The calibration (:func:`prepare_pair`).
    ways : sequence of ScoringSettings
    keep_errors : sequence of str
        Names of the ways whose per-pose/per-pair errors are returned.
    recording : str
        Written in the log rows.
    where : str or path, optional
        Named in error messages (default ``recording``).
    truth : bool
        The ``time_offset_s`` of ``extrinsics`` are this recording's true clock offsets
        (:func:`xrlab.analysis.extrinsics.truth_extrinsics`), applied in every way (by
        :func:`prepare_pair`), and no way estimates one.

    Returns
    -------
    rows : list of tuple
        ``(device, way, metric, statistic, value_m)``.
    errors : list of pandas.DataFrame
        Per-pose/per-pair errors for the ways in ``keep_errors`` (``t`` on the reference clock, s).
    log : list of dict
        One per device x way: ``recording device way problem scored`` and, when scored, the
        counts, ``offset_s`` (the clock offset applied: the calibration's ``time_offset_s`` plus
        the way's estimate; :data:`xrlab.core.conventions.TIME_OFFSET`) and ``offset_from``
        (``"truth"``, ``"estimate"``, ``"calibration"``, joined by ``" + "``, or ``"none"``: the
        recorded clocks); a way with ``clean_reference`` adds ``ref_file``,
        ``ref_rows`` and ``ref_dropped_<kind>``, ``ref_dropped_share`` (share of the time).
    """
    rows, errors, log = [], [], []
    for dev in sorted(pairs):
        raw = pairs[dev]
        cleaned = None  # the ground truth without its dropouts, found once per device
        for st in ways:
            entry = {"recording": recording, "device": dev, "way": st.name, "problem": "", "scored": False}
            if isinstance(raw, str):  # the log keeps one row per way (notebooks select rows by way)
                entry["problem"] = raw
                log.append(entry)
                continue
            try:
                pair = raw
                if st.clean_reference:
                    cleaned = cleaned or without_dropouts(raw)
                    pair = cleaned[0]
                    entry.update(cleaned[1])
                ref, est = prepare_pair(pair, dev, extrinsics, st, where=where or recording)
                offset = 0.0
                cal_offset = extrinsics[dev].time_offset_s if dev in extrinsics else 0.0
                sources = ["truth" if truth else "calibration"] if cal_offset else []
                if st.estimate_offset and dev != "ORB3" and not truth:
                    offset, note = _estimate_offset(ref, est)
                    entry["problem"] = note
                    sources += [] if note else ["estimate"]
                a, p, info = score_trajectory(ref, est, st, device=dev, offset_s=offset)
            except XrlabError as exc:
                entry["problem"] = str(exc)
                log.append(entry)
                continue
            notes = [entry["problem"], *ref.meta.get("scoring_notes", ()), info.get("note", "")]
            entry["problem"] = "; ".join(n for n in notes if n)
            entry.update({k: v for k, v in info.items() if k not in ("segments", "note")}, offset_s=cal_offset + offset,
                         offset_from=" + ".join(sources) or "none", scored=True)
            log.append(entry)
            rows += [(dev, st.name) + r for r in _stats_rows(a, "APE") + _stats_rows(p, "RPE")]
            if st.name in keep_errors:
                for metric, res in (("APE", a), ("RPE", p)):
                    errors.append(pd.DataFrame({
                        "device": dev, "way": st.name, "metric": metric,
                        "t": np.asarray(res.timestamps_ref, dtype=float),
                        "value_m": np.asarray(res.errors, dtype=float),
                    }))
    return rows, errors, log


def without_dropouts(raw):
    """``((ground truth without its dropouts, device poses), log fields)`` of a raw pair
    (:func:`read_device`'s): what a way with ``clean_reference`` scores, the dropouts found by
    :func:`xrlab.core.hygiene.find_dropouts` with its default limits; the fields are the log's
    ``ref_file ref_rows ref_dropped_<kind> ref_dropped_share``."""
    gt, est = raw
    found = find_dropouts(gt)
    source = gt.meta.get("source")
    fields = {"ref_file": f"{Path(source).parent.name}/{Path(source).name}" if source else gt.name,
              "ref_rows": len(gt), **{f"ref_dropped_{k}": n for k, n in found.counts.items()},
              "ref_dropped_share": found.share_of_time}
    return (found.trajectory, est), fields


def _cleaned(log):
    """The ``attrs["cleaned"]`` entries: the log rows whose ground truth lost rows to dropouts."""
    out = []
    for r in log:
        counts = {k: int(r.get(f"ref_dropped_{k}") or 0) for k in DROPOUT_KINDS}
        if sum(counts.values()):
            out.append({"recording": r["recording"], "device": r.get("device"), "way": r.get("way"),
                        "file": r.get("ref_file"), "rows": counts, "n_dropped": sum(counts.values()),
                        "n_rows": int(r["ref_rows"]), "share_of_time": float(r["ref_dropped_share"])})
    return out


def score_recording(rec, extrinsics, ways=(AUTHORS, SOUND), keep_errors=("authors",), *, truth=False):
    """Score every device of one scenario or case-study recording (:class:`xrlab.io.Recording`).

    ``extrinsics``: the dataset's calibration, or this recording's truth
    (:func:`xrlab.analysis.extrinsics.truth_extrinsics`); ``truth=True``: its ``time_offset_s``
    are the recording's true clock offsets, applied in every way, none estimated (:func:`score_devices`).

    Each device's files are read once (:func:`read_device`) and scored every way
    (:func:`score_devices`). A device with a ground-truth file but no log (or the reverse), an
    unreadable file or a failed scoring step gets a log entry with ``scored=False`` and the
    reason in ``problem``; so does a device with two files in ``xr/`` or ``gt/``
    (:meth:`xrlab.io.Recording.duplicate_reason`). Returns ``(rows, errors, log)`` as :func:`score_devices`.
    """
    pairs = {}
    for dev in sorted(set(rec.device_files) | set(rec.gt_files) | set(rec.duplicates)):
        if dev in rec.duplicates:  # two logs of one device: none is guessed at (xrlab.io.dataset)
            pairs[dev] = rec.duplicate_reason(dev)
        elif dev in rec.device_files and dev in rec.gt_files:
            try:  # a file that cannot be read is not retried per way
                pairs[dev] = read_device(rec, dev)
            except XrlabError as exc:
                pairs[dev] = str(exc)
        else:
            pairs[dev] = _missing_file_reason(rec, dev)
    rows, errors, log = score_devices(pairs, extrinsics, ways=ways, keep_errors=keep_errors, recording=rec.name,
                                      where=rec.path, truth=truth)
    if not rec.device_files and not rec.gt_files and not rec.duplicates:
        log.append({"recording": rec.name, "device": None, "way": None, "scored": False,
                    "problem": f"{rec.path}: no device logs in xr/ and no ground truth in gt/"})
    return rows, errors, log


def _score_job(rec, extrinsics, ways, keep_errors, truth=False):
    # ``ways`` are the ScoringSettings themselves, resolved in the caller's process: a worker
    # (a fork server's child, a dask worker) has its own WAYS, without a notebook's changes to it
    return score_recording(rec, extrinsics, list(ways), keep_errors, truth=truth)


@dataclass(frozen=True)
class LoadedRecording:
    """One recording whose trajectories are already in memory (a simulated one, or files read
    by other code), for :func:`score_loaded`.

    Attributes
    ----------
    name : str
        The recording's folder name (``"S2_Side_Featurerich_50"``).
    kind : {"scenario", "case_study"}
    group : "S1", "S2" or None
    motion, environment : str or None
        Any spelling :func:`xrlab.analysis.paper.canonical_motion` / ``canonical_environment`` take.
    pace_bpm : int or None
    pairs : dict[str, tuple of Trajectory]
        Device id -> ``(marker or gt_ORB poses, right-handed device poses)``, as
        :func:`read_device` returns them from files.
    """

    name: str
    kind: str
    group: str | None
    motion: str | None
    environment: str | None
    pace_bpm: int | None
    pairs: dict


def score_loaded(recordings, extrinsics, *, ways=("authors",), keep_errors=()):
    """Score recordings held in memory: the same :class:`StudyResult` as :func:`score_dataset`,
    without files.

    Parameters
    ----------
    recordings : iterable of LoadedRecording
    extrinsics : dict[str, xrlab.analysis.extrinsics.DeviceExtrinsics]
        The calibration to apply (e.g. :func:`xrlab.analysis.extrinsics.authors_extrinsics`).
    ways, keep_errors : sequence of str
        As for :func:`score_dataset`.
    """
    _check_ways(ways)
    recs = list(recordings)
    results = [score_devices(r.pairs, extrinsics, ways=[WAYS[w] for w in ways], keep_errors=tuple(keep_errors),
                             recording=r.name) for r in recs]
    return _study_result(recs, results, _log_omissions)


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
    return _discovery_omissions(found, kinds) + _log_omissions(log)


def _log_omissions(log):
    """``not_scored`` entries for the log rows that were not scored."""
    return [{"recording": r["recording"], "device": r.get("device"), "way": r.get("way"),
             "reason": r.get("problem") or "not scored"} for r in log if not r.get("scored", False)]


def recording_meta(rec):
    """The columns every output row of a recording carries: ``recording kind group motion
    environment pace_bpm scenario scenario_id`` (canonical motion and environment names)."""
    motion = _paper.canonical_motion(rec.motion) if rec.motion else None
    env = _paper.canonical_environment(rec.environment) if rec.environment else None
    scen = _paper.scenario_label(motion, env, rec.pace_bpm) if motion and env and rec.pace_bpm else None
    return {"recording": rec.name, "kind": rec.kind, "group": rec.group, "motion": motion,
            "environment": env, "pace_bpm": rec.pace_bpm, "scenario": scen,
            "scenario_id": _paper.scenario_id(motion, env) if motion and env else None}


def score_dataset(root, *, ways=DEFAULT_WAYS, kinds=("scenario",), keep_errors=("authors",),
                  executor=None, progress=True, work=None, truth=False):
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
    executor : None, "serial", int or concurrent.futures.Executor
        Where to run the calibration and the per-recording jobs (:mod:`xrlab.analysis.jobs`:
        default a local process pool; ``"serial"`` in this process; an int, that many local
        processes; a ``dask.distributed`` client's ``get_executor()``, a cluster whose workers
        read the dataset at the same path). The scores are identical whatever the executor (to the bit on one
        machine: every job runs on one BLAS thread, :func:`xrlab.analysis.jobs.one_native_thread`).
    progress : bool
        A progress bar over recordings (:func:`xrlab.analysis.jobs.map_jobs`).
    work : path, optional
        Folder for caches and derived files (default :func:`xrlab.config.cache_dir`); refused
        when it is a file or cannot be written.
    truth : bool, "extrinsics" or "offsets"
        ``True``: score a simulated dataset with the simulator's truth instead of what xrlab
        estimates: each recording's extrinsics and clock offsets from its own ``truth.json``
        (:func:`xrlab.analysis.extrinsics.truth_extrinsics`): the full extrinsic
        ``T_marker_device_rh_axes`` for the sound way, its lever arm in place of the
        translation-only and the grid ones for the authors' ways, ORB3's body rotation from the
        RealSense truth (from the estimated calibration where a truth has none; the entry's
        ``method`` and ``log.attrs["calibration"]["orb3"]`` say which), and every device's true
        offset applied in every way (the sound way estimates none; the authors' ways, which match
        the recorded clocks with offset 0, match with the true offset). ``"extrinsics"``: the true
        extrinsics, the clocks as without the truth; ``"offsets"``: the estimated calibration, the
        true clock offsets (so the two parts can be told apart). Refused (an
        :class:`~xrlab.errors.XrlabError` naming them) when a recording to score has no
        ``truth.json``.

    Returns
    -------
    StudyResult
        Its frames' ``attrs["not_scored"]`` name every recording/device that could not be
        scored, with why; ``log.attrs["calibration"]`` names the calibration used.
    """
    root = Path(checks.path(root, "root"))
    _check_ways(ways)  # before any work
    _check_truth(truth)
    if work is not None:
        work = _cache.work_dir(work, option="work=")
    _check_root(root)
    extrinsics, source, where = _calibration(root, kinds, truth=truth, executor=executor, progress=progress,
                                             work=work)
    res = _score(root, extrinsics, ways=ways, kinds=kinds, keep_errors=keep_errors, executor=executor,
                 progress=progress, truth=truth)
    res.log.attrs["calibration"] = {"source": source, "path": where, **_orb3_note(extrinsics, truth)}
    return res


def _orb3_note(extrinsics, truth):
    """With the truth, ``{"orb3": where ORB3's extrinsic came from}`` (truth.json, or the estimated
    calibration where a truth has no RealSense rotation), counted over the recordings."""
    if truth is False or truth == "offsets":
        return {}
    methods = [e["ORB3"].info.get("method", "") for e in extrinsics.values() if "ORB3" in e]
    n_est = sum(m.startswith("estimated") for m in methods)
    what = "realsense T_marker_body, orb_time_offset_s" if truth is True else "realsense T_marker_body"
    return {"orb3": f"truth.json ({what}) in {len(methods) - n_est} recordings"
                    + (f", the estimated calibration's rotation in {n_est} (no RealSense truth)" if n_est else "")}


def _calibration(root, kinds, *, truth, executor, progress, work):
    """``(extrinsics, source, path)``: the dataset's calibration (:func:`ensure_calibration`), or with
    ``truth`` ``{recording name: its truth extrinsics}`` (:func:`_truth_calibrations`)."""
    if truth is False:
        extrinsics, source = ensure_calibration(root, executor=executor, progress=progress, work=work)
        return extrinsics, source, str(calibration_path(root, work=work))
    out = _truth_calibrations(root, kinds, truth, executor=executor, progress=progress, work=work)
    return out, TRUTH_PARTS[truth], None


#: what each ``truth`` of :func:`score_dataset` takes from the simulator's truth.json
TRUTH_PARTS = {True: TRUTH_SOURCE,
               "extrinsics": "the simulator's truth.json of each recording: true extrinsics, clocks as estimated",
               "offsets": "the dataset's calibration, with the true clock offsets of each recording's truth.json"}


def _truth_calibrations(root, kinds, truth, *, executor, progress, work):
    """``{recording name: {device: DeviceExtrinsics}}`` for the recordings of ``kinds``: their
    :func:`truth_extrinsics` (the dataset's estimated ORB3 entry standing in where a truth has no
    RealSense rotation), without its offsets for ``truth="extrinsics"``, its offsets on the
    dataset's calibration for ``truth="offsets"``; refuses a dataset whose recordings to score
    lack a ``truth.json``."""
    from dataclasses import replace

    recs = [r for r in _io.discover(root) if r.kind in kinds]
    missing = [r.name for r in recs if r.truth is None]
    if missing:
        raise XrlabError(f"{root}: scoring with the truth (truth=True) needs the simulator's truth.json in every "
                         f"recording scored; {len(missing)} of {len(recs)} have none ({', '.join(missing[:5])}"
                         f"{', ...' if len(missing) > 5 else ''}): a dataset xrlab simulate wrote has them; "
                         "score this one with truth=False")
    out = {r.name: truth_extrinsics(r.truth) for r in recs}
    estimated = None
    if truth == "offsets" or any("ORB3" in r.device_files and "ORB3" not in out[r.name] for r in recs):
        estimated, _ = ensure_calibration(root, executor=executor, progress=progress, work=work)
        out = {r.name: truth_extrinsics(r.truth, estimated=estimated) for r in recs}
    if truth == "extrinsics":
        return {n: {d: replace(e, time_offset_s=0.0) for d, e in ext.items()} for n, ext in out.items()}
    if truth == "offsets":
        return {n: {d: replace(e, time_offset_s=ext[d].time_offset_s) for d, e in estimated.items() if d in ext}
                for n, ext in out.items()}
    return out


def _check_truth(truth):
    if not (isinstance(truth, bool) or truth in ("extrinsics", "offsets")):  # a string "False" would be truthy
        raise ArgumentError("truth", f"must be True, False, 'extrinsics' or 'offsets', got {truth!r}")


def _check_ways(ways):
    if isinstance(ways, str) or not ways:
        raise ArgumentError("ways", f"must be a non-empty sequence of {tuple(WAYS)}, e.g. ('authors',); got {ways!r}")
    for w in ways:
        checks.choice(w, "ways", tuple(WAYS))


def _check_root(root):
    if not Path(root).is_dir():
        raise XrlabError(f"{root}: dataset root is not a folder; set XRLAB_DATA or generate one with "
                         "`xrlab simulate --out DIR`")


def _score(root, extrinsics, *, ways, kinds, keep_errors, executor, progress, truth=False):
    """:func:`score_dataset` with the calibration given (with ``truth``, one per recording name)."""
    found = _io.discover(root)
    recs = [r for r in found if r.kind in kinds]
    if not recs:
        raise XrlabError(f"{root}: no {'/'.join(kinds)} recordings found (expected folders like "
                         "S1_Rotation_Featurerich_50/data0/); generate one with `xrlab simulate --out DIR`")
    settings = tuple(WAYS[w] for w in ways)
    true_offsets = truth is True or truth == "offsets"  # the entries' time_offset_s are the truth's: no estimate
    jobs = [(r, extrinsics if truth is False else extrinsics[r.name], settings, tuple(keep_errors), true_offsets)
            for r in recs]
    results = map_jobs(_score_job, jobs, executor=executor, progress=progress, desc="scoring")
    return _study_result(recs, results, lambda logs: _not_scored(found, kinds, logs))


def _study_result(recs, results, omissions):
    """The :class:`StudyResult` of per-recording results, every frame's ``attrs["not_scored"]``
    set to ``omissions(log rows)``."""
    scores, errors, logs = _assemble(recs, results)
    not_scored = omissions(logs)
    cleaned = _cleaned(logs)
    result = StudyResult(scores, errors, pd.DataFrame(logs))
    for df in (result.scores, result.errors, result.log):
        df.attrs["not_scored"] = [dict(e) for e in not_scored]
        df.attrs["cleaned"] = [dict(e) for e in cleaned]
    return result


def _assemble(recs, results):
    """The tidy ``scores`` and ``errors`` frames and the log rows from per-recording results
    (:func:`score_devices`' triples, in the order of ``recs``)."""
    score_frames, error_frames, logs = [], [], []
    for rec, (rows, errs, log) in zip(recs, results):
        meta = recording_meta(rec)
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
    return scores, errors, logs


# --------------------------------------------------------------------------- cached scoring
def _cache_args(ways, kinds, keep_errors, truth=False):
    """The arguments that shape a study entry, as JSON values (what the entry's stamp holds after
    a round trip through JSON, so that the comparison with a stored stamp is exact): the ways by
    name with every field of their settings (``dataclasses.asdict``, whatever fields
    :class:`ScoringSettings` has), the kinds, the ways whose errors are kept and whether the
    truth was scored with."""
    import json
    from dataclasses import asdict

    _check_ways(ways)
    _check_truth(truth)
    doc = {"ways": [[w, asdict(WAYS[w])] for w in ways], "kinds": list(kinds), "keep_errors": list(keep_errors),
           "truth": truth}
    return json.loads(json.dumps(doc, default=str))


def load_or_score(root, *, ways=DEFAULT_WAYS, kinds=("scenario",), keep_errors=("authors",),
                  executor=None, progress=True, refresh=False, work=None, truth=False):
    """:func:`score_dataset`, cached so that several notebooks (and ``xrlab study``) share it.

    The entry lives in the cache folder (``work``, else :func:`xrlab.config.cache_dir`), never
    in the dataset, as data only (``.npz`` read without pickle; :mod:`xrlab.analysis.cache`). It is keyed
    on the dataset's absolute path and the arguments (``ways``, with every field of each way's
    :class:`ScoringSettings` as :data:`WAYS` holds it at the call, so a changed ``WAYS["authors"]``
    is scored again; ``kinds``; ``keep_errors``; ``truth``) and is valid while the dataset's files (paths, sizes and modification times), the calibration
    used and the whole xrlab source (:func:`xrlab.analysis.cache.package_hash`) are unchanged; otherwise,
    or when it cannot be read, the dataset is scored again and the entry replaced. The file is
    written atomically, so concurrent notebooks never read a half-written one; an unwritable
    cache folder gives one :class:`~xrlab.errors.CacheWarning` and the result is returned uncached.
    Old ``<root>/.xrlab-cache/*.pkl`` entries are never opened.

    Parameters
    ----------
    root : path
        Dataset root.
    ways, kinds, keep_errors, executor, progress, work, truth
        As for :func:`score_dataset` (with ``truth``, the calibration in the stamp is the truth's).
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
    args = _cache_args(ways, kinds, keep_errors, truth)  # checks the ways before any work
    if work is not None:
        work = _cache.work_dir(work, option="work=")
    _check_root(root)
    # the calibration is part of the input: make sure it exists before fingerprinting
    extrinsics, source, cal_path = _calibration(root, kinds, truth=truth, executor=executor, progress=progress,
                                                work=work)
    where = str(root.resolve())
    path = _cache.entry_path("study", {"root": where, "args": args}, ".npz", work=work)
    fingerprint, n_files = _cache.tree_fingerprint(root)
    docs = (calibration_doc(extrinsics, source) if truth is False
            else {name: calibration_doc(e, source) for name, e in sorted(extrinsics.items())})
    cal = hashlib.sha256(json.dumps(docs, sort_keys=True).encode()).hexdigest()[:16]
    stamp = {"format": _cache.FORMAT, "root": where, "args": args, "data": fingerprint, "calibration": cal,
             "code": _cache.package_hash()}
    calibration = {"source": source, "path": cal_path, **_orb3_note(extrinsics, truth)}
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
                    progress=progress, truth=truth)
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
    """Per-scenario values (16 scenarios x device x metric), the authors' group rule for their ways.

    Where the way's ``s2_overwrites_s1`` (``authors``, ``authors_fixed``): S1 values written
    first, then S2 overwrites devices present in both (so AVP and ORB3 come from S2, as in their
    notebook). Otherwise (``sound``, or a way not in :data:`WAYS`): the mean over both groups.

    Returns a DataFrame ``device motion environment pace_bpm scenario_id scenario metric value_cm way statistic``;
    its ``attrs["not_scored"]`` lists the omissions of ``scores`` that concern this way.
    """
    df = _select(scores, way, statistic)
    keys = ["device", "motion", "environment", "pace_bpm", "scenario_id", "scenario", "metric"]
    if way in WAYS and WAYS[way].s2_overwrites_s1:
        df = df.sort_values("group").drop_duplicates(keys, keep="last")  # S2 overwrites S1
        out = df[keys + ["value_cm"]]
    else:
        out = df.groupby(keys, as_index=False, observed=True)["value_cm"].mean()
    out = out.assign(way=way, statistic=statistic).reset_index(drop=True)
    out.attrs = _table_attrs(scores, way)
    return out


def _table_attrs(scores, way):
    """A table's ``attrs``: the ``not_scored`` and ``cleaned`` entries of ``scores`` for ``way``."""
    return {"not_scored": _omissions_of(scores, way),
            "cleaned": [dict(e) for e in scores.attrs.get("cleaned", []) if e.get("way") == way]}
def way_differences(scores, *, ways=("authors", "authors_fixed"), statistic="mean"):
    """Every recording x device x metric value of two ways side by side (the scenario recordings).

    Parameters
    ----------
    scores : pandas.DataFrame
        A scores frame holding both ways.
    ways : (str, str)
        ``(a, b)``; ``change_pct`` is a relative to b.
    statistic : str

    Returns
    -------
    pandas.DataFrame
        ``recording group scenario device metric statistic value_cm_<a> value_cm_<b> change_pct``
        (``100 (a / b - 1)``) and ``ways`` (``"a vs b"``), in recording, device, metric order.
    """
    if isinstance(ways, str) or len(ways) != 2:
        raise ArgumentError("ways", f"must be two way names, e.g. ('authors', 'authors_fixed'); got {ways!r}")
    a, b = ways
    keys = ["recording", "group", "scenario", "device", "metric"]
    sides = [_select(scores, w, statistic)[keys + ["value_cm"]].rename(columns={"value_cm": f"value_cm_{w}"})
             for w in (a, b)]
    out = sides[0].merge(sides[1], on=keys, how="outer").sort_values(["recording", "device", "metric"])
    out = out.reset_index(drop=True)
    out["change_pct"] = 100.0 * (out[f"value_cm_{a}"] / out[f"value_cm_{b}"] - 1.0)
    return out.assign(statistic=statistic, ways=f"{a} vs {b}")


def _omissions_of(scores, way):
    """The ``not_scored`` entries of a scores frame that concern ``way`` (or every way)."""
    return [dict(e) for e in scores.attrs.get("not_scored", []) if e.get("way") in (way, None)]


def overall_table(scores, *, way="authors", statistic="mean", ci=False, n_boot=2000, seed=0):
    """Mean over the 16 per-scenario values per device and metric, and % of AVP (the paper's table).

    With ``ci=True`` adds a percentile bootstrap 95 % interval over scenarios (``ci_low_cm``,
    ``ci_high_cm``; :func:`xrlab.analysis.stats.bootstrap_ci`) and ``no_interval``: why a row has
    none (``""`` when it has one): a device scored in fewer than two scenarios, or with a scenario
    value missing, gets NaN, never a zero-width interval. The interval treats the scenarios as
    independent draws; over 16 it holds the mean 0.89-0.93 of the time, not 0.95, and far less
    over fewer (0.47-0.50 over 2, 0.69-0.75 over 3: measured in ``bootstrap_ci``'s Notes).
    ``n_scenarios`` counts the scenarios a device was scored in, and ``attrs["not_scored"]``
    lists what could not be scored (see :class:`StudyResult`).
    """
    sc = scenario_table(scores, way=way, statistic=statistic)
    g = sc.groupby(["device", "metric"], observed=True)["value_cm"]
    out = g.mean().rename("value_cm").reset_index()
    out["n_scenarios"] = g.size().to_numpy()
    if ci:
        rng = np.random.default_rng(seed)  # one stream over the groups, in groupby order
        lo, hi, why = [], [], []
        for (_d, _m), v in g:
            v = v.to_numpy(np.float64)
            if np.isfinite(v).all():
                b = bootstrap_ci(v, np.mean, n_boot=n_boot, alpha=0.05, seed=rng)
                lo.append(b.ci_low)
                hi.append(b.ci_high)
                why.append(f"over scenarios: {b.no_interval}" if b.no_interval else "")
            else:  # no interval with a missing scenario value; draw as many as for a full one
                rng.integers(0, len(v), size=(n_boot, len(v)))
                lo.append(np.nan)
                hi.append(np.nan)
                why.append(f"{int((~np.isfinite(v)).sum())} of {len(v)} scenario values missing")
        out["ci_low_cm"], out["ci_high_cm"], out["no_interval"] = lo, hi, why
    avp = out[out["device"] == "AVP"].set_index("metric")["value_cm"]
    out["pct_of_avp"] = 100.0 * out["value_cm"] / out["metric"].map(avp)
    order = {d: i for i, d in enumerate(_paper.DEVICES)}
    out = out.sort_values(["metric", "device"], key=lambda s: s.map(order) if s.name == "device" else s)
    out = out.assign(way=way, statistic=statistic).reset_index(drop=True)
    out.attrs = _table_attrs(scores, way)
    return out


def factor_changes(scores, factor, *, way="authors", statistic="mean"):
    """Per device x condition, the % change from one level of ``factor`` to the other.

    ``factor="pace"``: 50 -> 75 BPM per (motion, environment); ``factor="environment"``:
    feature-rich -> featureless per (motion, pace). Columns ``device metric <condition keys>
    from_cm to_cm change_pct increased``; ``increased`` is NA (nullable boolean) where one of the
    two levels was not recorded.

    ``scores`` may also be a per-scenario table (:func:`scenario_table`'s output, or
    :func:`xrlab.analysis.paper.per_scenario_table`), used as it is (``way`` is then None in the
    output), so the paper's changes come from the same code as the run's.
    """
    sc = _per_scenario(scores, way, statistic)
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


def _per_scenario(scores, way, statistic):
    """``scores`` itself when it is already a per-scenario table (a ``value_cm`` column and no
    ``value_m``: :func:`scenario_table`'s output, :func:`xrlab.analysis.paper.per_scenario_table`),
    else its :func:`scenario_table`."""
    if "value_m" not in scores.columns and "value_cm" in scores.columns:
        return scores
    return scenario_table(scores, way=way, statistic=statistic)


def effect_counts(scores, factor, *, way="authors", statistic="mean", value="value_cm"):
    """Count the device x condition cells where the harder condition has the larger error
    (the paper: 40/48 for pace, 28/48 RPE and 31/48 APE for environment,
    :data:`xrlab.analysis.paper.QUOTED_COUNTS`).

    Parameters
    ----------
    scores : pandas.DataFrame
        A scores frame (its :func:`scenario_table` for ``way``/``statistic`` is counted) or a
        per-scenario table (:func:`scenario_table`'s output, or
        :func:`xrlab.analysis.paper.per_scenario_table`), so that the paper's counts and a run's
        come from the same code.
    factor : {"pace", "environment"}
        ``"pace"`` compares the fastest pace to the slowest (75 vs 50 BPM) with device, motion
        and environment held fixed; ``"environment"`` compares Featureless to Feature-rich with
        device, motion and pace held fixed.

    Returns
    -------
    pandas.DataFrame
        One row per metric (in the table's order): ``factor, comparison, metric, n_higher,
        n_cells, way``; cells where either side is missing are not counted in ``n_cells``;
        ``way`` is None when ``scores`` was already a per-scenario table.
    """
    df = _per_scenario(scores, way, statistic)
    label = None if df is scores else way
    missing = [c for c in ("device", "motion", "environment", "pace_bpm", "metric", value) if c not in df.columns]
    if missing:
        raise XrlabError(f"effect_counts: missing column(s) {', '.join(missing)}; have {', '.join(map(str, df.columns))}")
    if factor == "pace":
        col, hold = "pace_bpm", ["device", "motion", "environment"]
        paces = sorted(pd.unique(df["pace_bpm"]))
        if len(paces) < 2:
            raise XrlabError(f"effect_counts: need two paces, have {paces}")
        hi, lo = paces[-1], paces[0]
        comparison = f"{hi} BPM > {lo} BPM"
    elif factor == "environment":
        col, hold = "environment", ["device", "motion", "pace_bpm"]
        hi, lo = "Featureless", "Feature-rich"
        comparison = "Featureless > Feature-rich"
    else:
        raise XrlabError(f"factor must be 'pace' or 'environment', not {factor!r}")
    rows = []
    for metric, g in df.groupby("metric", sort=False, observed=True):
        wide = g.pivot_table(index=hold, columns=col, values=value, aggfunc="mean")
        if hi not in wide.columns or lo not in wide.columns:
            raise XrlabError(f"effect_counts: {col} values {hi!r} and {lo!r} both needed, have {list(wide.columns)}")
        ok = wide[hi].notna() & wide[lo].notna()
        rows.append({"factor": factor, "comparison": comparison, "metric": metric,
                     "n_higher": int((wide[hi] > wide[lo])[ok].sum()), "n_cells": int(ok.sum()), "way": label})
    return pd.DataFrame(rows)


def qualitative_checks(scores, *, way="authors", statistic="mean"):
    """The paper's qualitative findings, checked on a run: ``check, value, target, ok, way`` (``way``
    None when ``scores`` was already a per-scenario table).

    ``scores``: a scores frame or a per-scenario table (as :func:`effect_counts`; on the paper's
    own :func:`xrlab.analysis.paper.per_scenario_table` every check passes).

    - pace: 75 BPM > 50 BPM in >= 3/4 of the device x condition cells (RPE and APE; paper 40/48);
    - environment: featureless hurts the two-camera devices most -- the featureless/feature-rich
      ratio of the mean APE is largest for XR2U, and of the mean RPE for a two-camera device
      (XR2U or ORB3); on the paper's numbers XR2U APE 1.33x, ORB3 RPE 1.16x;
    - rotation has the lowest mean APE of the four motions for every device;
    - the overall RPE and APE rankings (means over the per-scenario values) equal the paper's.
    """
    st = _per_scenario(scores, way, statistic)
    rows = []
    for c in effect_counts(st, "pace").set_index("metric").loc[["RPE", "APE"]].reset_index().itertuples():
        rows.append(dict(check=f"pace: 75 > 50 BPM cells ({c.metric})", value=f"{c.n_higher}/{c.n_cells}",
                         target=f">= {int(np.ceil(0.75 * c.n_cells))}/{c.n_cells} (paper 40/48)",
                         ok=c.n_higher >= 0.75 * c.n_cells))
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
    pov = _paper.overall_cm()
    for metric in ("RPE", "APE"):
        run_rank = ov[ov.metric == metric].sort_values("value_cm").device.tolist()
        pap_rank = [d for d in pov[pov.metric == metric].sort_values("value_cm").device if d in run_rank]
        rows.append(dict(check=f"ranking {metric}", value=" < ".join(run_rank), target=" < ".join(pap_rank),
                         ok=run_rank == pap_rank))
    return pd.DataFrame(rows).assign(way=None if st is scores else way)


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
