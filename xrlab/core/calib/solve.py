"""Extrinsic calibration: device frame in the marker frame, jointly with the world and the clock.

Model (all poses body-to-world, metres, radians)::

    T_W'M(t_dev + offset) @ X = Y @ T_WD(t_dev)

- ``T_W'M``: the reference (motion-capture marker rigid body ``M`` in the mocap world ``W'``),
  interpolated (lerp + slerp, never extrapolated) at the device timestamps plus ``offset``;
- ``T_WD``: the device's own poses (device frame ``D`` in its world ``W``);
- ``X = T_MD``: the device pose in the marker frame. ``X[:3, 3]`` is the **lever arm**, the
  device origin expressed in the marker frame (the authors' ``T_VH``);
- ``Y = T_W'W``: the device world in the mocap world;
- ``offset`` (s): ``t_reference = t_device + offset``.

:func:`calibrate` starts from closed forms (:mod:`xrlab.core.calib.closed_form`), refines all
unknowns together with :func:`scipy.optimize.least_squares` (analytic Jacobian, robust loss),
then, by default, re-solves them by generalised least squares under a noise model of the
device's own tracking drift (:mod:`xrlab.core.calib.noise`): the drift of a headset during the
run is slow and smooth, and ordinary least squares lets it pass for lever arm.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from xrlab.core import frames as _frames
from xrlab.core.align import check_mirror, mirror_message
import xrlab.core.calib.closed_form as cf
from xrlab.core.calib.gls import gls_result
from xrlab.core.calib.result import (Calibration, _lever_arm_block, _named_std_errors, _null_parameters,
                                     _residual_stats)
from xrlab.core.offset import estimate_time_offset
from xrlab.core.rotations import matrix_from_quat, pose_matrix, rotation_angle
from xrlab.core.trajectory import Trajectory
from xrlab.errors import CalibrationError, FrameError, XrlabError

__all__ = ["Calibration", "CalibrationOptions", "calibrate", "calibrate_devices", "ROBUST_LOSSES"]

ROBUST_LOSSES = ("linear", "huber", "soft_l1", "cauchy", "arctan")
NOISE_MODELS = ("arma", "white")

#: least-squares passes per offset window. The analytic Jacobian is the derivative with respect to
#: a left perturbation of the *current* rotations, i.e. the true Jacobian times an invertible 3x3
#: block per rotation, so one pass already reaches the true stationary point; a second pass
#: (re-centred) only runs if a rotation correction was large (> _RECENTRE_RAD).
_MAX_PASSES = 2
_RECENTRE_RAD = 0.05


def _skew(v):
    """(N, 3) -> (N, 3, 3) cross-product matrices."""
    S = np.zeros(v.shape[:-1] + (3, 3))
    S[..., 0, 1], S[..., 0, 2] = -v[..., 2], v[..., 1]
    S[..., 1, 0], S[..., 1, 2] = v[..., 2], -v[..., 0]
    S[..., 2, 0], S[..., 2, 1] = -v[..., 1], v[..., 0]
    return S


def _exp(phi):
    from scipy.spatial.transform import Rotation  # local import: keeps scipy (~0.4 s) out of `import xrlab`

    return Rotation.from_rotvec(phi).as_matrix()


# ------------------------------------------------------------------------------------ problem
class _Problem:
    """Residuals and analytic Jacobian for fixed pairs; parameters are corrections around a centre.

    Parameter vector (``rotation=True``): ``[phi_X(3), p_X(3), phi_Y(3), p_Y(3), (delta)]``;
    ``rotation=False``: ``[p_X(3), phi_Y(3), p_Y(3), (delta)]``. Rotations are left
    perturbations of the centre: ``R_X = exp(phi_X) R_X0`` (``phi_X`` in the marker frame),
    ``R_Y = exp(phi_Y) R_Y0`` (reference world). Residual layout: position residuals (3N, m)
    then, in the full model, ``rotation_weight_m * log(R_A R_X R_B^T R_Y^T)`` (3N, world frame).
    """

    def __init__(self, ref, t_dev, p_b, R_b, *, rotation, refine_time, delta_fixed, rot_w, max_gap,
                 delta_bounds=(-np.inf, np.inf), reference_at_pairs=None):
        self.ref, self.t, self.p_b, self.R_b = ref, t_dev, p_b, R_b
        self.rotation, self.refine_time, self.delta_fixed = rotation, refine_time, delta_fixed
        self.rot_w, self.max_gap = rot_w, max_gap
        self.delta_bounds = delta_bounds
        if refine_time:  # per-segment velocity and body rate of the reference, for d/d offset
            tr = ref.timestamps
            dt = np.diff(tr)
            Rr = ref.rotation_matrices()
            self._t_ref = tr
            self._v_seg = np.diff(ref.positions, axis=0) / dt[:, None]
            self._w_seg = cf.rotvec_from_matrix(np.swapaxes(Rr[:-1], 1, 2) @ Rr[1:]) / dt[:, None]
        self._cache_key = None
        # with a fixed offset the reference at the pairs never changes: (positions, rotation
        # matrices) at t_dev + delta_fixed, given by the caller or interpolated on first use
        self._fixed = None if refine_time else reference_at_pairs
        self.n_params = (12 if rotation else 9) + (1 if refine_time else 0)

    def set_centre(self, R_x0, p_x, R_y0, p_y, delta):
        self.R_x0, self.p_x0, self.R_y0, self.p_y0, self.delta0 = R_x0, p_x, R_y0, p_y, delta
        self._cache_key = None

    def unpack(self, x):
        if self.rotation:
            phi_x, p_x, phi_y, p_y = x[0:3], x[3:6], x[6:9], x[9:12]
            R_x = _exp(phi_x) @ self.R_x0
        else:
            p_x, phi_y, p_y = x[0:3], x[3:6], x[6:9]
            R_x = np.eye(3)
        R_y = _exp(phi_y) @ self.R_y0
        if self.refine_time:
            # the pairs are valid for offsets within delta_bounds only: hold the offset there (a flat
            # residual outside; the caller re-centres when the solution sits on a bound)
            delta = float(np.clip(self.delta0 + x[-1], *self.delta_bounds))
        else:
            delta = self.delta_fixed
        return R_x, self.p_x0 + p_x, R_y, self.p_y0 + p_y, delta

    def x0(self):
        return np.zeros(self.n_params)

    def _eval(self, x):
        key = x.tobytes()
        if key == self._cache_key:
            return self._cache
        R_x, p_x, R_y, p_y, delta = self.unpack(x)
        if self.refine_time or self._fixed is None:
            it = self.ref.interpolate(self.t + delta, max_gap=self.max_gap)
            p_a, R_a = it.positions, matrix_from_quat(it.orientations)
            if not self.refine_time:
                self._fixed = (p_a, R_a)  # the offset is fixed: the reference at the pairs never changes
        else:
            p_a, R_a = self._fixed
        Rap = R_a @ p_x
        q = self.p_b @ R_y.T
        r_p = p_a + Rap - q - p_y
        r_r = None
        if self.rotation:
            E = (R_a @ R_x) @ np.swapaxes(R_y @ self.R_b, 1, 2)
            r_r = cf.rotvec_from_matrix(E)
        self._cache_key, self._cache = key, (delta, R_x, R_y, p_x, R_a, Rap, q, r_p, r_r)
        return self._cache

    def fun(self, x):
        _, _, _, _, _, _, _, r_p, r_r = self._eval(x)
        if r_r is None:
            return r_p.ravel()
        return np.concatenate([r_p.ravel(), self.rot_w * r_r.ravel()])

    def jac(self, x):
        delta, R_x, R_y, p_x, R_a, Rap, q, r_p, r_r = self._eval(x)
        n = len(self.t)
        rows = 2 * n if self.rotation else n
        J = np.zeros((rows, 3, self.n_params))
        o = 3 if self.rotation else 0
        # position block: d/dp_X = R_a, d/dphi_Y = [q]x, d/dp_Y = -I
        J[:n, :, o:o + 3] = R_a
        J[:n, :, o + 3:o + 6] = _skew(q)
        J[:n, :, o + 6:o + 9] = -np.eye(3)
        if self.rotation:
            # rotation block (first order, exact at the centre): d/dphi_X = R_a, d/dphi_Y = -I
            J[n:, :, 0:3] = self.rot_w * R_a
            J[n:, :, 6:9] = -self.rot_w * np.eye(3)
        if self.refine_time and self.delta_bounds[0] < self.delta0 + x[-1] < self.delta_bounds[1]:
            tt = self.t + delta
            seg = np.clip(np.searchsorted(self._t_ref, tt, side="left"), 1, len(self._t_ref) - 1) - 1
            w_world = np.einsum("nij,nj->ni", R_a, self._w_seg[seg])
            J[:n, :, -1] = self._v_seg[seg] + np.cross(w_world, Rap)
            if self.rotation:
                J[n:, :, -1] = self.rot_w * w_world
        return J.reshape(rows * 3, self.n_params)


def _pair_mask(ref, t, delta, window, max_gap):
    """Device times whose reference interpolation stays valid for any offset in delta +- window."""
    tr = ref.timestamps
    lo, hi = t + delta - window, t + delta + window
    ok = (lo >= tr[0]) & (hi <= tr[-1])
    if max_gap is not None and len(tr) > 1:
        bad = np.concatenate([[0], np.cumsum(np.diff(tr) > max_gap)])
        i0 = np.clip(np.searchsorted(tr, lo, side="right") - 1, 0, len(tr) - 1)
        i1 = np.clip(np.searchsorted(tr, hi, side="left"), 0, len(tr) - 1)
        ok &= (bad[i1] - bad[i0]) == 0
    return ok


def _check_frames(ref, dev):
    hands = {_frames.handedness(ref.frame), _frames.handedness(dev.frame)}
    if {"left", "right"} <= hands:
        lh = ref if _frames.handedness(ref.frame) == "left" else dev
        raise FrameError(
            f"trajectory {lh.name!r} is in the left-handed {lh.frame!r} convention and the other is "
            "right-handed; no rigid transform relates them. Convert it first: traj.in_frame('arkit')"
        )


def _check_not_mirrored(ref_pairs, dev_pairs):
    """Refuse a device that is a mirror image of the reference (:func:`xrlab.core.align.check_mirror`:
    positions and world-frame relative rotations, which a lever arm does not change)."""
    mc = check_mirror(ref_pairs, dev_pairs, max_pairs=1000)
    if mc.verdict == "mismatched":  # positions and orientations of opposite handedness
        raise FrameError(mirror_message(ref_pairs, dev_pairs, mc))
    if mc.verdict == "mirrored":
        raise FrameError(
            f"the device trajectory matches the reference only through a reflection ({mc.reason}): one of them "
            "is left-handed (e.g. a Unity log); no rigid extrinsic relates them. Convert it first, e.g. "
            "traj.replace(frame='unity').in_frame('arkit')"
        )


@dataclass(frozen=True)
class CalibrationOptions:
    """Solver settings of :func:`calibrate` (the defaults suit mocap against a headset).

    Attributes
    ----------
    noise : {"arma", "white"}
        ``"arma"`` (default): after the least squares below, re-solve by generalised least
        squares with an ARMA(2, 2) model of each residual component fitted to the residuals
        themselves (:mod:`xrlab.core.calib.noise`), iterated; uncertainties that allow for
        autocorrelated residuals. ``"white"``: stop at the least squares, residuals taken as
        independent (the former solver; fine for white noise, biased by a drifting device).
    noise_order : (int, int)
        ``(p, q)`` of the ARMA model (``noise="arma"``); (2, 2) is a smooth second-order drift
        plus white noise.
    heteroscedastic : bool
        Let the innovation variance of each residual component grow with the reference's speed
        and angular speed (``noise="arma"``; :func:`xrlab.core.calib.noise.fit_variance`): a
        tracker drifts while it moves, less while it holds still.
    bin_s : float
        Grid (s) the residuals are averaged on for the noise model (``noise="arma"``).
    gls_iterations : int
        Most Gauss-Newton steps of each phase of the generalised least squares (``noise="arma"``);
        it stops earlier once no parameter moves by more than 0.1 % of its standard error.
    robust_loss : {"huber", "soft_l1", "cauchy", "arctan", "linear"}
        ``scipy.optimize.least_squares`` loss, applied to each residual component. Under
        ``noise="arma"`` anything but ``"linear"`` also down-weights single-pose glitches in the
        bins (:func:`xrlab.core.calib.noise.outlier_weights`) and whitened residuals beyond
        :data:`xrlab.core.calib.gls.GLS_HUBER_K` innovation standard deviations (Huber).
    f_scale : float, optional
        Residual size (m) where the robust loss turns; default ``3 * 1.4826 * MAD`` of the
        closed-form start's position residuals (at least 0.1 mm).
    max_gap : float or None
        Reference samples further apart than this (s) are not interpolated across.
    rotation_weight_m : float
        Length that scales rotation residuals (full model) in the first least squares: 1 rad of
        rotation misfit costs as much as ``rotation_weight_m`` metres of position misfit (default
        0.1 m: 1 deg ~ 1.7 mm). The generalised least squares weighs each residual component by
        its own noise model instead.
    min_rotation_deg : float
        Refuse the calibration (:class:`~xrlab.errors.CalibrationError`) when the reference's
        relative rotations stay below this (RMS, degrees) about the dominant axis (no rotation) or
        off it (single axis): the hand-eye rotation, and the lever arm along that axis, are then
        not observable.
    time_window_s : float, optional
        Half-width (s) of the bounds on the refined offset around its start; default
        ``clip(5 * uncertainty, 0.05, 1.0)`` (0.2 s without an uncertainty). Hitting a bound
        re-centres and solves again (at most 3 times).
    max_nfev : int
        Function-evaluation limit of each least-squares pass.

    Raises
    ------
    XrlabError
        An unknown ``robust_loss`` (checked on construction).
    """

    noise: str = "arma"
    noise_order: tuple = (2, 2)
    heteroscedastic: bool = True
    bin_s: float = 0.05
    gls_iterations: int = 8
    robust_loss: str = "huber"
    f_scale: float | None = None
    max_gap: float | None = 0.1
    rotation_weight_m: float = 0.1
    min_rotation_deg: float = 2.0
    time_window_s: float | None = None
    max_nfev: int = 200

    def __post_init__(self):
        if self.robust_loss not in ROBUST_LOSSES:
            raise XrlabError(f"robust_loss must be one of {ROBUST_LOSSES}, got {self.robust_loss!r}")
        if self.noise not in NOISE_MODELS:
            raise XrlabError(f"noise must be one of {NOISE_MODELS}, got {self.noise!r}")
        if not (isinstance(self.bin_s, (int, float)) and math.isfinite(self.bin_s) and self.bin_s > 0):
            raise XrlabError(f"bin_s must be positive seconds, got {self.bin_s!r}")
        if not (isinstance(self.gls_iterations, int) and self.gls_iterations >= 1):
            raise XrlabError(f"gls_iterations must be an integer >= 1, got {self.gls_iterations!r}")


def calibrate(ref, dev, *, rotation=True, time_offset=None, refine_time_offset=None, max_offset=None,
              offset_search=None, options=None):
    """Calibrate the device frame in the reference body frame, jointly with world and clock.

    Solves ``T_W'M(t_dev + offset) X = Y T_WD(t_dev)`` for ``X = T_MD``, ``Y = T_W'W`` and,
    optionally, ``offset``.

    Parameters
    ----------
    ref : Trajectory
        Reference body poses ``T_W'M`` (motion-capture marker rigid body, robot tool...), on the
        reference clock. Right-handed.
    dev : Trajectory
        Device poses ``T_WD`` in the device's own world, on the device clock. Right-handed
        (convert Unity logs with ``dev.in_frame("arkit")`` first; a declared left-handed frame,
        or positions that only a reflection fits, raise :class:`~xrlab.errors.FrameError`).
    rotation : bool
        Estimate the rotation of ``X`` (needs orientation data and rotation about two axes).
        ``False`` is the authors' model: ``X = [I | t]``, positions only.
    time_offset : None, "estimate" or float
        ``None``: clocks already agree (offset 0, fixed). A float: a known offset (s), fixed.
        ``"estimate"``: :func:`xrlab.core.offset.estimate_time_offset` gives the start, then the
        least squares refines it (``t_reference = t_device + offset``).
    refine_time_offset : bool, optional
        Refine the offset in the least squares. Default: True for ``"estimate"`` in the full
        model, False otherwise (the translation-only model keeps the offset the rotations gave,
        with its uncertainty: positions alone let the drift pull it);
        ``time_offset=<float>, refine_time_offset=True`` starts from a known rough offset (e.g.
        the sync protocol's) and refines it.
    max_offset : float or (float, float), optional
        With ``"estimate"``: the search range of ``estimate_time_offset`` (seconds).
    offset_search : OffsetSearch, optional
        With ``"estimate"``: the settings of ``estimate_time_offset``.
    options : CalibrationOptions, optional
        Robust loss, gap, weights, observability threshold, offset window and evaluation limit
        (default ``CalibrationOptions()``).

    Returns
    -------
    Calibration

    Raises
    ------
    CalibrationError
        Too few pairs, or motion that does not excite the rotation (see
        ``CalibrationOptions.min_rotation_deg``).
    FrameError
        Left-handed against right-handed data.

    Notes
    -----
    Closed-form start: the offset (if asked), the hand-eye rotation of ``X`` from relative
    rotations between key frames (Park & Martin's log-map ``AX = XB``, solved exactly as a
    Wahba problem by SVD; :func:`xrlab.core.calib.closed_form.hand_eye_rotation`), ``R_Y`` as the
    chordal mean of ``R_A R_X R_B^T``, then the lever arm and world translation by linear least
    squares. With ``rotation=False``: ``R_X = I`` and Umeyama alternated with the linear lever
    arm. Then ``least_squares`` (trf, analytic Jacobian) over ``X`` (6; 3 without rotation),
    ``Y`` (6) and the offset (1). Rotations are left perturbations of the current estimate, so
    the analytic Jacobian equals the true one up to an invertible 3x3 block per rotation and one
    pass reaches the true stationary point (a re-centred second pass runs only after a rotation
    correction above 0.05 rad). Residual layout: 3 position components (m) per pair, then, in
    the full model, 3 rotation components ``rotation_weight_m * log(R_A R_X R_B^T R_Y^T)``.
    The standard errors are evaluated at the solution, where the Jacobian is exact.

    With ``options.noise="arma"`` (the default) that solution is the start of a generalised least
    squares (:mod:`xrlab.core.calib.noise`): the residuals of each component (3 position, 3
    rotation) and the matching Jacobian rows are averaged on a ``bin_s`` grid, an ARMA(2, 2) is
    fitted to each residual series, the series and the Jacobian are whitened by it, and the
    Gauss-Newton step is the least squares of the whitened problem; noise models and parameters
    are re-fitted until the step is below 1e-7. Every component is then weighted by its own
    noise, so the rotations, which a drifting position does not disturb, set the clock offset,
    and the position drift's slow wander is not taken for lever arm. On the simulator's 60 s
    calibration runs (``benchmarks/bench_calib_truth.py``) this halves the lever-arm error of the
    ordinary least squares and reaches within about 15 % of the best any estimator can do there
    (a generalised least squares that knows the true noise covariance).

    Examples
    --------
    >>> from xrlab.sim.calibration import simulate_calibration_run
    >>> run = simulate_calibration_run(duration_s=20, seed=1)
    >>> cal = calibrate(run.reference, run.device)
    >>> bool(abs(cal.lever_arm_m - run.lever_arm_m).max() < 1e-3)
    True
    """
    if not isinstance(ref, Trajectory) or not isinstance(dev, Trajectory):
        raise XrlabError("calibrate(ref, dev) takes two Trajectory objects")
    opt = CalibrationOptions() if options is None else options
    if not isinstance(opt, CalibrationOptions):
        raise XrlabError(f"options must be a CalibrationOptions, got {type(opt).__name__}")
    _check_frames(ref, dev)
    if len(ref) < 3 or len(dev) < 3:
        raise CalibrationError(f"calibration needs at least 3 poses per trajectory, got {len(ref)} reference and {len(dev)} device")
    notes = []
    delta0, uncertainty, refine = _start_offset(ref, dev, time_offset, refine_time_offset, max_offset,
                                                offset_search, notes)
    keep_estimate = time_offset == "estimate" and refine_time_offset is None and not rotation
    if keep_estimate:
        # positions alone would let the drift, which correlates with the velocity, pull the offset
        # by milliseconds: the translation-only model keeps the one the rotations gave
        refine = False
        notes.append("translation-only model: the offset from the rotations (estimate_time_offset) is kept, "
                     "not refined on the positions")
    if opt.time_window_s is None:
        window = float(np.clip(5 * uncertainty, 0.05, 1.0)) if uncertainty is not None else 0.2
    else:
        window = float(opt.time_window_s)
    window = window if refine else 0.0

    cal = _solve(ref, dev, rotation, delta0, window, refine, opt, notes)
    if keep_estimate and uncertainty is not None:
        cal = dataclasses.replace(cal, time_offset_estimated=True,
                                  std_errors={**cal.std_errors, "time_offset_s": float(uncertainty)})
    return cal


def _solve(ref, dev, rotation, delta0, window, refine, opt, notes):
    """The least squares, then (``noise="arma"``) the generalised least squares from it."""
    # the generalised least squares refines the offset itself; its start holds it (an ordinary least
    # squares lets the position drift, which correlates with the velocity, pull it by milliseconds)
    ls = _least_squares(ref, dev, rotation, delta0, window, refine and opt.noise == "white", opt, notes)
    if opt.noise == "white":
        return _result(ls.prob, ls.solution, ls.delta, ls.t, dev, rotation, refine, ls.f_scale, ls.res, ls.passes,
                       ls.init, notes, opt)
    prob = ls.prob
    if refine:
        prob = _Problem(ref, ls.t, ls.prob.p_b, ls.prob.R_b, rotation=rotation, refine_time=True,
                        delta_fixed=ls.delta, rot_w=opt.rotation_weight_m, max_gap=opt.max_gap,
                        delta_bounds=(ls.delta - window, ls.delta + window))
    return gls_result(prob, ls.solution, ls.delta, ls.t, dev, rotation, refine, ls.f_scale, ls.res, ls.passes,
                       ls.init, notes, opt)


@dataclass(frozen=True, eq=False)
class _LeastSquares:
    """The ordinary least squares' outcome: the problem, ``(R_x, p_x, R_y, p_y)``, the offset (s),
    the pair times, scipy's result, the passes, the closed-form start and the robust scale (m)."""

    prob: object
    solution: tuple
    delta: float
    t: np.ndarray
    res: object
    passes: int
    init: dict
    f_scale: float


def _least_squares(ref, dev, rotation, delta0, window, refine, opt, notes):
    """The closed-form start and the robust least squares within the offset window, re-centred
    (at most 3 times) when a refined offset runs into the window's edge."""
    R_b_all = dev.rotation_matrices()
    passes = 0
    for attempt in range(3):
        t, p_b, R_b, it, p_a, R_a, mask = _pairs(ref, dev, R_b_all, delta0, window, opt.max_gap)
        if attempt == 0:
            _check_not_mirrored(it, dev[mask])
            R_x, p_x, R_y, p_y, init, fs = _closed_form_start(p_a, R_a, p_b, R_b, rotation, delta0, opt)
        prob = _Problem(ref, t, p_b, R_b, rotation=rotation, refine_time=refine, delta_fixed=delta0,
                        rot_w=opt.rotation_weight_m, max_gap=opt.max_gap,
                        delta_bounds=(delta0 - window, delta0 + window),
                        reference_at_pairs=None if refine else (p_a, R_a))
        (R_x, p_x, R_y, p_y, delta_centre, delta_new, hit_bound, res, n_passes) = _solve_window(
            prob, (R_x, p_x, R_y, p_y), delta0, window, refine, rotation, fs, opt)
        passes += n_passes
        if not hit_bound:
            return _LeastSquares(prob, (R_x, p_x, R_y, p_y), delta_centre, t, res, passes, init, fs)
        notes.append(f"offset reached the bound {delta_new:.4f} s of the search window; re-centred")
        delta0 = delta_new
    raise CalibrationError(
        f"the time offset kept running to the edge of its search window (last {delta_new:.3f} s): the start "
        "from estimate_time_offset is probably wrong; pass a better time_offset or a larger time_window_s"
    )


def _start_offset(ref, dev, time_offset, refine_time_offset, max_offset, offset_search, notes):
    """The starting offset (s), its uncertainty (s or None) and whether the solve refines it."""
    uncertainty = None
    if isinstance(time_offset, str):
        if time_offset != "estimate":
            raise XrlabError(f"time_offset must be None, 'estimate' or seconds, got {time_offset!r}")
        est = estimate_time_offset(ref, dev, max_offset=max_offset, search=offset_search)
        unc = float(est.uncertainty_s)
        delta0, uncertainty = float(est.offset_s), (unc if np.isfinite(unc) else None)
        refine = True if refine_time_offset is None else bool(refine_time_offset)
        notes.append(f"time offset start {delta0:.4f} s from estimate_time_offset"
                     + (f" (+- {uncertainty:.4f} s)" if uncertainty is not None else ""))
    else:
        delta0 = 0.0 if time_offset is None else float(time_offset)
        if not math.isfinite(delta0):
            raise XrlabError(f"time_offset must be finite, got {time_offset!r}")
        refine = bool(refine_time_offset)
    return delta0, uncertainty, refine


def _pairs(ref, dev, R_b_all, delta0, window, max_gap):
    """The device poses whose reference interpolation is valid across the offset window, and the
    reference interpolated at them (``t + delta0``)."""
    t_all = dev.timestamps
    mask = _pair_mask(ref, t_all, delta0, window, max_gap)
    n_pairs = int(mask.sum())
    if n_pairs < 10:
        raise CalibrationError(
            f"only {n_pairs} of {len(dev)} device poses fall inside the reference (at t_dev + {delta0:.3f} s, "
            f"no gap > {max_gap} s): check the time offset (t_reference = t_device + offset) and that both "
            "recordings cover the same run"
        )
    t = t_all[mask]
    p_b, R_b = dev.positions[mask], R_b_all[mask]
    it = ref.interpolate(t + delta0, max_gap=max_gap)
    p_a, R_a = it.positions, matrix_from_quat(it.orientations)
    return t, p_b, R_b, it, p_a, R_a, mask


def _closed_form_start(p_a, R_a, p_b, R_b, rotation, delta0, opt):
    """Observability checks, the closed-form ``X``, ``Y`` and the robust-loss scale ``f_scale`` (m)."""
    init = {}
    if rotation:
        alpha, beta = cf.relative_rotation_vectors(R_a, R_b)
        exc = cf.rotation_excitation(alpha)
        cf.check_rotation_observable(exc, opt.min_rotation_deg)
        init["excitation_rms_deg"] = exc.rms_deg.copy()
    cf.check_lever_arm_observable(R_a, opt.min_rotation_deg, rotation_fixed=not rotation)
    if rotation:
        R_x, he_rms = cf.hand_eye_rotation(alpha, beta)
        R_y = cf.world_rotation(R_a, R_x, R_b)
        p_x, p_y = cf.linear_translations(p_a, R_a, p_b, R_y)
        init["hand_eye_rms_deg"] = float(np.degrees(he_rms))
    else:
        R_x = np.eye(3)
        p_x, R_y, p_y = cf.alternate_translation_only(p_a, R_a, p_b)
    init.update(lever_arm_m=p_x.copy(), rotation_deg=float(np.degrees(rotation_angle(R_x))),
                time_offset_s=delta0)
    r0 = p_a + R_a @ p_x - p_b @ R_y.T - p_y
    init["residual_rmse_m"] = float(np.sqrt(np.mean(np.sum(r0 ** 2, 1))))
    if opt.f_scale is None:
        dev_c = r0 - np.median(r0, axis=0)
        fs = max(3.0 * 1.4826 * float(np.median(np.abs(dev_c))), 1e-4)
    else:
        fs = float(opt.f_scale)
    return R_x, p_x, R_y, p_y, init, fs


def _solve_window(prob, start, delta0, window, refine, rotation, fs, opt):
    """Least squares within one offset window (re-centred passes); reports whether the offset
    ran into a bound of the window."""
    from scipy.optimize import least_squares  # local import: keeps scipy (~0.4 s) out of `import xrlab`

    R_x, p_x, R_y, p_y = start
    delta_centre = delta_new = delta0
    hit_bound = False
    passes = 0
    for _ in range(_MAX_PASSES):
        prob.set_centre(R_x, p_x, R_y, p_y, delta_centre)
        res = least_squares(prob.fun, prob.x0(), jac=prob.jac, method="trf",
                            loss=opt.robust_loss, f_scale=fs, x_scale="jac", max_nfev=opt.max_nfev)
        passes += 1
        R_x, p_x, R_y, p_y, delta_new = prob.unpack(res.x)
        rot_step = np.linalg.norm(res.x[0:3]) if rotation else 0.0
        rot_step = max(rot_step, np.linalg.norm(res.x[6:9] if rotation else res.x[3:6]))
        delta_centre = delta_new
        if refine and (delta_new - (delta0 - window) < 1e-3 * window or (delta0 + window) - delta_new < 1e-3 * window):
            hit_bound = True
            break
        if rot_step < _RECENTRE_RAD:
            break
    return R_x, p_x, R_y, p_y, delta_centre, delta_new, hit_bound, res, passes


def _result(prob, solution, delta_centre, t, dev, rotation, refine, fs, res, passes, init, notes, opt):
    """Residuals, statistics and standard errors at the solution (x = 0: centre = solution)."""
    R_x, p_x, R_y, p_y = solution
    prob.set_centre(R_x, p_x, R_y, p_y, delta_centre)
    x = prob.x0()
    r = prob.fun(x)
    J = prob.jac(x)
    n = len(t)
    stats, r_p, rot_deg = _residual_stats(r, n, rotation, fs, opt)
    std, undetermined, cov = _std_errors(J, r, n, rotation, refine)
    if undetermined:
        notes.append("the Jacobian at the solution is singular: no standard error (NaN) for "
                     + ", ".join(undetermined) + " (not determined by the data)")
    X = pose_matrix(R_x, p_x)
    Y = pose_matrix(R_y, p_y)
    return Calibration(
        extrinsic=X, world=Y, time_offset_s=float(delta_centre), time_offset_estimated=refine,
        rotation_estimated=bool(rotation), residual_rmse_m=stats["rmse"], residual_stats=stats,
        n_pairs=n, n_device=len(dev), std_errors=std, initial=init,
        solver={"loss": opt.robust_loss, "f_scale_m": fs, "nfev": int(res.nfev), "cost": float(res.cost),
                "status": int(res.status), "message": str(res.message), "passes": passes,
                "rotation_weight_m": opt.rotation_weight_m, "max_gap_s": opt.max_gap},
        notes=notes, pair_times_s=t.copy(), position_residuals_m=r_p.copy(), rotation_residuals_deg=rot_deg,
        noise={"model": "white"}, lever_arm_covariance_m2=_lever_arm_block(cov, rotation),
    )


def _std_errors(J, r, n, rotation, refine):
    """Sandwich covariance ``(J^T J)^-1 J^T S J (J^T J)^-1`` with one variance per residual block.

    Returns ``(std_errors, undetermined, covariance)``. When ``J^T J`` is singular, a parameter with a
    component along its null space has no finite variance: its standard error is NaN (the
    pseudo-inverse would give 0 there) and its name is listed in ``undetermined``.
    """
    m, k = J.shape
    blocks = [slice(0, 3 * n)] + ([slice(3 * n, 6 * n)] if rotation else [])
    JtJ = J.T @ J
    undetermined = np.zeros(k, bool)
    try:
        inv = np.linalg.inv(JtJ)
    except np.linalg.LinAlgError:
        inv = np.linalg.pinv(JtJ)
        undetermined = _null_parameters(JtJ)
    meat = np.zeros((k, k))
    for b in blocks:
        nb = b.stop - b.start
        s2 = float(r[b] @ r[b]) / max(nb - k * nb / m, 1.0)
        meat += s2 * (J[b].T @ J[b])
    cov = inv @ meat @ inv
    return (*_named_std_errors(cov, undetermined, rotation, refine), cov)


def calibrate_devices(dev_a, dev_b, **kwargs):
    """The rigid transform between two device frames mounted on one rig, each in its own world.

    The same maths as :func:`calibrate` with ``dev_a`` as the reference:
    ``T_WaA(t_b + offset) @ X = Y @ T_WbB(t_b)``, so ``X = T_AB`` (device B's frame in device A's
    frame), ``Y = T_WaWb`` and ``t_a = t_b + offset``. This is what using one headset (e.g. the
    Apple Vision Pro) as ground truth for another needs.

    Parameters
    ----------
    dev_a : Trajectory
        The device used as the reference (right-handed).
    dev_b : Trajectory
        The other device (right-handed).
    **kwargs
        As for :func:`calibrate`.

    Returns
    -------
    Calibration
        ``extrinsic`` is ``T_AB``; ``lever_arm_m`` is B's origin in A's frame.
    """
    cal = calibrate(dev_a, dev_b, **kwargs)
    notes = list(cal.notes) + [f"device-to-device: extrinsic = T_AB ({dev_b.name or 'B'} in {dev_a.name or 'A'} frame)"]
    return dataclasses.replace(cal, notes=notes)
