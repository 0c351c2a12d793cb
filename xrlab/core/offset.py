"""Data-driven clock offset between a reference trajectory and a device trajectory.

The offset is found *before* the extrinsics (marker body -> device body, mocap world -> device
world) are known, from quantities that do not depend on either:

1. **Angular speed** ``|omega|`` of each trajectory (rad/s). A rotation rate is the same in any
   body frame, any world frame and either handedness, so a mocap rigid body and a headset
   mounted on it see the same ``|omega|(t)``, only on different clocks. It is taken across a
   short window (``rate_window``, 0.1 s) of the slerp-resampled orientations, which keeps a
   headset's per-frame orientation jitter from dominating it (see :func:`angular_speed_signal`).
2. Both signals are on a uniform grid (``grid_dt`` seconds) **of each series' own relative
   time** (seconds since its first sample). The normalised cross-correlation over every lag
   is computed with FFTs (``O(N log N)``, fine for hour-long runs), so any offset is found,
   including clocks on different epochs or time zones whose time ranges do not overlap at all;
   the difference of the start times is added back at the end.
3. **Sub-sample refinement**: a parabola through the correlation peak, then (``refine=True``)
   a joint fit with the rotations: the relative rotations of the reference over short windows
   are conjugate, by the unknown extrinsic rotation, to those of the device, so their rotation
   vectors are related by one fixed rotation ``X`` (a proper rotation even when one side is
   left-handed). For each candidate offset ``X`` is fitted in closed form (Kabsch:
   :func:`~xrlab.core.rotations.nearest_rotation` of the cross-covariance) and the
   residual is minimised over the offset with :func:`scipy.optimize.minimize_scalar`.
4. **Uncertainty** by a moving-block bootstrap: the per-sample residuals (or correlation
   products, without refinement) are summed per block of ``block_s`` seconds on a small grid of
   offsets around the optimum; blocks are resampled with replacement, a parabola is fitted to
   each resampled objective and the spread of its minima is the uncertainty. Blocks longer than
   the motion's correlation time keep the bootstrap honest for autocorrelated residuals. The
   curvature (Gauss-Newton) estimate, with the sample count reduced to the number of
   independent windows, is computed as well; ``uncertainty_s`` is the larger of the two and
   both are in ``details``. Neither covers a genuine latency difference between the two
   systems (e.g. a pose stamped at render time), which is part of the offset by definition.

Conventions: ``t_reference = t_device + offset_s``, so ``dev.shifted(result.offset_s)`` puts the
device trajectory on the reference clock; how a pose latency enters the offset and what the UDP
sync's residual is: :mod:`xrlab.core.conventions` (the one place they are written).
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass, field

import numpy as np

from xrlab.core import checks
from xrlab.errors import SyncError
from xrlab.core.rotations import (
    nearest_rotation,
    quat_angle_between,
    quat_conjugate,
    quat_multiply,
    quat_slerp_at,
)
from xrlab.core.trajectory import Trajectory

__all__ = [
    "TimeOffset",
    "OffsetSearch",
    "estimate_time_offset",
    "angular_speed_signal",
    "normalized_xcorr",
]


@dataclass(frozen=True)
class TimeOffset:
    """A clock offset between a device and the reference, from the data or from the network.

    Made by :func:`estimate_time_offset` (from the motion) and by the estimators of
    :mod:`xrlab.netsync.protocol` (from a UDP exchange).

    Attributes
    ----------
    offset_s : float
        Seconds, with ``t_reference = t_device + offset_s``.
    uncertainty_s : float
        One standard deviation, seconds. From the motion: the larger of the block-bootstrap and
        the curvature estimates (see the module docstring). From the network: the statistical
        spread of the samples used, without the bias the method cannot see (the one-way delay
        for the authors' stream, half the path asymmetry for the NTP-style exchange, bounded by
        ``details["max_error_bound_s"]`` = half the lowest round trip).
    method : str
        From the motion ``"angular-speed-xcorr"`` or ``"angular-speed-xcorr+rotation-fit"``; from
        the network ``"mean"`` (authors' Unity), ``"last_half_mean"`` (authors' AVP),
        ``"median"``, ``"trimmed_mean"``, ``"lowest_delay_median"`` (NTP-style).
    correlation_peak : float or None
        Normalised cross-correlation (Pearson r, -1..1) of the two angular-speed signals at the
        coarse peak; None for a network estimate.
    n : int
        Samples used: grid samples in the overlap at the peak (or in the refinement objective),
        or the network samples the estimator kept.
    details : dict
        Intermediate values. From the motion: ``start_difference_s``, ``coarse_offset_s``,
        ``parabolic_offset_s``, ``second_peak`` and ``second_peak_offset_s``, ``overlap_s``,
        ``grid_dt``, ``bootstrap_std_s``, ``curvature_std_s``, ``extrinsic_rotation`` (3x3, maps
        device rotation vectors to reference ones), ``residual_rms_rad``, ``n_blocks`` ... From
        the network: the raw samples and counts.
    rtt_s : float or None
        Median round-trip delay of the network samples, seconds; None when not measured (the
        motion, the authors' one-way stream).
    """

    offset_s: float
    uncertainty_s: float
    method: str
    correlation_peak: float | None
    n: int
    details: dict = field(default_factory=dict, repr=False)
    rtt_s: float | None = None

    def apply(self, dev):
        """``dev`` on the reference clock (``t + offset_s``): a :class:`Trajectory` with its
        timestamps moved, or device timestamps (array_like, seconds) as a float64 array."""
        if isinstance(dev, Trajectory):
            return dev.shifted(self.offset_s)
        return np.asarray(dev, dtype=np.float64) + self.offset_s


# --------------------------------------------------------------------------- signals
def _step_gaps(t, max_gap):
    """Which steps of ``t`` are gaps: longer than ``max_gap`` (default ``max(0.25 s, 5 x median step)``)."""
    dt = np.diff(t)
    if max_gap is None:
        max_gap = max(0.25, 5.0 * float(np.median(dt)))
    return dt > max_gap


def angular_speed_signal(traj: Trajectory, grid_dt: float, *, window=0.1, max_gap=None, clip_percentile=99.5):
    """The angular speed of ``traj`` on a uniform grid of its own relative time.

    The orientations are resampled by slerp at ``k * grid_dt`` (seconds since the first
    sample), and the rate at the centre of each window of ``window`` seconds is the rotation
    angle between its two ends divided by its length -- i.e. :meth:`Trajectory.angular_speeds`
    of the resampled trajectory taken with a stride of ``m = round(window / grid_dt)`` steps,
    for every phase, so the signal still has one value per grid step. Taking the angle across
    the window rather than summing per-frame angles keeps orientation jitter from adding up
    (``|omega|`` of a noisy headset at 72 Hz is otherwise dominated by rectified noise), and
    works for any input rate and irregular timestamps.

    Parameters
    ----------
    traj : Trajectory
    grid_dt : float
        Grid step, seconds.
    window : float
        Differencing window, seconds (at least one grid step).
    max_gap : float, optional
        Steps longer than this (seconds) are gaps; windows touching them are masked out.
        Default ``max(0.25 s, 5 x median step)``.
    clip_percentile : float or None
        Values above this percentile of the valid ones are clipped (tracking glitches).

    Returns
    -------
    values : ndarray (M,)
        Angular speed, rad/s, at relative times ``(k + m / 2) * grid_dt`` (0 where masked).
    mask : ndarray (M,) bool
        Valid values.
    """
    t = np.asarray(traj.timestamps, dtype=np.float64)
    if len(t) < 3:
        raise SyncError(f"trajectory {traj.name!r}: {len(t)} poses; at least 3 are needed to measure rotation")
    rel = t - t[0]
    gap = _step_gaps(t, max_gap)
    m = max(1, int(round(window / grid_dt)))
    n_grid = int(np.floor(rel[-1] / grid_dt)) + 1
    if n_grid - m < 3:
        raise SyncError(f"trajectory {traj.name!r} spans {rel[-1]:.3g} s, too short for a {window} s rate window")
    tg = np.arange(n_grid) * grid_dt
    q = quat_slerp_at(rel, traj.orientations, tg)
    values = quat_angle_between(q[:-m], q[m:]) / (m * grid_dt)
    # a window is invalid if it overlaps a gap step
    gcum = np.concatenate([[0], np.cumsum(gap)])
    lo = np.clip(np.searchsorted(rel, tg[:-m], side="right") - 1, 0, len(gap) - 1)
    hi = np.clip(np.searchsorted(rel, tg[m:], side="left") - 1, 0, len(gap) - 1)
    mask = (gcum[hi + 1] - gcum[lo]) == 0
    if clip_percentile is not None and mask.any():
        values = np.minimum(values, np.percentile(values[mask], clip_percentile))
    return np.where(mask, values, 0.0), mask


def _xcorr_fft(a, b, nfft):
    """``c[L] = sum_i a[i + L] b[i]`` for all L, as a circular array of length ``nfft``."""
    from scipy import fft as sfft  # local import: keeps scipy (~0.4 s) out of `import xrlab`

    return sfft.irfft(sfft.rfft(a, nfft) * np.conj(sfft.rfft(b, nfft)), nfft)


def normalized_xcorr(x, y, mx=None, my=None, *, min_overlap=1):
    """Masked normalised cross-correlation of two uniformly sampled signals, for every lag.

    ``r[L]`` is the Pearson correlation of ``x[i + L]`` and ``y[i]`` over the indices ``i``
    where both are valid (means and variances taken over that overlap only, so partial
    overlaps are not biased towards zero). Six FFT correlations, ``O((Nx + Ny) log)``.

    Parameters
    ----------
    x, y : ndarray (Nx,), (Ny,)
    mx, my : ndarray of bool, optional
        Validity masks (default all valid).
    min_overlap : int
        Lags with fewer valid overlapping samples get ``nan``.

    Returns
    -------
    lags : ndarray of int (Nx + Ny - 1,)
        From ``-(Ny - 1)`` to ``Nx - 1``.
    r : ndarray (Nx + Ny - 1,)
        Correlation at each lag (``nan`` where undefined).
    n : ndarray (Nx + Ny - 1,)
        Overlap sample count at each lag.
    """
    from scipy import fft as sfft  # local import: keeps scipy (~0.4 s) out of `import xrlab`

    x = np.asarray(x, dtype=np.float64)
    y = np.asarray(y, dtype=np.float64)
    mx = np.ones(len(x), bool) if mx is None else np.asarray(mx, bool)
    my = np.ones(len(y), bool) if my is None else np.asarray(my, bool)
    # centre first: the sums below are then small, which keeps the FFT round-off small
    x = np.where(mx, x - x[mx].mean(), 0.0) if mx.any() else np.zeros_like(x)
    y = np.where(my, y - y[my].mean(), 0.0) if my.any() else np.zeros_like(y)
    fx, fy = mx.astype(float), my.astype(float)
    nfft = sfft.next_fast_len(len(x) + len(y) - 1, real=True)
    n = np.rint(_xcorr_fft(fx, fy, nfft))
    sx = _xcorr_fft(x, fy, nfft)
    sy = _xcorr_fft(fx, y, nfft)
    sxx = _xcorr_fft(x * x, fy, nfft)
    syy = _xcorr_fft(fx, y * y, nfft)
    sxy = _xcorr_fft(x, y, nfft)
    lags = np.arange(-(len(y) - 1), len(x))
    idx = lags % nfft
    n, sx, sy, sxx, syy, sxy = (a[idx] for a in (n, sx, sy, sxx, syy, sxy))
    with np.errstate(invalid="ignore", divide="ignore"):
        nn = np.where(n > 0, n, 1.0)
        vx = sxx - sx * sx / nn
        vy = syy - sy * sy / nn
        cov = sxy - sx * sy / nn
        scale = np.sqrt(np.maximum(sxx, 0) * np.maximum(syy, 0))
        ok = (n >= max(min_overlap, 2)) & (vx > 1e-9 * (np.abs(sxx) + 1e-300)) & (vy > 1e-9 * (np.abs(syy) + 1e-300))
        ok &= scale > 0
        r = np.where(ok, cov / np.sqrt(np.where(ok, vx * vy, 1.0)), np.nan)
    return lags, np.clip(r, -1.0, 1.0), n.astype(np.int64)


# --------------------------------------------------------------------------- rotations
def _valid_at(t, gap, times):
    j = np.clip(np.searchsorted(t, times, side="right"), 1, len(t) - 1)
    return (~gap[j - 1]) & (times >= t[0]) & (times <= t[-1])


def _rotvec(q):
    """Rotation vectors (rad) of ``x y z w`` unit quaternions."""
    q = np.where(q[:, 3:4] < 0, -q, q)
    v = q[:, :3]
    s = np.linalg.norm(v, axis=1)
    ang = 2.0 * np.arctan2(s, q[:, 3])
    f = np.where(s > 1e-12, ang / np.where(s > 1e-12, s, 1.0), 2.0 / np.maximum(q[:, 3], 1e-300))
    return v * f[:, None]


class _RotationFit:
    """Objective of the joint refinement: rotation-only fit residual as a function of offset.

    Samples ``tau_k = lo + k step`` on the reference clock (``step >= grid_dt``, coarser for
    long runs so that at most ``max_samples`` are used), windows ``h = m step``; the relative
    rotations of both trajectories over ``[tau_k, tau_k + h]`` (device at ``tau - offset``)
    are compared after the best rotation ``X`` between their rotation vectors (Kabsch,
    :func:`~xrlab.core.rotations.nearest_rotation`).
    """

    def __init__(self, ref, dev, lo, hi, step, h, gap_r, gap_d, offset0, max_samples=40000,
                 outlier_factor=25.0):
        self.td, self.qd = dev.timestamps, dev.orientations
        self.gap_d = gap_d
        step = max(step, (hi - lo) / max_samples)
        self.m = m = max(1, int(round(h / step)))
        self.step = step = h / m
        self.h = h
        n = int(np.floor((hi - lo - h) / step))
        if n < 20:
            raise SyncError(f"only {max(n, 0)} samples in the overlap for the rotation fit")
        self.n = n
        self.grid = lo + np.arange(n + m) * step
        v = _valid_at(ref.timestamps, gap_r, self.grid)
        self.ok_r = v[:n] & v[m:]
        q = quat_slerp_at(ref.timestamps, ref.orientations, self.grid)
        self.rv_r = _rotvec(quat_multiply(quat_conjugate(q[:n]), q[m:]))
        self.tau = self.grid[:n]
        if self.ok_r.sum() < 20:
            raise SyncError(f"only {int(self.ok_r.sum())} usable samples in the overlap for the rotation fit")
        # samples far off the fit at the starting offset (tracking glitches) are left out once,
        # for every offset, so the objective stays smooth in the offset
        self.keep = np.ones(n, bool)
        e, ok, _ = self.residuals(offset0)
        med = np.median(e[ok]) if ok.any() else 0.0
        self.keep = ~(ok & (e > outlier_factor * max(med, 1e-12)))
        self.n_outliers = int((~self.keep).sum())

    def residuals(self, offset, X=None):
        n, m = self.n, self.m
        times = self.grid - offset  # device clock
        v = _valid_at(self.td, self.gap_d, times)
        ok = v[:n] & v[m:] & self.ok_r & self.keep
        q = quat_slerp_at(self.td, self.qd, np.clip(times, self.td[0], self.td[-1]))
        rv_d = _rotvec(quat_multiply(quat_conjugate(q[:n]), q[m:]))
        if X is None:
            X = nearest_rotation(self.rv_r[ok].T @ rv_d[ok])
        e = np.sum((self.rv_r - rv_d @ X.T) ** 2, axis=1)
        return e, ok, X

    def __call__(self, offset):
        e, ok, _ = self.residuals(offset)
        return float(e[ok].mean()) if ok.sum() >= 20 else np.inf


def _parabola_min(x, y):
    """Vertex of the least-squares parabola through (x, y); (xmin, a) with ``y ~ a x^2 + ...``."""
    A = np.column_stack([x * x, x, np.ones_like(x)])
    a, b, _ = np.linalg.lstsq(A, y, rcond=None)[0]
    return (-b / (2 * a) if a > 0 else np.nan), a


def _block_bootstrap(S, cnt, xs, n_boot, rng, maximise=False):
    """Std of the parabola vertex over block resamples of ``S`` (blocks x offsets)."""
    nb = len(S)
    if nb < 3 or n_boot <= 0:
        return np.nan, 0
    sel = rng.integers(0, nb, size=(n_boot, nb))
    tot = S[sel].sum(axis=1)  # (n_boot, n_offsets)
    den = cnt[sel].sum(axis=1)[:, None]
    J = tot / np.where(den > 0, den, 1)
    if maximise:
        J = -J
    A = np.column_stack([xs * xs, xs, np.ones_like(xs)])
    coef = np.linalg.lstsq(A, J.T, rcond=None)[0]  # (3, n_boot)
    a, b = coef[0], coef[1]
    good = a > 0
    v = -b[good] / (2 * a[good])
    v = v[np.abs(v) <= np.abs(xs).max() * 2]
    return (float(np.std(v, ddof=1)) if len(v) > 2 else np.nan), int(len(v))


# --------------------------------------------------------------------------- options
@dataclass(frozen=True)
class OffsetSearch:
    """Tuning of :func:`estimate_time_offset` (the defaults suit mocap against a headset).

    Attributes
    ----------
    grid_dt : float
        Resampling step of the angular-speed signals, seconds (default 5 ms).
    min_overlap : float
        Minimum overlap as a fraction of the shorter series' duration (default 0.3).
    min_correlation : float
        A coarse peak below this Pearson r raises :class:`~xrlab.errors.SyncError`.
    ambiguity_ratio : float
        Raises when a second, separate correlation peak reaches this fraction of the best one
        (periodic motion, repeated patterns) within the searched range; a prior (see
        :func:`estimate_time_offset`) or ``max_offset`` narrows that range.
    prior_window_s : float
        Half-width (s) of the range searched around a prior offset: the prior's own offset, or 0
        for two recordings already on one clock (``prior="auto"``). The default 1 s holds a
        sync protocol's residual (milliseconds) and a pose latency (tens of ms) with room to
        spare, and is shorter than the period of the paper's motions (a bar is 3.2-7.2 s; the
        angular speed of a head rotation repeats every half bar, 1.6 s at 75 BPM), so a
        metronome-paced motion cannot put a second peak inside it.
    min_rotation_rate : float
        rad/s. Raises when the standard deviation of ``|omega|`` of either series is below this
        (too little rotation to correlate). The default 0.01 rad/s (0.6 deg/s) still admits a
        side-to-side walk with the gaze held forward (0.04 rad/s in the simulated testbed, whose
        offsets come out within 1 ms of the truth); a weak or ambiguous peak is refused anyway.
    rate_window : float
        Differencing window of the angular speeds, seconds (see :func:`angular_speed_signal`).
    max_gap : float, optional
        Steps longer than this (seconds) are gaps and are masked (default ``max(0.25 s, 5 x
        median dt)``).
    refine_window : float, optional
        Window ``h`` of the relative rotations in the rotation fit, seconds. Default: the window
        over which the reference turns by about 0.5 rad at its 99th-percentile rate, clipped to
        0.1..1 s (long windows raise the signal over the orientation noise; under ~0.5 rad
        they stay far from the pi wrap of rotation vectors).
    block_s : float
        Block length of the bootstrap, seconds.
    n_boot : int
        Bootstrap resamples; 0 skips the bootstrap (then the uncertainty is the curvature
        estimate, or ``grid_dt`` without refinement).
    seed : int
        Seed of the bootstrap.

    Raises
    ------
    SyncError
        A value of the wrong type or range (checked on construction).
    """

    grid_dt: float = 0.005
    min_overlap: float = 0.3
    min_correlation: float = 0.3
    ambiguity_ratio: float = 0.9
    prior_window_s: float = 1.0
    min_rotation_rate: float = 0.01
    rate_window: float = 0.1
    max_gap: float | None = None
    refine_window: float | None = None
    block_s: float = 2.0
    n_boot: int = 200
    seed: int = 0

    def __post_init__(self):
        grid_dt = self.grid_dt
        if not (isinstance(grid_dt, numbers.Real) and grid_dt > 0 and math.isfinite(grid_dt)):
            raise SyncError(f"grid_dt must be positive seconds, got {grid_dt!r}")
        for name in ("max_gap", "refine_window", "block_s", "rate_window", "prior_window_s"):
            checks.number(getattr(self, name), f"{name} (seconds)", low=0.0, none=True, error=SyncError)
        for name in ("min_overlap", "min_correlation", "ambiguity_ratio", "min_rotation_rate"):
            checks.number(getattr(self, name), name, error=SyncError)
        checks.integer(self.n_boot, "n_boot", low=0, error=SyncError)


# --------------------------------------------------------------------------- main entry
def estimate_time_offset(ref: Trajectory, dev: Trajectory, *, max_offset=None, prior="auto", refine=True,
                         search: OffsetSearch | None = None) -> TimeOffset:
    """Clock offset between a reference and a device trajectory from their rotation rates.

    Works before any extrinsic calibration and for any offset, including clocks with no
    overlapping time range (other epoch, time zone, boot time).

    Parameters
    ----------
    ref : Trajectory
        The reference (mocap rigid body, robot tool), on the reference clock.
    dev : Trajectory
        The device (headset) on its own clock. Any frame or handedness.
    max_offset : float or (float, float), optional
        Search only offsets with ``|offset_s| <= max_offset`` seconds (or ``lo <= offset_s <=
        hi`` for a pair), for clocks known to agree roughly. Given, it replaces the prior's range.
    prior : "auto", None, float or TimeOffset
        What is known of the offset before the motion is looked at. A :class:`TimeOffset` (e.g.
        the UDP sync protocol's, :mod:`xrlab.netsync.protocol`) or a number of seconds: search
        ``prior +- search.prior_window_s``. ``"auto"`` (default): when the two recordings
        overlap in time by at least ``search.min_overlap`` of the shorter one they are taken to
        be on one clock already (a synchronised testbed: the files carry the sync protocol's
        offset), so the prior is 0; recordings that do not overlap (another epoch, boot time)
        are searched over every lag. ``None``: every lag that leaves ``search.min_overlap`` of
        overlap. With a prior, a stronger correlation peak outside its range is not taken
        silently: it raises :class:`~xrlab.errors.SyncError` naming both (pass ``prior=None``
        to search everywhere).
    refine : bool
        Refine the parabolic peak by the rotation-only fit (recommended; at most 40,000 samples
        are used however long the run).
    search : OffsetSearch, optional
        Grid step, acceptance thresholds, windows and bootstrap settings (default
        ``OffsetSearch()``).

    Returns
    -------
    TimeOffset
        ``offset_s`` with ``t_reference = t_device + offset_s``; ``uncertainty_s`` one
        standard deviation (without refinement: block bootstrap of the correlation peak combined
        with the grid resolution ``grid_dt / sqrt(12)``).

    Raises
    ------
    SyncError
        Too little rotation, too short or too little overlap, a weak correlation peak, or an
        ambiguous one that the prior does not resolve.

    Notes
    -----
    The convention ``t_reference = t_device + offset_s`` is the same as
    the network estimates of :mod:`xrlab.netsync.protocol`. The estimate assumes the two clocks tick at
    the same rate over the run (no skew).

    Examples
    --------
    >>> import numpy as np
    >>> from scipy.spatial.transform import Rotation
    >>> t = np.arange(0, 60, 0.01)
    >>> rv = np.column_stack([np.sin(0.02 * t**2), 0.5 * np.cos(1.3 * t), 0.3 * np.sin(0.01 * t**2 + 2.0)])
    >>> q = Rotation.from_rotvec(rv).as_quat()
    >>> ref = Trajectory(t + 1000.0, np.zeros((len(t), 3)), q)
    >>> dev = Trajectory(t - 3.25, np.zeros((len(t), 3)), q)   # t_ref = t_dev + 1003.25
    >>> round(estimate_time_offset(ref, dev).offset_s, 3)
    1003.25
    """
    if not isinstance(ref, Trajectory) or not isinstance(dev, Trajectory):
        raise SyncError("estimate_time_offset needs two Trajectory objects (reference, device)")
    s = OffsetSearch() if search is None else search
    if not isinstance(s, OffsetSearch):
        raise SyncError(f"search must be an OffsetSearch, got {type(s).__name__}")
    _check_max_offset(max_offset)
    for tr, label in ((ref, "reference"), (dev, "device")):
        if len(tr) < 10:
            raise SyncError(f"{label} trajectory {tr.name!r} has {len(tr)} poses; at least 10 are needed")
    window, prior_note = _search_range(ref, dev, max_offset, prior, s)  # prior_note None: window is a hard range
    xr, mr, xd, md = _rate_signals(ref, dev, s)
    peak = _coarse_peak(ref, dev, xr, mr, xd, md, window, s, prior_note)
    rng = np.random.default_rng(s.seed)
    if not refine:
        return _bootstrap_xcorr(peak, xr, mr, xd, md, rng, s)
    return _refine_by_rotation_fit(peak, ref, dev, xr, mr, rng, s)


def _search_range(ref, dev, max_offset, prior, s):
    """The offset range ``(lo, hi)`` seconds a ``max_offset`` imposes (a hard limit), or the one a
    prior suggests (used only to choose among comparable peaks), and the prior's description."""
    if max_offset is not None:
        lo, hi = (-abs(max_offset), abs(max_offset)) if np.isscalar(max_offset) else map(float, max_offset)
        return (float(lo), float(hi)), None
    if prior is None:
        return None, None
    w = s.prior_window_s
    if isinstance(prior, TimeOffset):
        centre = float(prior.offset_s)
        if math.isfinite(prior.uncertainty_s):
            w = max(w, 4.0 * float(prior.uncertainty_s))
        return (centre - w, centre + w), f"the prior {centre:.4f} s ({prior.method}) +- {w:g} s"
    if isinstance(prior, str):
        if prior != "auto":
            raise SyncError(f"prior must be 'auto', None, seconds or a TimeOffset, got {prior!r}")
        t0, t1 = max(ref.timestamps[0], dev.timestamps[0]), min(ref.timestamps[-1], dev.timestamps[-1])
        shorter = min(ref.duration, dev.duration)
        if t1 - t0 < s.min_overlap * shorter:
            return None, None  # not on one clock: search every lag
        return (-w, w), (f"0 +- {w:g} s (the recordings overlap in time, so they are taken to be on one clock "
                         "already; prior=None searches every lag)")
    checks.number(prior, "prior (seconds)", error=SyncError)
    centre = float(prior)
    return (centre - w, centre + w), f"the prior {centre:.4f} s +- {w:g} s"


def _check_max_offset(max_offset):
    if isinstance(max_offset, (tuple, list)):
        if len(max_offset) != 2:
            raise SyncError(f"max_offset must be seconds or a (lo, hi) pair of seconds, got {max_offset!r}")
        for v in max_offset:
            checks.number(v, "max_offset (lo, hi) (seconds)", error=SyncError)
    else:
        checks.number(max_offset, "max_offset (seconds)", low=0.0, none=True, error=SyncError)


def _rate_signals(ref, dev, s):
    """Both angular-speed signals and masks, refusing series with too little valid rotation."""
    grid_dt = s.grid_dt
    xr, mr = angular_speed_signal(ref, grid_dt, window=s.rate_window, max_gap=s.max_gap)
    xd, md = angular_speed_signal(dev, grid_dt, window=s.rate_window, max_gap=s.max_gap)
    for x, m, tr, label in ((xr, mr, ref, "reference"), (xd, md, dev, "device")):
        if m.sum() < 10:
            raise SyncError(f"{label} trajectory {tr.name!r}: fewer than 10 valid {grid_dt} s cells (gaps everywhere?)")
        sd = float(np.std(x[m]))
        if sd < s.min_rotation_rate:
            raise SyncError(
                f"{label} trajectory {tr.name!r} has too little rotation to correlate: std of the angular "
                f"speed {sd:.3g} rad/s < min_rotation_rate={s.min_rotation_rate} rad/s; record a segment with "
                "varied rotation (e.g. a few seconds of shaking the rig about several axes)"
            )
    return xr, mr, xd, md


@dataclass(frozen=True)
class _Peak:
    """The coarse correlation peak: its lag and offset (s), r, overlap and the parabolic vertex."""

    lag: int
    offset_s: float
    r: float
    n: int
    parabolic_offset_s: float
    details: dict


def _second_peak(rr, k, peak, grid_dt):
    """The best local maximum outside the main lobe (where r stays above peak / 2), as its index or None."""
    below = np.flatnonzero(~(rr > 0.5 * peak))
    left = below[below < k]
    right = below[below > k]
    lobe_lo = int(left[-1]) if len(left) else 0
    lobe_hi = int(right[0]) if len(right) else len(rr) - 1
    lobe_pad = int(round(0.25 / grid_dt))
    outside = np.ones(len(rr), bool)
    outside[max(0, lobe_lo - lobe_pad): lobe_hi + lobe_pad + 1] = False
    locmax = np.zeros(len(rr), bool)
    locmax[1:-1] = (rr[1:-1] >= rr[:-2]) & (rr[1:-1] >= rr[2:])
    cand = np.flatnonzero(outside & locmax & np.isfinite(rr))
    return int(cand[np.argmax(rr[cand])]) if len(cand) else None


def _coarse_peak(ref, dev, xr, mr, xd, md, window, s, prior_note=None):
    """Normalised cross-correlation over every lag and its peak: inside ``window`` when it is a
    hard range (``prior_note`` None), else over every lag with the prior's ``window`` choosing
    among comparable peaks; the ambiguity test and the parabolic sub-sample vertex."""
    grid_dt = s.grid_dt
    start_diff = float(ref.timestamps[0] - dev.timestamps[0])
    n_min = max(10, int(s.min_overlap * min(mr.sum(), md.sum())))
    lags, r, n = normalized_xcorr(xr, xd, mr, md, min_overlap=n_min)
    # lag L pairs ref cell i+L with dev cell i: tau_ref = tau_dev + L grid_dt, so
    # offset = L grid_dt + start_diff (cells are taken at their centres on both sides)
    offsets = lags * grid_dt + start_diff
    allowed = np.isfinite(r)
    in_window = np.ones(len(r), bool)
    if window is not None:
        in_window = (offsets >= window[0] - grid_dt) & (offsets <= window[1] + grid_dt)
        if prior_note is None:  # max_offset: a hard limit
            allowed &= in_window
    if not allowed.any():
        raise SyncError(
            f"no lag with enough overlap (>= {n_min} cells of {grid_dt} s) in the searched range; the two "
            f"trajectories last {ref.duration:.1f} s and {dev.duration:.1f} s (start difference {start_diff:.3f} s)"
            + (f", searched {window[0]:.3f}..{window[1]:.3f} s" if window is not None else "")
        )
    rr = np.where(allowed, r, -np.inf)
    k = int(np.argmax(rr))
    peak = float(r[k])
    k2 = _second_peak(rr, k, peak, grid_dt)
    second, second_off = (float(rr[k2]), float(offsets[k2])) if k2 is not None else (float("nan"), float("nan"))
    details = dict(start_difference_s=start_diff, grid_dt=grid_dt, overlap_s=float(n[k] * grid_dt),
                   min_overlap_cells=n_min, prior=prior_note,
                   searched_range_s=None if window is None or prior_note else [float(window[0]), float(window[1])])
    if prior_note is not None and np.isfinite(second) and second >= s.ambiguity_ratio * peak:
        # comparable peaks (periodic motion): the prior chooses the best one inside its range, if
        # that one is itself a comparable peak and has no comparable rival inside the range
        rw = np.where(allowed & in_window, r, -np.inf)
        kw = int(np.argmax(rw))
        kw2 = _second_peak(rw, kw, float(r[kw]), grid_dt) if np.isfinite(rw[kw]) else None
        rival = float(rw[kw2]) if kw2 is not None else float("nan")
        if np.isfinite(rw[kw]) and r[kw] >= s.ambiguity_ratio * peak and not rival >= s.ambiguity_ratio * r[kw]:
            details["prior_choice"] = (f"peaks r={peak:.3f} at {offsets[k]:.3f} s and r={second:.3f} at "
                                       f"{second_off:.3f} s are comparable; the prior, {prior_note}, chose "
                                       f"r={r[kw]:.3f} at {offsets[kw]:.3f} s")
            details.update(best_outside_peak=peak, best_outside_peak_offset_s=float(offsets[k]))
            k, peak = kw, float(r[kw])
            second, second_off = (rival, float(offsets[kw2])) if kw2 is not None else (float("nan"), float("nan"))
    details.update(coarse_offset_s=float(offsets[k]), lag_samples=int(lags[k]), second_peak=second,
                   second_peak_offset_s=second_off, overlap_s=float(n[k] * grid_dt))
    if peak < s.min_correlation:
        raise SyncError(
            f"weak correlation of the angular speeds: peak r={peak:.3f} < min_correlation={s.min_correlation} "
            f"(at offset {offsets[k]:.3f} s); the two trajectories may not show the same motion, or one is "
            "too noisy; check the files, or crop both to the part where they move together"
        )
    if "prior_choice" not in details and np.isfinite(second) and second >= s.ambiguity_ratio * peak:
        raise SyncError(
            f"ambiguous time offset: correlation peaks r={peak:.3f} at {offsets[k]:.3f} s and r={second:.3f} at "
            f"{second_off:.3f} s (ratio {second / peak:.2f} >= ambiguity_ratio={s.ambiguity_ratio}); the motion "
            "repeats itself; pass a prior (e.g. the sync protocol's offset) or max_offset to search only near "
            "the true offset, or use a less periodic motion"
        )
    # parabolic interpolation of the peak
    delta = 0.0
    if 0 < k < len(r) - 1 and np.isfinite(r[k - 1]) and np.isfinite(r[k + 1]):
        den = r[k - 1] - 2 * r[k] + r[k + 1]
        if den < 0:
            delta = float(np.clip(0.5 * (r[k - 1] - r[k + 1]) / den, -0.5, 0.5))
    off_par = float(offsets[k] + delta * grid_dt)
    details["parabolic_offset_s"] = off_par
    return _Peak(int(lags[k]), float(offsets[k]), peak, int(n[k]), off_par, details)


def _block_sums(E, block):
    """Sum the rows of ``E`` per block label; returns (sums (n_blocks, cols), counts, n_blocks)."""
    ub, inv = np.unique(block, return_inverse=True)
    S = np.zeros((len(ub), E.shape[1]))
    np.add.at(S, inv, E)
    cnt = np.bincount(inv, minlength=len(ub)).astype(float)
    return S, cnt, len(ub)


def _bootstrap_xcorr(pk, xr, mr, xd, md, rng, s):
    """Without refinement: the parabolic peak, with a block bootstrap of the correlation products
    around it (blocks of ``block_s`` seconds) for the uncertainty."""
    grid_dt = s.grid_dt
    L = pk.lag
    js = np.arange(-2, 3)
    i0 = max(0, -L + 2)
    i1 = min(len(xd), len(xr) - L - 2)
    idx = np.arange(i0, i1)
    both = md[idx].copy()
    for j in js:
        both &= mr[idx + L + j]
    idx = idx[both]
    xs = (js + 0.0) * grid_dt
    zr = (xr - xr[mr].mean()) / xr[mr].std()
    zd = (xd - xd[md].mean()) / xd[md].std()
    P = np.stack([zr[idx + L + j] * zd[idx] for j in js], axis=1)
    blk = (idx * grid_dt // s.block_s).astype(int)
    S, cnt, n_blocks = _block_sums(P, blk)
    sd, nb = _block_bootstrap(S, cnt, xs, s.n_boot, rng, maximise=True)
    unc = float(np.hypot(sd, grid_dt / np.sqrt(12))) if np.isfinite(sd) else grid_dt
    details = dict(pk.details, bootstrap_std_s=sd, n_blocks=n_blocks, n_boot_ok=nb)
    return TimeOffset(pk.parabolic_offset_s, unc, "angular-speed-xcorr", pk.r, pk.n, details)


def _minimise_offset(obj, off_par, span):
    """Bounded Brent search of the correction to ``off_par``, widened once when it ends at the
    bracket edge; returns (offset, at_edge, n_evaluations)."""
    from scipy.optimize import minimize_scalar  # local import: keeps scipy (~0.4 s) out of `import xrlab`

    nfev = 0
    centre, off, at_edge = off_par, off_par, True
    for widen in (1.0, 3.0):
        # optimise the correction to the coarse offset, not the offset itself: the bounded
        # Brent tolerance is relative to |x|, which is useless for offsets of 1e9 s (epochs)
        b = (-widen * span, widen * span)
        res = minimize_scalar(lambda d: obj(centre + d), bounds=b, method="bounded", options=dict(xatol=1e-6))
        nfev += int(res.nfev)
        off = centre + float(res.x)
        at_edge = min(res.x - b[0], b[1] - res.x) < 0.02 * (b[1] - b[0])
        if not at_edge:
            break
    return off, at_edge, nfev


def _refine_by_rotation_fit(pk, ref, dev, xr, mr, rng, s):
    """Joint refinement with the rotation-only fit, then the block-bootstrap and curvature
    uncertainties of its optimum."""
    grid_dt, off_par = s.grid_dt, pk.parabolic_offset_s
    gap_r = _step_gaps(ref.timestamps, s.max_gap)
    gap_d = _step_gaps(dev.timestamps, s.max_gap)
    h = s.refine_window
    if h is None:  # rotation across the window of the order of 0.5 rad at fast moments
        h = float(np.clip(0.5 / max(np.percentile(xr[mr], 99), 1e-6), 0.1, 1.0))
    h = max(grid_dt, round(h / grid_dt) * grid_dt)
    span = max(4.0 * grid_dt, 0.02)
    margin = 3.0 * span
    lo = max(ref.timestamps[0], dev.timestamps[0] + off_par + margin)
    hi = min(ref.timestamps[-1], dev.timestamps[-1] + off_par - margin)
    if hi - lo < 10 * h:
        raise SyncError(f"overlap of {hi - lo:.3g} s is too short for the rotation fit (window {h} s); "
                        "use refine=False")
    obj = _RotationFit(ref, dev, lo, hi, grid_dt, h, gap_r, gap_d, off_par)
    off, at_edge, nfev = _minimise_offset(obj, off_par, span)
    # objective on a small offset grid around the optimum, X fixed, per bootstrap block
    e0, ok0, X = obj.residuals(off)
    xs = np.linspace(-grid_dt, grid_dt, 11)
    E = np.empty((len(obj.tau), len(xs)))
    okall = ok0.copy()
    for j, dx in enumerate(xs):
        e, ok, _ = obj.residuals(off + dx, X)
        E[:, j] = e
        okall &= ok
    E = E[okall]
    tau = obj.tau[okall]
    blk = ((tau - tau[0]) // s.block_s).astype(int)
    S, cnt, n_blocks = _block_sums(E, blk)
    sd, nb = _block_bootstrap(S, cnt, xs, s.n_boot, rng)
    Jm = E.mean(axis=0)
    _, a = _parabola_min(xs, Jm)
    nsamp = len(tau)
    n_eff = nsamp * obj.step / h
    curv = float(np.sqrt((Jm.min() / 3.0) / (a * n_eff))) if a > 0 else np.nan
    cands = [v for v in (sd, curv) if np.isfinite(v)]
    unc = max(cands) if cands else grid_dt
    details = dict(pk.details)
    details.update(
        refined_offset_s=off, refine_at_bracket_edge=bool(at_edge), bootstrap_std_s=sd, curvature_std_s=curv,
        n_blocks=n_blocks, n_boot_ok=nb, extrinsic_rotation=X, residual_rms_rad=float(np.sqrt(e0[ok0].mean())),
        refine_window_s=h, refine_step_s=obj.step, objective_evaluations=nfev, outliers_excluded=int(obj.n_outliers),
    )
    if at_edge:
        # the rotation fit disagrees with the correlation by more than the bracket: keep the
        # correlation estimate, widen the uncertainty, and say so
        details["refine_note"] = "rotation-fit optimum at the bracket edge; parabolic peak kept"
        return TimeOffset(off_par, max(unc, abs(off - off_par)), "angular-speed-xcorr", pk.r, pk.n, details)
    return TimeOffset(off, float(unc), "angular-speed-xcorr+rotation-fit", pk.r, nsamp, details)
