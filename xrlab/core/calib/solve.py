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
from dataclasses import dataclass, field

import numpy as np

from xrlab.core import frames as _frames
from xrlab.core.align import check_mirror, mirror_message
import xrlab.core.calib.closed_form as cf
from xrlab.core.calib import noise as _noise
from xrlab.core.offset import estimate_time_offset
from xrlab.core.rotations import matrix_from_quat, pose_matrix, rotation_angle
from xrlab.core.trajectory import Trajectory
from xrlab.errors import CalibrationError, FrameError, XrlabError

__all__ = ["Calibration", "CalibrationOptions", "calibrate", "calibrate_devices", "ROBUST_LOSSES"]

ROBUST_LOSSES = ("linear", "huber", "soft_l1", "cauchy", "arctan")
NOISE_MODELS = ("arma", "white")
#: generalised least squares: whitened residuals beyond this many innovation standard deviations
#: are down-weighted (Huber) unless ``robust_loss="linear"``: a relocalisation jump or a glitch
#: is one outlier after whitening, not a step the whole fit bends to
GLS_HUBER_K = 3.0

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


# ------------------------------------------------------------------------------------ result
@dataclass(frozen=True, eq=False)
class Calibration:
    """The result of :func:`calibrate`.

    Attributes
    ----------
    extrinsic : ndarray (4, 4)
        ``X = T_MD``: the device pose in the reference body (marker) frame.
    world : ndarray (4, 4)
        ``Y = T_W'W``: the device world in the reference world.
    time_offset_s : float
        ``t_reference = t_device + time_offset_s``.
    time_offset_estimated : bool
        Whether the offset was estimated (True) or given and held fixed.
    rotation_estimated : bool
        False for the authors' translation-only model (rotation of ``X`` fixed to identity).
    residual_rmse_m : float
        RMSE of the position residual norms ``|p(T_W'M X) - p(Y T_WD)|`` over the pairs, metres.
    residual_stats : dict
        Position residual norms (m): ``rmse mean median std p95 max``; rotation residual angles
        (deg, full model only): ``rot_rmse_deg rot_median_deg rot_max_deg``; ``lag1_autocorr``
        of the position residuals and ``std_error_inflation_ar1`` (see ``std_errors``);
        ``n_downweighted`` residual components beyond ``f_scale``.
    n_pairs : int
        Device samples used (the reference was interpolable at ``t_dev + offset``).
    n_device : int
        Device samples given; ``n_device - n_pairs`` were outside the reference or in a gap.
    std_errors : dict
        1-sigma standard errors: ``lever_arm_m`` (3), ``rotation_deg`` (3, small rotations of
        ``X`` about the marker axes; full model only), ``world_translation_m`` (3),
        ``world_rotation_deg`` (3), ``time_offset_s`` (when estimated). Under the default
        ``noise="arma"`` they allow for the residuals' autocorrelation: the larger, direction by
        direction, of the generalised least squares' own covariance and a spectral sandwich
        estimate (:mod:`xrlab.core.calib.noise`). Under ``noise="white"`` they assume independent
        residuals (one ``sigma`` per residual block) and are optimistic for tracked poses:
        ``residual_stats["std_error_inflation_ar1"]`` gives a rough AR(1) correction.
    initial : dict
        The closed-form start (lever arm, rotation, offset) before the nonlinear refinement.
    solver : dict
        ``least_squares`` summary: loss, f_scale, nfev, cost, status, message, passes.
    notes : list of str
        Conversions applied and other things a user should know.
    noise : dict
        The residual noise model: ``model`` (``"arma(2,2)"`` or ``"white"``), ``bin_s``, and per
        residual component (``position_x`` ... ``rotation_z``) its ARMA coefficients and
        innovation standard deviation; ``iterations`` of the generalised least squares.
    lever_arm_covariance_m2 : ndarray (3, 3) or None
        Covariance of the lever arm, m^2: the same estimate as ``std_errors["lever_arm_m"]``.
    dof : float
        Degrees of freedom of that covariance (Satterthwaite, the smallest over its principal
        directions; ``inf`` under ``noise="white"``): the confidence region of
        :meth:`lever_arm_region_threshold` allows for the covariance's own uncertainty.
    time_offset_dof : float
        The same for the time offset's standard error.
    pair_times_s : ndarray (n_pairs,)
        Device timestamps of the pairs (device clock).
    position_residuals_m : ndarray (n_pairs, 3)
        Per-pair position residuals in the reference world, metres.
    rotation_residuals_deg : ndarray (n_pairs,) or None
        Per-pair rotation residual angles, degrees (full model only).
    """

    extrinsic: np.ndarray
    world: np.ndarray
    time_offset_s: float
    time_offset_estimated: bool
    rotation_estimated: bool
    residual_rmse_m: float
    residual_stats: dict
    n_pairs: int
    n_device: int
    std_errors: dict
    initial: dict = field(default_factory=dict)
    solver: dict = field(default_factory=dict)
    notes: list = field(default_factory=list)
    noise: dict = field(default_factory=dict)
    lever_arm_covariance_m2: np.ndarray | None = None
    dof: float = float("inf")
    time_offset_dof: float = float("inf")
    pair_times_s: np.ndarray | None = None
    position_residuals_m: np.ndarray | None = None
    rotation_residuals_deg: np.ndarray | None = None

    @property
    def lever_arm_m(self):
        """(3,) the device origin in the marker frame, metres."""
        return self.extrinsic[:3, 3].copy()

    @property
    def rotation_deg(self):
        """Angle of the rotation of ``X`` (device axes vs marker axes), degrees."""
        return float(np.degrees(rotation_angle(self.extrinsic[:3, :3])))

    def lever_arm_region_threshold(self, level=0.95):
        """The bound on ``d^T C^-1 d`` (``C`` = :attr:`lever_arm_covariance_m2`) of the ``level``
        confidence region of the lever arm: Hotelling's ``3 nu / (nu - 2) F(3, nu - 2)`` with
        ``nu`` = :attr:`dof`, the chi-square(3) quantile for ``nu = inf``."""
        from scipy import stats  # local import: keeps scipy (~0.4 s) out of `import xrlab`

        nu = float(self.dof)
        if not math.isfinite(nu):
            return float(stats.chi2.ppf(level, 3))
        if nu <= 3:
            return float("inf")
        return float(3 * nu / (nu - 2) * stats.f.ppf(level, 3, nu - 2))

    def lever_arm_in_region(self, lever_arm_m, level=0.95):
        """Whether a lever arm (3 numbers, m) lies in the ``level`` confidence region."""
        d = np.asarray(lever_arm_m, dtype=float) - self.lever_arm_m
        C = self.lever_arm_covariance_m2
        if C is None:
            return False
        return bool(d @ np.linalg.solve(C, d) <= self.lever_arm_region_threshold(level))

    def time_offset_interval(self, level=0.95):
        """``(lo, hi)`` seconds: the offset's two-sided ``level`` interval (Student's t with
        :attr:`time_offset_dof`), or None when the offset was not estimated."""
        from scipy import stats  # local import: keeps scipy (~0.4 s) out of `import xrlab`

        se = self.std_errors.get("time_offset_s")
        if se is None:
            return None
        nu = float(self.time_offset_dof)
        q = stats.norm.ppf(0.5 + level / 2) if not math.isfinite(nu) else stats.t.ppf(0.5 + level / 2, max(nu, 1.0))
        return (self.time_offset_s - q * se, self.time_offset_s + q * se)

    def apply_to_reference(self, ref, *, to_device_clock=False):
        """The device-centred ground truth: ``T_W'M(t) @ X`` (``ref.transform(X, right=True)``).

        Parameters
        ----------
        ref : Trajectory
            Reference (marker) poses, on the reference clock.
        to_device_clock : bool
            Also shift the timestamps by ``-time_offset_s`` onto the device clock.
        """
        out = ref.transform(self.extrinsic, right=True)
        if to_device_clock:
            out = out.shifted(-self.time_offset_s)
        meta = dict(ref.meta, calibration="T_W'M @ X (device-centred ground truth)")
        return out.replace(name=f"{ref.name}@device" if ref.name else "reference@device", meta=meta)

    def apply_to_device(self, dev, *, to_reference_clock=True):
        """The device trajectory in the reference world: ``Y @ T_WD`` (optionally on the reference clock)."""
        out = dev.transform(self.world)
        if to_reference_clock:
            out = out.shifted(self.time_offset_s)
        return out.replace(meta=dict(dev.meta, calibration="Y @ T_WD (device in the reference world)"))

    def to_dict(self):
        """A JSON-ready summary (lists and floats only; per-pair residual arrays are left out)."""
        return {
            "model": "T_W'M(t_device + time_offset_s) @ extrinsic = world @ T_WD(t_device)",
            "time_offset_s": float(self.time_offset_s),
            "time_offset_convention": "t_reference = t_device + time_offset_s",
            "time_offset_estimated": bool(self.time_offset_estimated),
            "rotation_estimated": bool(self.rotation_estimated),
            "lever_arm_m": [float(v) for v in self.lever_arm_m],
            "rotation_deg": self.rotation_deg,
            "extrinsic": np.asarray(self.extrinsic, float).tolist(),
            "world": np.asarray(self.world, float).tolist(),
            "residual_rmse_m": float(self.residual_rmse_m),
            "residual_stats": {k: (int(v) if isinstance(v, (int, np.integer)) else float(v))
                               for k, v in self.residual_stats.items()},
            "n_pairs": int(self.n_pairs),
            "n_device": int(self.n_device),
            "std_errors": {k: (None if v is None else (float(v) if np.ndim(v) == 0 else [float(x) for x in v]))
                           for k, v in self.std_errors.items()},
            "initial": _jsonable(self.initial),
            "solver": _jsonable(self.solver),
            "noise": _jsonable(self.noise),
            "lever_arm_covariance_m2": (None if self.lever_arm_covariance_m2 is None
                                        else np.asarray(self.lever_arm_covariance_m2, float).tolist()),
            "dof": _finite_or_none(self.dof),
            "time_offset_dof": _finite_or_none(self.time_offset_dof),
            "lever_arm_region_95": {"threshold": _finite_or_none(self.lever_arm_region_threshold(0.95)),
                                    "rule": "(l - lever_arm_m)^T inv(lever_arm_covariance_m2) (l - lever_arm_m) <= threshold"},
            "time_offset_interval_95_s": (None if self.time_offset_interval(0.95) is None
                                          else [float(v) for v in self.time_offset_interval(0.95)]),
            "notes": list(self.notes),
        }

    def summary(self):
        """A few human-readable lines (mm, degrees, ms)."""
        se = self.std_errors
        la = self.lever_arm_m * 1e3
        lines = [
            f"lever arm (marker frame): ({la[0]:.2f}, {la[1]:.2f}, {la[2]:.2f}) mm"
            + (f"  +- ({', '.join(f'{v * 1e3:.2f}' for v in se['lever_arm_m'])}) mm" if se.get("lever_arm_m") is not None else ""),
            f"rotation of X: {self.rotation_deg:.3f} deg" + ("" if self.rotation_estimated else " (fixed: translation-only model)"),
            f"time offset: {self.time_offset_s * 1e3:.2f} ms (t_reference = t_device + offset)"
            + (f" +- {se['time_offset_s'] * 1e3:.3f} ms" if se.get("time_offset_s") is not None else " (fixed)"),
            f"residual RMSE: {self.residual_rmse_m * 1e3:.2f} mm over {self.n_pairs} pairs"
            + (f"; rotation RMSE {self.residual_stats['rot_rmse_deg']:.3f} deg" if self.rotation_estimated else ""),
        ]
        return "\n".join(lines)


