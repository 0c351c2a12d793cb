"""The result of a calibration (:class:`Calibration`) and the statistics every solver gives it.

Shared by the ordinary least squares (:mod:`xrlab.core.calib.solve`) and the generalised one
(:mod:`xrlab.core.calib.gls`): the residual statistics at a solution, the standard errors named
after the parameter layout, and which parameters a singular normal matrix leaves undetermined.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from xrlab.core.rotations import rotation_angle

__all__ = ["Calibration"]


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
        Whether the offset was estimated (True: refined in the least squares, or, in the
        translation-only model, taken from :func:`~xrlab.core.offset.estimate_time_offset`) or
        given and held fixed.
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
        model = self.noise.get("model", "white")
        if model == "white":
            lines.append("noise model: independent residuals (ordinary least squares); the standard errors ignore "
                         f"the residuals' autocorrelation (lag 1: {self.residual_stats['lag1_autocorr']:.3f})")
        else:
            lines.append(f"noise model: {model} per residual component on {self.noise['bin_s']:g} s bins "
                         f"(generalised least squares, {self.noise['iterations']} steps); 95 % region of the lever arm: "
                         f"Mahalanobis^2 <= {self.lever_arm_region_threshold(0.95):.2f} ({self.dof:.0f} degrees of freedom)")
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

def _lever_arm_block(cov, rotation):
    o = 3 if rotation else 0
    return np.array(cov[o:o + 3, o:o + 3], dtype=float)

def _null_parameters(M):
    """Which parameters have a component along the null space of the singular normal matrix ``M``
    (the directions ``pinv`` drops at its default ``rcond``): they have no finite variance."""
    _, s, Vt = np.linalg.svd(M)
    null = Vt[s <= 1e-15 * s[0]]
    return np.sum(null ** 2, axis=0) > np.sqrt(np.finfo(float).eps)
