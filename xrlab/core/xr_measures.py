"""XR measures beyond APE/RPE: static jitter, drift rate, tracking loss and recovery, and a
latency that varies over the recording.

- :func:`still_mask` finds where the **reference** is still (speed and angular speed below
  thresholds over a short window, for long enough).
- :func:`static_jitter`: RMS and peak-to-peak of the **device's** position and orientation in
  sliding windows over those still parts, as headset test rigs report it (the device's own
  poses: no alignment or extrinsic needed, and mocap noise is not added in).
- :func:`drift_rate`: how fast the error ``p_est - p_ref`` (and the rotation error) grows, per
  minute, separately over still and moving parts, with a block-bootstrap uncertainty.
- :func:`tracking_loss`: share of time lost and time to recover, from
  :func:`xrlab.core.align.segment_tracking` (frozen poses, tracker states, relocalisation jumps) plus
  gaps in the device's timestamps.
- :func:`frame_segments`: that segmentation split again wherever the trajectory changes
  coordinate frame (an Aria MPS ``graph_uid`` / ``session_uid`` change), the table
  :func:`~xrlab.core.align.align_piecewise` takes.
- :func:`windowed_latency`: :func:`xrlab.core.offset.estimate_time_offset` on windows of the
  recording: the whole-recording estimate is the constant clock offset, the per-window
  residual the part of the latency that varies.

Units: seconds, metres, degrees in results (radians inside); ``t_reference = t_device +
offset_s`` as in :mod:`xrlab.core.offset`. Pure numpy/scipy (``tracking_loss`` reads the
segmentation table :func:`~xrlab.core.align.segment_tracking` returns).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

import numpy as np

from xrlab.core.align import segment_tracking
from xrlab.core.offset import OffsetSearch, estimate_time_offset
from xrlab.errors import MeasureError
from xrlab.core.rotations import quat_angle_between
from xrlab.errors import SyncError

__all__ = [
    "STILL_MAX_SPEED",
    "STILL_MAX_ANGULAR_SPEED_DEG",
    "still_mask",
    "runs",
    "JitterResult",
    "static_jitter",
    "DriftRate",
    "drift_rate",
    "TrackingLoss",
    "tracking_loss",
    "FRAME_INDEX_COLUMN",
    "frame_segments",
    "LatencyWindows",
    "windowed_latency",
]


#: m/s: the reference is "still" below this speed. A rig (robot arm, tripod) holds a headset
#: still to mocap noise (< 1 mm/s over 0.5 s); a person holding the head still sways a few mm/s.
STILL_MAX_SPEED = 0.01
#: deg/s: ... and below this angular speed (a head held still turns about 1 deg/s)
STILL_MAX_ANGULAR_SPEED_DEG = 3.0


def _check_assoc(ref, est, what):
    if len(ref) != len(est):
        raise MeasureError(f"{what} needs associated trajectories of equal length: {ref.name!r} has {len(ref)} "
                           f"poses, {est.name!r} {len(est)}; run xrlab.core.associate.associate(ref, est) first")
    if len(ref) < 3:
        raise MeasureError(f"{what}: {len(ref)} poses, at least 3 are needed")


def runs(mask):
    """Inclusive index ranges ``(S, 2)`` of the runs of True in a boolean array."""
    m = np.asarray(mask, bool)
    e = np.diff(np.concatenate([[0], m.astype(np.int8), [0]]))
    return np.column_stack([np.flatnonzero(e == 1), np.flatnonzero(e == -1) - 1]).astype(np.int64)


def _rates(traj, window):
    """Speed (m/s) and angular speed (rad/s) of each pose across ``window`` seconds."""
    t = traj.timestamps
    n = len(t)
    dt = np.diff(t)
    med = float(np.median(dt[dt > 0])) if (dt > 0).any() else 1.0
    m = max(1, int(round(0.5 * window / med)))
    k = np.arange(n)
    lo, hi = np.clip(k - m, 0, n - 1), np.clip(k + m, 0, n - 1)
    span = np.where(t[hi] > t[lo], t[hi] - t[lo], np.inf)
    v = np.linalg.norm(traj.positions[hi] - traj.positions[lo], axis=1) / span
    w = quat_angle_between(traj.orientations[lo], traj.orientations[hi]) / span
    return v, w


def still_mask(ref, *, max_speed=STILL_MAX_SPEED, max_angular_speed_deg=STILL_MAX_ANGULAR_SPEED_DEG,
               window=0.5, min_duration=2.0):
    """Poses where ``ref`` is still: speed ``< max_speed`` m/s and angular speed
    ``< max_angular_speed_deg`` deg/s, both across ``window`` s, in runs of at least
    ``min_duration`` s. Returns a boolean array ``(N,)``."""
    if len(ref) < 3:
        return np.zeros(len(ref), bool)
    v, w = _rates(ref, window)
    m = (v < max_speed) & (w < np.deg2rad(max_angular_speed_deg))
    t = ref.timestamps
    for s, e in runs(m):
        if t[e] - t[s] < min_duration:
            m[s:e + 1] = False
    return m


# --------------------------------------------------------------------------- jitter
@dataclass(frozen=True, eq=False)
class JitterResult:
    """Static jitter of the device in sliding windows over still parts of the reference.

    Per window ``k``: ``t_start, t_end`` (s, reference clock of the associated pairs), ``n``
    poses, ``pos_rms_m`` = ``sqrt(mean |p - mean p|^2)`` (3-D), ``pos_p2p_m`` = the largest
    distance between two positions, ``ang_rms_deg`` = RMS angle from the window's mean
    orientation, ``ang_p2p_deg`` = the largest angle between two orientations.
    ``stats``: the median and max over windows of each, and ``n_windows``, ``still_s``.
    """

    t_start: np.ndarray
    t_end: np.ndarray
    n: np.ndarray
    pos_rms_m: np.ndarray
    pos_p2p_m: np.ndarray
    ang_rms_deg: np.ndarray
    ang_p2p_deg: np.ndarray
    info: dict = field(default_factory=dict)

    @property
    def stats(self):
        out = {"n_windows": int(len(self.n)), "still_s": float(self.info.get("still_s", 0.0))}
        for k in ("pos_rms_m", "pos_p2p_m", "ang_rms_deg", "ang_p2p_deg"):
            v = getattr(self, k)
            out[f"{k}_median"] = float(np.median(v)) if len(v) else None
            out[f"{k}_max"] = float(np.max(v)) if len(v) else None
        return out


def _mean_quat(q):
    q = np.where((q @ q[0])[:, None] < 0, -q, q)
    m = q.mean(axis=0)
    return m / np.linalg.norm(m), q


def _window_jitter(p, q):
    from scipy.spatial.distance import pdist  # local import: keeps scipy (~0.4 s) out of `import xrlab`

    c = p - p.mean(axis=0)
    pos_rms = math.sqrt(float(np.mean(np.sum(c * c, axis=1))))
    pos_p2p = float(pdist(p).max()) if len(p) > 1 else 0.0
    qm, qa = _mean_quat(q)
    ang = quat_angle_between(np.broadcast_to(qm, qa.shape), qa)
    ang_rms = math.sqrt(float(np.mean(ang * ang)))
    chord = pdist(qa).max() if len(qa) > 1 else 0.0     # same hemisphere: the chord is the short one
    ang_p2p = 4.0 * math.asin(min(chord / 2.0, 1.0))
    return pos_rms, pos_p2p, math.degrees(ang_rms), math.degrees(ang_p2p)


def static_jitter(ref, est, *, window_s=1.0, step_s=0.5, still=None, min_poses=10, **still_kw):
    """RMS and peak-to-peak jitter of ``est`` in sliding windows over still parts of ``ref``.

    Parameters
    ----------
    ref, est : Trajectory
        Associated (equal length). ``est`` need not be aligned (its own spread is measured).
    window_s, step_s : float
        Window length and step, seconds; windows lie wholly inside one still run.
    still : array_like of bool (N,), optional
        Which poses are still (default :func:`still_mask` of ``ref`` with ``still_kw``).
    min_poses : int
        Windows with fewer poses are skipped.

    Returns
    -------
    JitterResult
    """
    _check_assoc(ref, est, "static jitter")
    if not (window_s > 0 and step_s > 0):
        raise MeasureError(f"window_s and step_s must be positive seconds, got {window_s!r}, {step_s!r}")
    m = still_mask(ref, **still_kw) if still is None else np.asarray(still, bool)
    if len(m) != len(ref):
        raise MeasureError(f"still has {len(m)} entries for {len(ref)} poses")
    t = ref.timestamps
    rows, still_s = [], 0.0
    for s, e in runs(m):
        still_s += float(t[e] - t[s])
        a = t[s]
        while a + window_s <= t[e] + 1e-12:
            i0 = int(np.searchsorted(t, a, side="left"))
            i1 = int(np.searchsorted(t, a + window_s, side="right"))
            if i1 - i0 >= min_poses:
                rows.append((a, a + window_s, i1 - i0,
                             *_window_jitter(est.positions[i0:i1], est.orientations[i0:i1])))
            a += step_s
    arr = np.array(rows, dtype=np.float64).reshape(-1, 7)
    return JitterResult(arr[:, 0], arr[:, 1], arr[:, 2].astype(np.int64), arr[:, 3], arr[:, 4], arr[:, 5],
                        arr[:, 6], info={"window_s": window_s, "step_s": step_s, "still_s": still_s,
                                         "ref_name": ref.name, "est_name": est.name})


# --------------------------------------------------------------------------- drift rate
@dataclass(frozen=True)
class DriftRate:
    """Growth of the error per minute over one kind of part (``"still"`` or ``"moving"``).

    ``m_per_min`` = ``|b|`` of the pooled within-segment slope ``b`` (m/s x 60) of the error
    vector ``p_est - p_ref``; ``deg_per_min`` the same for the world-frame rotation error
    vector (rotation vector of ``R_est R_ref^T``); ``*_sd`` one standard deviation (moving-block
    bootstrap over blocks of ``block_s``); ``duration_s`` and ``n_segments`` of the parts used.
    ``nan`` when there is no such part.
    """

    kind: str
    m_per_min: float
    m_per_min_sd: float
    deg_per_min: float
    deg_per_min_sd: float
    duration_s: float
    n_segments: int
    velocity_m_per_min: tuple = ()


def _rotvecs(R):
    from scipy.spatial.transform import Rotation  # local import: keeps scipy (~0.4 s) out of `import xrlab`

    return Rotation.from_matrix(R).as_rotvec()


def _pooled_slope(t, y, segs, block_s, n_boot, rng):
    """Slope ``(3,)`` of ``y`` on ``t`` with one intercept per segment, and the bootstrap std
    of its norm over blocks of ``block_s`` seconds."""
    sxy, sxx = [], []
    for s, e in segs:
        tt, yy = t[s:e + 1], y[s:e + 1]
        tc = tt - tt.mean()
        yc = yy - yy.mean(axis=0)
        blk = ((tt - tt[0]) // block_s).astype(np.int64)
        for b in np.unique(blk):
            k = blk == b
            sxy.append(tc[k] @ yc[k])
            sxx.append(float(tc[k] @ tc[k]))
    sxy, sxx = np.array(sxy).reshape(-1, 3), np.array(sxx)
    if sxx.sum() <= 0:
        return np.full(3, np.nan), np.nan
    b = sxy.sum(axis=0) / sxx.sum()
    sd = np.nan
    if len(sxx) >= 3 and n_boot > 0:
        sel = rng.integers(0, len(sxx), size=(n_boot, len(sxx)))
        bb = sxy[sel].sum(axis=1) / np.maximum(sxx[sel].sum(axis=1), 1e-300)[:, None]
        sd = float(np.std(np.linalg.norm(bb, axis=1), ddof=1))
    return b, sd


def drift_rate(ref, est, *, still=None, min_segment_s=2.0, block_s=5.0, n_boot=200, seed=0, **still_kw):
    """Error growth per minute over still and over moving parts of ``ref``.

    The error ``e(t) = p_est - p_ref`` (``est`` aligned into ``ref``'s world, as for APE) is
    fitted by a line per contiguous part with a common slope (the pooled within-segment
    regression), so offsets between parts do not count as drift; the rate is the slope's
    norm. Parts shorter than ``min_segment_s`` are left out. The same for the rotation error
    vector (deg/min).

    Returns
    -------
    dict
        ``{"still": DriftRate, "moving": DriftRate}``.
    """
    _check_assoc(ref, est, "drift rate")
    m = still_mask(ref, **still_kw) if still is None else np.asarray(still, bool)
    if len(m) != len(ref):
        raise MeasureError(f"still has {len(m)} entries for {len(ref)} poses")
    t = ref.timestamps
    e = est.positions - ref.positions
    rv = _rotvecs(np.einsum("kij,klj->kil", est.rotation_matrices(), ref.rotation_matrices()))
    rng = np.random.default_rng(seed)
    out = {}
    for kind, mask in (("still", m), ("moving", ~m)):
        segs = [(s, e_) for s, e_ in runs(mask) if t[e_] - t[s] >= min_segment_s]
        if not segs:
            out[kind] = DriftRate(kind, math.nan, math.nan, math.nan, math.nan, 0.0, 0)
            continue
        bp, sp = _pooled_slope(t, e, segs, block_s, n_boot, rng)
        br, sr = _pooled_slope(t, rv, segs, block_s, n_boot, rng)
        out[kind] = DriftRate(kind, float(60 * np.linalg.norm(bp)), 60 * sp, float(60 * np.degrees(np.linalg.norm(br))),
                              60 * np.degrees(sr), float(sum(t[b] - t[a] for a, b in segs)), len(segs),
                              tuple(float(v) for v in 60 * bp))
    return out


# --------------------------------------------------------------------------- tracking loss
@dataclass(frozen=True, eq=False)
class TrackingLoss:
    """Tracking loss of a device trajectory.

    ``lost_share``: the fraction of the recording's duration spent lost (frozen poses, a bad
    tracker state, or a gap in the timestamps longer than ``max_gap_s``); ``lost_pose_share``:
    the fraction of poses flagged lost; ``recover_s``: per loss event, the time from the last
    tracked pose before it to the first tracked pose after it (``nan`` if it never recovered);
    ``n_jumps``: relocalisation jumps (a tracking segment that starts with a jump);
    ``events``: ``(K, 2)`` the event's start and end time (s).
    """

    lost_share: float
    lost_pose_share: float
    recover_s: np.ndarray
    events: np.ndarray
    kinds: tuple
    n_jumps: int
    duration_s: float

    @property
    def stats(self):
        r = self.recover_s[np.isfinite(self.recover_s)]
        return {"lost_share": self.lost_share, "lost_pose_share": self.lost_pose_share,
                "n_losses": int(len(self.recover_s)), "n_unrecovered": int(np.isnan(self.recover_s).sum()),
                "recover_s_mean": float(r.mean()) if len(r) else None,
                "recover_s_max": float(r.max()) if len(r) else None, "n_jumps": self.n_jumps}


def tracking_loss(est, *, max_gap_s=None, segments=None, **segment_kw):
    """Share of time lost and time to recover, from :func:`xrlab.core.align.segment_tracking`
    (``segment_kw`` goes to it: ``lost_speed``, ``min_lost_steps``, ``jump_speed``,
    ``tracking``, ``ok_states``) and from gaps in ``est``'s timestamps longer than
    ``max_gap_s`` (default ``max(0.25 s, 5 x median step)``, as :mod:`xrlab.core.offset`).

    Returns
    -------
    TrackingLoss
    """
    n = len(est)
    if n < 2:
        raise MeasureError(f"tracking loss: {est.name!r} has {n} poses")
    t = est.timestamps
    seg = segment_tracking(est, **segment_kw) if segments is None else segments
    dt = np.diff(t)
    gap_thr = max(0.25, 5.0 * float(np.median(dt))) if max_gap_s is None else float(max_gap_s)
    lost_pose = np.zeros(n, bool)
    events, kinds, rec = [], [], []
    for row in seg.itertuples(index=False):
        if row.kind != "lost":
            continue
        s, e = int(row.start_idx), int(row.end_idx)
        lost_pose[s:e + 1] = True
        t0 = t[s - 1] if s > 0 else t[s]
        if e + 1 < n:
            events.append((t0, t[e + 1]))
            rec.append(t[e + 1] - t0)
        else:
            events.append((t0, t[e]))
            rec.append(math.nan)
        kinds.append("lost")
    for k in np.flatnonzero(dt > gap_thr):
        if lost_pose[k] or lost_pose[k + 1]:
            continue  # already inside a lost run
        events.append((t[k], t[k + 1]))
        rec.append(dt[k])
        kinds.append("gap")
    order = np.argsort([a for a, _ in events]) if events else np.zeros(0, int)
    ev = np.array(events, dtype=np.float64).reshape(-1, 2)[order]
    rec = np.array(rec, dtype=np.float64)[order]
    dur = float(t[-1] - t[0])
    lost_time = float(np.sum(ev[:, 1] - ev[:, 0])) if len(ev) else 0.0
    return TrackingLoss(lost_time / dur if dur > 0 else math.nan, float(lost_pose.mean()), rec, ev,
                        tuple(kinds[i] for i in order), int((seg["kind"] == "jump").sum()), dur)


#: the per-pose column naming each pose's coordinate frame (an index; :mod:`xrlab.io.aria`)
FRAME_INDEX_COLUMN = "frame_index"


def frame_segments(est, **segment_kw):
    """:func:`~xrlab.core.align.segment_tracking` of ``est``, with a new segment wherever the
    coordinate frame changes.

    A trajectory whose per-pose column ``frame_index`` (:data:`FRAME_INDEX_COLUMN`; the Aria MPS
    reader sets it from ``graph_uid`` / ``session_uid``) changes between two poses is in two
    frames: no single alignment maps both onto a reference, as across a relocalisation jump.
    Each such change starts a new segment of kind ``"jump"`` (reason ``"coordinate frame changed
    (frame a -> b)"``; when ``est.meta["frame_uids"]`` names the frames, the uids), so
    :func:`~xrlab.core.align.align_piecewise` (``segments=``) and :func:`tracking_loss`
    (``segments=``) treat it as a relocalisation. Without the column the table is
    :func:`~xrlab.core.align.segment_tracking`'s.

    Parameters
    ----------
    est : Trajectory
    **segment_kw
        Passed to :func:`~xrlab.core.align.segment_tracking` (``lost_speed``, ``jump_speed``,
        ``tracking``...).

    Returns
    -------
    pandas.DataFrame
        The :func:`~xrlab.core.align.segment_tracking` layout, renumbered.
    """
    import pandas as pd  # local import: the core runs on numpy/scipy; only this table needs pandas

    seg = segment_tracking(est, **segment_kw)
    fi = est.columns.get(FRAME_INDEX_COLUMN)
    if fi is None or len(est) < 2:
        return seg
    change = np.flatnonzero(fi[1:] != fi[:-1]) + 1
    if not len(change):
        return seg
    uids = est.meta.get("frame_uids") or []

    def label(k):
        return uids[int(k)] if 0 <= int(k) < len(uids) else f"frame {int(k)}"

    t = est.timestamps
    rows = []
    for row in seg.itertuples(index=False):
        s, e = int(row.start_idx), int(row.end_idx)
        cuts = [int(c) for c in change if s < c <= e]
        starts = [s] + cuts
        ends = [c - 1 for c in cuts] + [e]
        for k, (a, b) in enumerate(zip(starts, ends)):
            if k == 0:
                kind, reason = row.kind, row.reason
            else:
                kind = "lost" if row.kind == "lost" else "jump"
                reason = f"coordinate frame changed ({label(fi[a - 1])} -> {label(fi[a])})"
            rows.append((a, b, t[a], t[b], b - a + 1, kind, reason))
    # a change exactly at a segment start re-labels that segment (it already starts there)
    for k, (a, b, ta, tb, n, kind, reason) in enumerate(rows):
        if a in set(change.tolist()) and kind != "lost" and "coordinate frame" not in reason:
            rows[k] = (a, b, ta, tb, n, "jump", f"coordinate frame changed ({label(fi[a - 1])} -> {label(fi[a])}); "
                                              f"{reason}")
    return pd.DataFrame({
        "segment": np.arange(len(rows)),
        "start_idx": np.array([r[0] for r in rows], dtype=np.int64),
        "end_idx": np.array([r[1] for r in rows], dtype=np.int64),
        "t_start": np.array([r[2] for r in rows], dtype=np.float64),
        "t_end": np.array([r[3] for r in rows], dtype=np.float64),
        "n_poses": np.array([r[4] for r in rows], dtype=np.int64),
        "kind": [r[5] for r in rows],
        "reason": [r[6] for r in rows],
    })


# --------------------------------------------------------------------------- latency
@dataclass(frozen=True, eq=False)
class LatencyWindows:
    """Clock offset per window of the recording, split into a constant and a varying part.

    ``t_centre`` (s, device clock), ``offset_s`` and ``uncertainty_s`` per window
    (:func:`~xrlab.core.offset.estimate_time_offset` on that window; ``t_ref = t_dev +
    offset``); ``constant_offset_s`` (+ ``constant_uncertainty_s``): the whole recording's
    estimate. A device that reports the pose of ``lag`` seconds ago has ``offset = c - lag``
    (``c`` the clock offset; :data:`xrlab.core.conventions.LATENCY`), so ``lag_s = constant_offset_s - offset_s`` is the lag's
    deviation from its recording mean (the mean is inseparable from the clock offset without an
    independent clock measurement), and, when ``clock_offset_s`` is known (e.g. from
    :mod:`xrlab.netsync.protocol`), ``latency_s = clock_offset_s - offset_s`` the absolute lag.
    Windows where the estimator refused are ``nan`` with the reason in ``reasons``.
    """

    t_centre: np.ndarray
    offset_s: np.ndarray
    uncertainty_s: np.ndarray
    constant_offset_s: float
    constant_uncertainty_s: float
    clock_offset_s: float | None
    reasons: tuple = ()
    info: dict = field(default_factory=dict)

    @property
    def lag_s(self):
        """Varying part of the latency per window, seconds (mean about 0)."""
        return self.constant_offset_s - self.offset_s

    @property
    def latency_s(self):
        """Absolute latency per window, seconds (needs ``clock_offset_s``; else None)."""
        return None if self.clock_offset_s is None else self.clock_offset_s - self.offset_s

    def usable(self, max_uncertainty_s=None):
        """Windows with an estimate (and an uncertainty ``<= max_uncertainty_s`` if given)."""
        ok = np.isfinite(self.offset_s)
        if max_uncertainty_s is not None:
            ok &= self.uncertainty_s <= max_uncertainty_s
        return ok

    def spread_s(self, max_uncertainty_s=None):
        """Robust spread of the varying part over the usable windows, seconds: ``1.4826 x`` the
        median absolute deviation of :attr:`lag_s` (one outlying window does not dominate it;
        ``nan`` with fewer than 3 windows)."""
        v = self.lag_s[self.usable(max_uncertainty_s)]
        if len(v) < 3:
            return math.nan
        return float(1.4826 * np.median(np.abs(v - np.median(v))))


def windowed_latency(ref, dev, *, window_s=10.0, step_s=None, max_lag_s=0.1, clock_offset_s=None,
                     constant=None, max_offset=None, refine=True, search=None):
    """A lag estimate per time window, with its uncertainty, separated from the clock offset.

    Parameters
    ----------
    ref, dev : Trajectory
        Reference and device on their own clocks (not associated), as for
        :func:`~xrlab.core.offset.estimate_time_offset`.
    window_s, step_s : float
        Window length and step on the device clock, seconds (step default: the window).
    max_lag_s : float
        Each window searches offsets within this of the whole-recording offset.
    clock_offset_s : float, optional
        An independently measured clock offset (``t_ref = t_dev + c``); gives absolute
        latencies.
    constant : TimeOffset, optional
        The whole-recording estimate, if already computed.
    max_offset : float or (float, float), optional
        Search range of the whole-recording estimate (as in ``estimate_time_offset``).
    refine : bool
        Rotation-fit refinement in every estimate (as in ``estimate_time_offset``).
    search : OffsetSearch, optional
        Settings of every :func:`~xrlab.core.offset.estimate_time_offset` call (``grid_dt``,
        ``n_boot``, ...); the windows use ``min_overlap=0.5`` and, for windows under 15 s and no
        ``refine_window``, ``refine_window = window_s / 15``.

    Returns
    -------
    LatencyWindows
    """
    if not (window_s > 0):
        raise MeasureError(f"window_s must be positive seconds, got {window_s!r}")
    step = window_s if step_s is None else step_s
    if not (step > 0):
        raise MeasureError(f"step_s must be positive seconds, got {step_s!r}")
    search = OffsetSearch() if search is None else search
    whole = constant if constant is not None else estimate_time_offset(ref, dev, max_offset=max_offset,
                                                                              refine=refine, search=search)
    win_search = dataclasses.replace(search, min_overlap=0.5)
    if search.refine_window is None and window_s < 15.0:
        # the rotation fit needs >= 10 of its windows
        win_search = dataclasses.replace(win_search, refine_window=window_s / 15.0)
    c0 = whole.offset_s
    td = dev.timestamps
    centres, offs, uncs, reasons = [], [], [], []
    a = td[0]
    while a + window_s <= td[-1] + 1e-9:
        b = a + window_s
        d = dev.crop(a, b)
        r = ref.crop(a + c0 - 2 * max_lag_s, b + c0 + 2 * max_lag_s)
        try:
            est = estimate_time_offset(r, d, max_offset=(c0 - max_lag_s, c0 + max_lag_s), refine=refine,
                                       search=win_search)
            offs.append(est.offset_s)
            uncs.append(est.uncertainty_s)
            reasons.append("")
        except SyncError as exc:
            offs.append(math.nan)
            uncs.append(math.nan)
            reasons.append(str(exc))
        centres.append(a + 0.5 * window_s)
        a += step
    if not centres:
        raise MeasureError(f"the device recording ({dev.duration:.3g} s) is shorter than one {window_s} s window")
    return LatencyWindows(np.array(centres), np.array(offs), np.array(uncs), float(c0),
                          float(whole.uncertainty_s), None if clock_offset_s is None else float(clock_offset_s),
                          tuple(reasons), info={"window_s": window_s, "step_s": step, "max_lag_s": max_lag_s,
                                                "ref_name": ref.name, "dev_name": dev.name})