def _finite_or_none(v):
    return float(v) if math.isfinite(float(v)) else None


def _jsonable(d):
    out = {}
    for k, v in d.items():
        if isinstance(v, np.ndarray):
            out[k] = v.tolist()
        elif isinstance(v, (np.floating, np.integer)):
            out[k] = v.item()
        elif isinstance(v, dict):
            out[k] = _jsonable(v)
        elif isinstance(v, (list, tuple)):
            out[k] = [x.item() if isinstance(x, (np.floating, np.integer)) else x for x in v]
        else:
            out[k] = v
    return out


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
        :data:`GLS_HUBER_K` innovation standard deviations (Huber).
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
        Refine the offset in the least squares. Default: True for ``"estimate"``, False otherwise;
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
    if opt.time_window_s is None:
        window = float(np.clip(5 * uncertainty, 0.05, 1.0)) if uncertainty is not None else 0.2
    else:
        window = float(opt.time_window_s)
    window = window if refine else 0.0

    # the generalised least squares refines the offset itself; its start holds it (an ordinary least
    # squares lets the position drift, which correlates with the velocity, pull it by milliseconds)
    ls = _least_squares(ref, dev, rotation, delta0, window, refine and opt.noise == "white", opt, notes)
    if opt.noise == "white":
        return _result(ls.prob, ls.solution, ls.delta, ls.t, dev, rotation, refine, ls.f_scale, ls.res, ls.passes,
                       ls.init, notes, opt)
    prob = ls.prob
    if refine:
        prob = _Problem(ref, ls.t, ls.prob.p_b, ls.prob.R_b, rotation=rotation, refine_time=True, delta_fixed=ls.delta,
                        rot_w=opt.rotation_weight_m, max_gap=opt.max_gap,
                        delta_bounds=(ls.delta - window, ls.delta + window))
    return _gls_result(prob, ls.solution, ls.delta, ls.t, dev, rotation, refine, ls.f_scale, ls.res, ls.passes,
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


def _residual_stats(r, n, rotation, fs, opt):
    """Position (m) and rotation (deg) residual statistics at the solution, with the lag-1
    autocorrelation of the position residuals."""
    r_p = r[:3 * n].reshape(n, 3)
    norms = np.linalg.norm(r_p, axis=1)
    stats = {
        "rmse": float(np.sqrt(np.mean(norms ** 2))),
        "mean": float(norms.mean()),
        "median": float(np.median(norms)),
        "std": float(norms.std()),
        "p95": float(np.percentile(norms, 95)),
        "max": float(norms.max()),
    }
    rot_deg = None
    if rotation:
        r_r = r[3 * n:].reshape(n, 3) / opt.rotation_weight_m
        rot_deg = np.degrees(np.linalg.norm(r_r, axis=1))
        stats.update(rot_rmse_deg=float(np.sqrt(np.mean(rot_deg ** 2))), rot_median_deg=float(np.median(rot_deg)),
                     rot_max_deg=float(rot_deg.max()))
    rc = r_p - r_p.mean(axis=0)
    den = float(np.sum(rc * rc))
    rho = float(np.sum(rc[1:] * rc[:-1]) / den) if den > 0 else 0.0
    stats["lag1_autocorr"] = rho
    rho_c = min(max(rho, 0.0), 0.999)
    stats["std_error_inflation_ar1"] = float(np.sqrt((1 + rho_c) / (1 - rho_c)))
    stats["n_downweighted"] = int(np.sum(np.abs(r) > fs)) if opt.robust_loss != "linear" else 0
    return stats, r_p, rot_deg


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


#: residual components in the order of the residual vector (3 position, then 3 rotation)
_COMPONENTS = ("position_x", "position_y", "position_z", "rotation_x", "rotation_y", "rotation_z")


def _whitened(t, r, J, n, rotation, opt, drivers, models=None, start=None):
    """Bin, model and whiten every residual component: ``(pieces, models)`` where ``pieces`` is a
    list of ``(whitened residual, whitened Jacobian)`` per component and segment and ``models``
    ``{component: (Arma, variance coefficients)}``. The innovations are scaled by the variance the
    motion ``drivers`` (per pose: the reference's speed and angular speed) predict for them
    (:func:`xrlab.core.calib.noise.fit_variance`). ``models`` given: whiten by them instead of
    fitting new ones; ``start`` given (models of an earlier iterate): fit new ones from them."""
    k = J.shape[1]
    blocks = [(r[:3 * n].reshape(n, 3), J[:3 * n].reshape(n, 3, k))]
    if rotation:
        blocks.append((r[3 * n:].reshape(n, 3), J[3 * n:].reshape(n, 3, k)))
    nd = drivers.shape[1]
    pieces, fitted = [], {}
    for b, (rb, Jb) in enumerate(blocks):
        both = np.concatenate([rb[:, :, None], Jb, np.repeat(drivers[:, None, :], 3, axis=1)], axis=2)
        w = _noise.outlier_weights(rb) if opt.robust_loss != "linear" else None
        segments = [seg for seg in _noise.bin_series(t, both, opt.bin_s, weights=w)
                    if len(seg) > _noise.BURN_IN + 20]
        if not segments:
            raise CalibrationError(f"too few {opt.bin_s} s bins for a noise model; a longer recording, or "
                                   "CalibrationOptions(noise='white')")
        for ax in range(3):
            name = _COMPONENTS[3 * b + ax]
            if models is None:
                arma = _noise.fit_arma(np.concatenate([seg[:, ax, 0] for seg in segments]),
                                       p=opt.noise_order[0], q=opt.noise_order[1],
                                       start=None if start is None else start[name][0])
                e = np.concatenate([_noise.whiten(seg[:, ax, 0], arma) for seg in segments])
                d = np.concatenate([seg[_noise.BURN_IN:, ax, -nd:] for seg in segments])
                fitted[name] = (arma, _noise.fit_variance(e, d) if opt.heteroscedastic else None)
            arma, coef = (fitted if models is None else models)[name]
            for seg in segments:
                wz = _noise.whiten(seg[:, ax, :-nd], arma)
                if coef is not None:
                    wz = wz * _noise.variance_scale(seg[_noise.BURN_IN:, ax, -nd:], coef)[:, None]
                pieces.append((wz[:, 0], wz[:, 1:]))
    return pieces, (fitted if models is None else models)


def _motion_drivers(prob, t, delta):
    """Per pair: the reference's speed (m/s) and angular speed (rad/s), from its interpolation."""
    it = prob.ref.interpolate(t + delta, max_gap=prob.max_gap)
    speed = np.linalg.norm(np.gradient(it.positions, t, axis=0), axis=1)
    R = matrix_from_quat(it.orientations)
    ang = np.zeros(len(t))
    if len(t) > 1:
        step = np.linalg.norm(cf.rotvec_from_matrix(np.swapaxes(R[:-1], 1, 2) @ R[1:]), axis=1) / np.diff(t)
        ang[1:] += step
        ang[:-1] += step
        ang[1:-1] /= 2.0
    return np.column_stack([speed, ang])


def _huber_weights(e, robust):
    """Square roots of the Huber weights of standardised (whitened) residuals, or ones."""
    if not robust:
        return np.ones_like(e)
    return np.sqrt(np.minimum(1.0, GLS_HUBER_K / np.maximum(np.abs(e), 1e-300)))


#: the generalised least squares stops when no parameter moves by more than this share of its
#: standard error
_GLS_TOL = 1e-3


def _gls_step(prob, state, t, n, rotation, opt, drivers, models, free, start=None):
    """One Gauss-Newton step of the whitened problem over the parameters ``free`` (a mask), the
    noise models fitted anew (``models`` None) or given; returns the new state, the models and
    the step's largest component."""
    R_x, p_x, R_y, p_y, delta = state
    prob.set_centre(R_x, p_x, R_y, p_y, delta)
    x0 = prob.x0()
    pieces, models = _whitened(t, prob.fun(x0), prob.jac(x0), n, rotation, opt, drivers, models, start)
    e = np.concatenate([p[0] for p in pieces])
    A = np.vstack([p[1] for p in pieces])[:, free]
    w = _huber_weights(e, opt.robust_loss != "linear")
    Aw = A * w[:, None]
    step = np.zeros(len(free))
    step[free] = np.linalg.lstsq(Aw, -e * w, rcond=None)[0]
    # the step in units of the parameters' standard errors (the noise models are re-fitted at every
    # iterate, so an absolute tolerance would chase their own sampling jitter)
    se = np.sqrt(np.clip(np.diag(np.linalg.pinv(Aw.T @ Aw)), 1e-300, None))
    return prob.unpack(step), models, float(np.max(np.abs(step[free]) / se))


def _gls_solve(prob, start, delta, t, n, rotation, refine, opt, drivers):
    """Iterated generalised least squares from ``start``, in two phases: first the extrinsic and
    the world with the clock offset held at its start, the noise models re-fitted at every
    iterate; then, when the offset is refined, every parameter with the noise models of phase
    one held fixed (a noise model fitted to residuals that a wrong offset dominates would explain
    the misfit away as coloured noise). Returns the solution, the offset, the whitened pieces and
    the models at the solution (re-fitted there) and the number of steps."""
    state = (*start, delta)
    k = prob.n_params
    hold = np.ones(k, bool)
    if refine:
        hold[-1] = False
    models, steps = None, 0
    for _ in range(opt.gls_iterations):
        state, models, size = _gls_step(prob, state, t, n, rotation, opt, drivers, None, hold, start=models)
        steps += 1
        if size < _GLS_TOL:
            break
    if refine:
        for _ in range(opt.gls_iterations):
            state, _, size = _gls_step(prob, state, t, n, rotation, opt, drivers, models, np.ones(k, bool))
            steps += 1
            if size < _GLS_TOL:
                break
    R_x, p_x, R_y, p_y, delta = state
    prob.set_centre(R_x, p_x, R_y, p_y, delta)
    x0 = prob.x0()
    pieces, models = _whitened(t, prob.fun(x0), prob.jac(x0), n, rotation, opt, drivers, start=models)
    return (R_x, p_x, R_y, p_y), delta, pieces, models, steps


def _gls_covariance(pieces, rotation, refine):
    """``(covariance, lever-arm dof, offset dof, undetermined)``: the Loewner maximum of the
    generalised least squares' covariance and the spectral sandwich (:mod:`xrlab.core.calib.noise`),
    and which parameters the data do not determine (a singular normal matrix)."""
    A = sum(J.T @ J for _, J in pieces)
    B, spectra = _noise.spectral_sandwich(pieces)
    undetermined = np.zeros(len(A), bool)
    try:
        A_inv = np.linalg.inv(A)
        C = _noise.loewner_max(A_inv, A_inv @ B @ A_inv)
    except np.linalg.LinAlgError:  # a parameter the data do not determine: NaN, named in the notes
        A_inv = np.linalg.pinv(A)
        C = A_inv @ B @ A_inv
        undetermined = _null_parameters(A)
    o = 3 if rotation else 0
    _, V = np.linalg.eigh(C[o:o + 3, o:o + 3])
    dofs = []
    for j in range(3):
        u = np.zeros(len(A))
        u[o:o + 3] = V[:, j]
        dofs.append(_noise.satterthwaite_dof(spectra, A_inv @ u))
    dof_offset = float("inf")
    if refine:
        u = np.zeros(len(A))
        u[-1] = 1.0
        dof_offset = _noise.satterthwaite_dof(spectra, A_inv @ u)
    return C, float(min(dofs)), float(dof_offset), undetermined


def _gls_result(prob, start, delta, t, dev, rotation, refine, fs, res, passes, init, notes, opt):
    """:func:`calibrate`'s generalised least squares (``noise="arma"``) from the least-squares
    solution ``start``, and its result."""
    n = len(t)
    drivers = _motion_drivers(prob, t, delta)
    solution, delta, pieces, models, iterations = _gls_solve(prob, start, delta, t, n, rotation, refine, opt, drivers)
    lo, hi = prob.delta_bounds
    if refine and min(delta - lo, hi - delta) < 1e-3 * (hi - lo):
        notes.append(f"the generalised least squares put the offset on the edge of its window ({delta:.4f} s)")
    C, dof, dof_offset, undetermined = _gls_covariance(pieces, rotation, refine)
    R_x, p_x, R_y, p_y = solution
    r = prob.fun(prob.x0())
    stats, r_p, rot_deg = _residual_stats(r, n, rotation, fs, opt)
    std, names = _named_std_errors(C, undetermined, rotation, refine)
    if names:
        notes.append("the normal matrix at the solution is singular: no standard error (NaN) for "
                     + ", ".join(names) + " (not determined by the data)")
    noise = {"model": "arma({},{})".format(*opt.noise_order), "bin_s": opt.bin_s, "iterations": iterations,
             "robust": "huber" if opt.robust_loss != "linear" else "none",
             "variance_drivers": ["1", "reference speed (m/s)", "reference angular speed (rad/s)"],
             "order": list(opt.noise_order),
             "components": {k: {**m.to_dict(), "variance": None if c is None else [float(v) for v in c]}
                            for k, (m, c) in models.items()}}
    return Calibration(
        extrinsic=pose_matrix(R_x, p_x), world=pose_matrix(R_y, p_y), time_offset_s=float(delta),
        time_offset_estimated=refine, rotation_estimated=bool(rotation), residual_rmse_m=stats["rmse"],
        residual_stats=stats, n_pairs=n, n_device=len(dev), std_errors=std, initial=init,
        solver={"loss": opt.robust_loss, "f_scale_m": fs, "nfev": int(res.nfev), "cost": float(res.cost),
                "status": int(res.status), "message": str(res.message), "passes": passes,
                "rotation_weight_m": opt.rotation_weight_m, "max_gap_s": opt.max_gap,
                "generalised_least_squares_iterations": iterations},
        notes=notes, pair_times_s=t.copy(), position_residuals_m=r_p.copy(), rotation_residuals_deg=rot_deg,
        noise=noise, lever_arm_covariance_m2=_lever_arm_block(C, rotation), dof=dof, time_offset_dof=dof_offset,
    )


def _lever_arm_block(cov, rotation):
    o = 3 if rotation else 0
    return np.array(cov[o:o + 3, o:o + 3], dtype=float)


def _null_parameters(M):
    """Which parameters have a component along the null space of the singular normal matrix ``M``
    (the directions ``pinv`` drops at its default ``rcond``): they have no finite variance."""
    _, s, Vt = np.linalg.svd(M)
    null = Vt[s <= 1e-15 * s[0]]
    return np.sum(null ** 2, axis=0) > np.sqrt(np.finfo(float).eps)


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


def _named_std_errors(cov, undetermined, rotation, refine):
    """``(std_errors dict, names of the undetermined parameters)`` from a parameter covariance."""
    se = np.where(undetermined, np.nan, np.sqrt(np.clip(np.diag(cov), 0, None)))
    names = []
    out = {}
    if rotation:
        out["rotation_deg"] = np.degrees(se[0:3])
        names += ["rotation_deg[x]", "rotation_deg[y]", "rotation_deg[z]"]
        o = 3
    else:
        out["rotation_deg"] = None
        o = 0
    out["lever_arm_m"] = se[o:o + 3]
    out["world_rotation_deg"] = np.degrees(se[o + 3:o + 6])
    out["world_translation_m"] = se[o + 6:o + 9]
    out["time_offset_s"] = float(se[-1]) if refine else None
    names += [f"{key}[{ax}]" for key in ("lever_arm_m", "world_rotation_deg", "world_translation_m") for ax in "xyz"]
    names += ["time_offset_s"] if refine else []
    return out, [nm for nm, u in zip(names, undetermined) if u]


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
