"""The generalised least squares of :func:`xrlab.core.calib.calibrate` (``noise="arma"``).

From the ordinary least squares' solution: the residuals of each component (3 position, 3
rotation) and the Jacobian rows are averaged on a grid, whitened by a noise model fitted to them
(:mod:`xrlab.core.calib.noise`), and Gauss-Newton steps solve the whitened problem, in two phases
(the offset held while the noise models settle, then every parameter with them held). The
covariance is the larger of the model's and a spectral sandwich's, with Satterthwaite degrees
of freedom.
"""

from __future__ import annotations

import numpy as np

import xrlab.core.calib.closed_form as cf
from xrlab.core.calib import noise as _noise
from xrlab.core.calib.result import (Calibration, _lever_arm_block, _named_std_errors, _null_parameters,
                                     _residual_stats)
from xrlab.core.rotations import matrix_from_quat, pose_matrix
from xrlab.errors import CalibrationError

__all__ = ["GLS_HUBER_K", "gls_result"]


#: generalised least squares: whitened residuals beyond this many innovation standard deviations
#: are down-weighted (Huber) unless ``robust_loss="linear"``: a relocalisation jump or a glitch
#: is one outlier after whitening, not a step the whole fit bends to
GLS_HUBER_K = 3.0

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

def gls_result(prob, start, delta, t, dev, rotation, refine, fs, res, passes, init, notes, opt):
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
