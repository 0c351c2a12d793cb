"""The authors' own evaluation rules, as their code runs them, bugs included (``way="authors"``).

Behaviour read from their repository (reference-testbed.md §3.1, §3.2, §3.6), reimplemented here
on xrlab's trajectories; every rule and bug is named in the docstrings below and in
``docs/reference-testbed.md`` §3.7, with which xrlab reproduces in ``authors`` and fixes in
``authors_fixed`` (:data:`xrlab.analysis.study.WAYS`).

Ground-truth cleaning (``software/calibration/utils.py``):

- :func:`drop_non_increasing` -- ``check_monotionic_increaseing``;
- :func:`drop_fast_steps` -- ``check_gt_abnormal_traj`` (2.75 m/s in their calibration
  notebook, its default 6 m/s for evaluation).

ORB-SLAM3's piecewise alignment (``software/analysis/poseEvaluation.py``):

- :func:`find_align_regions` -- ``PoseErrorEvaluator.find_align_regions``;
- :func:`align_regions_sim3` -- the alignment half of ``PoseErrorEvaluator.load_trajectory``.

Units: seconds, metres, m/s. Speeds are evo's: ``|p[i+1] - p[i]| / (t[i+1] - t[i])`` for the
step ``i -> i+1``; a step whose time does not increase is refused, as evo's ``calc_speed`` refuses it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from xrlab.core import checks
from xrlab.core.align import AlignmentResult
from xrlab.core.associate import associate
from xrlab.core.rotations import umeyama
from xrlab.core.trajectory import FILE_ORDER_KEY, REPEATED_TIMESTAMPS_KEY, Trajectory
from xrlab.errors import AlignmentError, ArgumentError, XrlabError

__all__ = [
    "CALIBRATION_SPEED_MPS",
    "EVALUATION_SPEED_MPS",
    "JUMP_SPEED_MPS",
    "AlignRegions",
    "drop_non_increasing",
    "drop_fast_steps",
    "find_align_regions",
    "align_regions_sim3",
]

#: ``check_gt_abnormal_traj`` threshold in their calibration notebook (m/s)
CALIBRATION_SPEED_MPS = 2.75
#: ``check_gt_abnormal_traj``'s default threshold, for evaluation (m/s)
EVALUATION_SPEED_MPS = 6.0
#: ``find_align_regions``' relocalisation threshold (m/s)
JUMP_SPEED_MPS = 3.0
#: ``find_align_regions``' ``rescale_threshold`` (poses): an auxiliary cut every this many poses
RESCALE_THRESHOLD = 5_000_000


def _order_meta(meta, t):
    """``meta`` without the ordering flags, plus the one ``t`` needs (repeats only: rule 1 can leave some)."""
    out = {k: v for k, v in meta.items() if k not in (FILE_ORDER_KEY, REPEATED_TIMESTAMPS_KEY)}
    d = np.diff(t)
    if np.any(d < 0):
        out[FILE_ORDER_KEY] = True
    elif np.any(d == 0):
        out[REPEATED_TIMESTAMPS_KEY] = True
    return out


def _evo_speeds(t, p, what):
    dt = np.diff(t)
    if np.any(dt <= 0):
        k = int(np.argmax(dt <= 0))
        raise XrlabError(f"{what}: time does not increase from pose {k} to {k + 1} (t = {t[k]!r}, {t[k + 1]!r}): "
                         "the authors' speed rule (evo's calc_speed) refuses it")
    return np.linalg.norm(np.diff(p, axis=0), axis=1) / dt


def drop_non_increasing(traj):
    """``utils.check_monotionic_increaseing``: delete pose ``i`` wherever ``t[i] >= t[i+1]``, then,
    repeatedly until none is left, wherever ``t[i] > t[i+1]``.

    Their rule as it runs: the first pass deletes the *first* of two equal stamps (keeping the
    later row) and the row *before* a step back in time; the later passes test ``>`` only, so a
    repeat that a deletion brings together is kept. xrlab's readers sort and drop repeats
    themselves (keeping the first) before this rule sees a file, so on a file with unsorted or
    repeated stamps the rows kept differ from theirs (the reader's load report counts them).

    Parameters
    ----------
    traj : Trajectory
        In any time order (``meta["file_order"]``).

    Returns
    -------
    traj : Trajectory
        The rows kept, in file order (``meta`` says when stamps repeat).
    n_deleted : int
        Rows deleted (their ``total_non_monotonic_rows``).
    """
    t = checks.trajectory(traj, "traj").timestamps
    keep = np.arange(len(t))
    bad = np.flatnonzero(~(t[:-1] < t[1:]))
    n_deleted = 0
    while bad.size:
        keep = np.delete(keep, bad)
        n_deleted += int(bad.size)
        tk = t[keep]
        bad = np.flatnonzero(~(tk[:-1] <= tk[1:]))
    if not n_deleted:
        return traj, 0
    return traj.take(keep, meta=_order_meta(traj.meta, t[keep])), n_deleted


def drop_fast_steps(traj, speed_threshold=EVALUATION_SPEED_MPS):
    """``utils.check_gt_abnormal_traj``: delete the poses around steps of ``speed >= speed_threshold``
    until none is left.

    Their rule: with ``k`` the flagged steps (``i -> i+1``), delete the sorted union of ``k - 1``,
    ``k`` and ``k + 1`` without its smallest and its largest element (``np.unique(...)[1:-1]``),
    and test again. One fast step ``i`` deletes pose ``i`` only (not the pose it jumped to), so a
    permanent jump of ``d`` metres (a re-registered body) eats the poses before it, pass after
    pass, until the step across the gap is slower than the threshold (``d / threshold`` seconds
    of them); a one-pose glitch (fast steps ``k-1`` and ``k``) deletes poses ``k-1`` and ``k``,
    the good one before it included; far-apart steps ``i < j`` delete ``i, i+1, ..., j-1, j``
    (the union loses only its two ends); a glitch that lasts ``m`` poses (a marker dropout) is
    eaten from both ends, pass after pass.

    Parameters
    ----------
    traj : Trajectory
        Ground truth (the marker body's poses, as their calibration notebook cleans them).
    speed_threshold : float
        m/s (theirs: :data:`CALIBRATION_SPEED_MPS` in calibration, :data:`EVALUATION_SPEED_MPS` by default).

    Returns
    -------
    traj : Trajectory
    n_flagged : int
        Flagged steps summed over the passes (their ``total_abnormal_step_rows``).
    n_deleted : int
        Poses deleted.

    Raises
    ------
    XrlabError
        A step whose time does not increase (evo's ``speeds`` refuse it; clean with
        :func:`drop_non_increasing` first, as they do).
    """
    checks.trajectory(traj, "traj")
    speed_threshold = checks.number(speed_threshold, "speed_threshold (m/s)", low=0, low_open=True)
    t, p = traj.timestamps, traj.positions
    keep = np.arange(len(t))
    what = f"trajectory {traj.name!r}"
    bad = np.flatnonzero(_evo_speeds(t, p, what) >= speed_threshold) if len(t) > 1 else np.zeros(0, int)
    n_flagged = n_deleted = 0
    while bad.size:
        rows = np.unique(np.concatenate([bad, bad - 1, bad + 1]))[1:-1]
        keep = np.delete(keep, rows)
        n_flagged += int(bad.size)
        n_deleted += int(rows.size)
        tk, pk = t[keep], p[keep]
        bad = np.flatnonzero(_evo_speeds(tk, pk, what) >= speed_threshold) if len(tk) > 1 else np.zeros(0, int)
    if not n_deleted:
        return traj, n_flagged, 0
    return traj.take(keep, meta=_order_meta(traj.meta, t[keep])), n_flagged, n_deleted


@dataclass(frozen=True)
class AlignRegions:
    """What :func:`find_align_regions` found (pose indices into the estimate).

    Attributes
    ----------
    align_regions : list of (int, int)
        ``[start, stop)`` pose ranges aligned separately (pose ``stop`` is not in the region,
        so the last pose of the trajectory is in none).
    lost_regions : list of (int, int)
        Runs of zero-speed steps kept as lost (first and last step index, ``end - start > 1``).
    shift_checkpoints : ndarray of int
        Steps faster than the jump speed (relocalisation).
    aux_checkpoints : list of int
        Cuts every :data:`RESCALE_THRESHOLD` poses (none below 5 million poses).
    dropped_final_lost_run : (int, int) or None
        The last run of zero-speed steps, which their loop never appends (and so never treats
        as lost), when it would have qualified.
    """

    align_regions: list
    lost_regions: list
    shift_checkpoints: np.ndarray
    aux_checkpoints: list
    dropped_final_lost_run: tuple | None


def _lost_runs(speeds):
    zero = np.flatnonzero(speeds == 0.0)
    lost, final = [], None
    if len(zero):
        start = end = int(zero[0])
        for num in zero[1:]:
            num = int(num)
            if num == end + 1:
                end = num
            else:
                if end - start > 1:
                    lost.append((start, end))
                start = end = num
        if end - start > 1:  # their loop ends here without appending the run in progress
            final = (start, end)
    return lost, final


def find_align_regions(est, *, jump_speed=JUMP_SPEED_MPS, rescale_threshold=RESCALE_THRESHOLD):
    """``PoseErrorEvaluator.find_align_regions``: where the authors cut ORB-SLAM3's trajectory.

    Their rules, as their code runs them:

    1. lost run: consecutive steps with ``speed == 0.0`` exactly, kept if ``end - start > 1``
       (at least three steps); the last run is never appended (**final lost run dropped**);
    2. shift checkpoint: every step with ``speed > jump_speed`` (3 m/s);
    3. checkpoints = {0, N-1} + the lost runs' first and last steps + the shift steps, sorted,
       plus an auxiliary cut every ``rescale_threshold`` poses;
    4. regions ``[start, next)`` between consecutive checkpoints; where two checkpoints are
       adjacent (``next - start <= 1``) no region is made: a lost checkpoint followed by a
       shift moves the start to the shift, otherwise the start stays (so a region may begin
       a step early). Regions are half-open, so **the last pose is in no region**.

    Parameters
    ----------
    est : Trajectory
        ORB-SLAM3's trajectory as read (``xr/ORB_traj.csv``), not associated.
    jump_speed : float
        m/s.
    rescale_threshold : int
        Poses.

    Returns
    -------
    AlignRegions
    """
    checks.trajectory(est, "est")
    jump_speed = checks.number(jump_speed, "jump_speed (m/s)", low=0, low_open=True)
    rescale_threshold = checks.integer(rescale_threshold, "rescale_threshold (poses)", low=1)
    n = len(est)
    if n == 0:
        raise ArgumentError("est", "is empty: no regions to find")
    speeds = _evo_speeds(est.timestamps, est.positions, f"trajectory {est.name!r}") if n > 1 else np.zeros(0)
    lost, final = _lost_runs(speeds)
    shift = np.flatnonzero(speeds > jump_speed)
    lost_cp = [c for run in lost for c in run]
    checkpoints = sorted({0, n - 1, *lost_cp, *(int(s) for s in shift)})
    aux, last = [], checkpoints[0]
    for cp in checkpoints[1:]:
        while cp - last > rescale_threshold:
            last += rescale_threshold
            aux.append(last)
        last = cp
    checkpoints = sorted(set(checkpoints) | set(aux))
    lost_set, shift_set = set(lost_cp), {int(s) for s in shift}
    regions, start = [], checkpoints[0]
    for cp in checkpoints[1:]:
        if cp - start <= 1:
            if start in lost_set and cp in shift_set:
                start = cp
        else:
            regions.append((start, cp))
            start = cp
    return AlignRegions(regions, lost, shift, aux, final)


def _fit_region(ref, sub, max_diff):
    """One region: associate with the whole reference, Sim(3) fit with evo's rank test.
    Returns ``(poses to merge, status, reason, scale)``."""
    r, e = associate(ref, sub, max_diff=max_diff)  # no match: their load_trajectory fails too
    try:
        R, t, c = umeyama(e.positions, r.positions, with_scale=True, rank_test="evo")
    except AlignmentError as exc:
        # their except branch: the region's ground truth is appended in its place (zero error)
        r2, _ = associate(ref, e, max_diff=max_diff)
        return r2, "replaced_by_truth", f"Sim(3) fit failed ({exc}); its ground truth scored instead", np.nan
    return AlignmentResult("sim3", R, t, float(c), len(e), np.nan).apply(e), "aligned", "", float(c)


def align_regions_sim3(ref, est, *, max_diff=0.05, jump_speed=JUMP_SPEED_MPS):
    """ORB-SLAM3's piecewise Sim(3) alignment as ``PoseErrorEvaluator.load_trajectory`` does it,
    bugs included; returns the pair their metrics score.

    For each region of :func:`find_align_regions` (on the raw estimate):

    1. **boundary copies**: the region's first pose is overwritten by its second, its last by
       its last but one (position and orientation; their slices are numpy views, so the source
       trajectory is overwritten too -- which changes nothing here, as regions do not overlap);
    2. fresh association with the *whole* reference (nearest time within ``max_diff``);
    3. Umeyama Sim(3) (scale corrected) with evo's degeneracy test only, so **regions of 5-9
       poses are fitted** (after the boundary copies a region needs 5 poses for 3 distinct
       points);
    4. **a failed fit is replaced by the ground truth**: the reference poses matched to the
       region are appended instead, and score zero error.

    The pieces are merged sorted by time (evo's ``trajectory.merge``) and associated again with
    the whole reference. With no region at all (fewer than three poses) the estimate is
    associated unaligned, as in their ``else`` branch.

    Parameters
    ----------
    ref : Trajectory
        ORB3's ground truth (``gt/gt_ORB.csv``), as read.
    est : Trajectory
        ORB-SLAM3's trajectory (``xr/ORB_traj.csv``), as read, not associated.
    max_diff : float
        Association tolerance, seconds (theirs: 0.05).
    jump_speed : float
        m/s (theirs: 3).

    Returns
    -------
    ref_matched, est_aligned : Trajectory
        Associated, equal length: what their APE and RPE are computed on.
    regions : pandas.DataFrame
        One row per region: ``region start_idx stop_idx n_poses t_start t_end n_matched status
        reason scale`` (``stop_idx`` exclusive; ``status`` ``"aligned"`` or
        ``"replaced_by_truth"``), ``attrs`` holding ``lost_regions``, ``shift_checkpoints`` and
        ``dropped_final_lost_run``.

    Raises
    ------
    AssociationError
        A region with no reference pose within ``max_diff`` (their code stops there too).
    """
    import pandas as pd  # local import: the core runs on numpy/scipy; only this table needs pandas

    checks.trajectory(ref, "ref")
    max_diff = checks.number(max_diff, "max_diff (seconds)", low=0)
    found = find_align_regions(est, jump_speed=jump_speed)
    rows = []
    if not found.align_regions:
        r, e = associate(ref, est, max_diff=max_diff)
    else:
        p, q, t = est.positions.copy(), est.orientations.copy(), est.timestamps
        parts = []
        for k, (a, b) in enumerate(found.align_regions):
            # in their order (first, then last: a 2-pose region ends with both poses the second)
            p[a] = p[a + 1]
            p[b - 1] = p[b - 2]
            q[a] = q[a + 1]
            q[b - 1] = q[b - 2]
            sub = Trajectory(t[a:b], p[a:b], q[a:b], name=est.name, frame=est.frame)
            piece, status, reason, scale = _fit_region(ref, sub, max_diff)
            parts.append(piece)
            rows.append({"region": k, "start_idx": a, "stop_idx": b, "n_poses": b - a, "t_start": float(t[a]),
                         "t_end": float(t[b - 1]), "n_matched": len(piece), "status": status, "reason": reason,
                         "scale": scale})
        stamps = np.concatenate([x.timestamps for x in parts])
        order = stamps.argsort()  # evo's merge: numpy's default sort, ties in its order
        merged = Trajectory(stamps[order], np.concatenate([x.positions for x in parts])[order],
                            np.concatenate([x.orientations for x in parts])[order], name=est.name, frame=est.frame,
                            meta=_order_meta(est.meta, stamps[order]))
        r, e = associate(ref, merged, max_diff=max_diff)
    cols = ["region", "start_idx", "stop_idx", "n_poses", "t_start", "t_end", "n_matched", "status", "reason", "scale"]
    table = pd.DataFrame(rows, columns=cols)
    table.attrs = {"lost_regions": [list(x) for x in found.lost_regions],
                   "shift_checkpoints": found.shift_checkpoints.tolist(),
                   "dropped_final_lost_run": list(found.dropped_final_lost_run) if found.dropped_final_lost_run else None}
    return r, e, table
