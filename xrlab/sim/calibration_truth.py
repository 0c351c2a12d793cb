"""Calibrations of a simulated recording against its truth, and the best any calibration can do.

:func:`calibration_errors` runs every estimator xrlab has on one ``Calib_<Device>``-style
recording simulated in memory and compares each with ``truth.json``: the generalised least
squares (the default of :func:`xrlab.core.calib.calibrate`), the ordinary least squares it
replaced (``noise="white"``), the translation-only model, the authors' grid
(:func:`xrlab.core.calib.grid.grid_search_authors`), and the floor below.

A calibration from tracked poses cannot beat the information the motion carries against the
device's own tracking error. The simulator knows that error's statistics exactly
(:class:`xrlab.sim.tracking.TrackingNoise`: a smooth drift whose diffusion rate follows the
motion, plus jitter), so for one recording it can compute

- the **Cramér-Rao floor**: the covariance of the best linear unbiased estimator of the lever
  arm (generalised least squares with the *true* noise covariance; with Gaussian noise, of any
  unbiased estimator), with the world translation unknown and everything else -- the world
  rotation, the clock offset, the scale -- handed to it as known. Knowing more can only lower a
  floor, so this is a lower bound on what a real estimator, which must estimate those too, can
  reach;
- the **oracle estimate**: that estimator run on the recording's actual data, whose error is
  what the best possible estimator makes on this particular realisation of the drift.

Positions only: the orientations carry no information on the lever arm (``R_D = R_Y R_M R_X``).
The covariance is built per axis from the drift's two-stage filter and the jitter's AR(1)
(:func:`noise_covariance`), on every ``stride``-th frame (``stride=2`` halves the memory, a
``(n/2)^2`` matrix per axis, and loses nothing measurable: the lever arm's information is below
1 Hz). Relocalisation jumps, tracking loss, heading drift and scale error are left out of the
covariance; they only make a real recording harder.

Used by ``benchmarks/bench_calib_truth.py`` and ``tests/test_calibration_truth.py``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from xrlab.core.calib import CalibrationOptions, calibrate
from xrlab.core.calib.grid import AVP_RANGES_M, grid_search_authors, ranges_around
from xrlab.core.frames import conversion_matrix
from xrlab.core.rotations import matrix_from_quat
from xrlab.errors import XrlabError

__all__ = ["LeverArmFloor", "noise_covariance", "lever_arm_floor", "calibration_errors", "METHODS"]

#: the estimators :func:`calibration_errors` compares, in its row order
METHODS = ("generalised least squares", "ordinary least squares", "translation only", "authors' grid", "floor")


def noise_covariance(noise, *, stride=1):
    """Per-axis covariance (m^2) of a simulated position error at its frames.

    Parameters
    ----------
    noise : xrlab.sim.tracking.TrackingNoise
    stride : int
        Keep every ``stride``-th frame.

    Returns
    -------
    drift : ndarray (m, m)
        Covariance of the horizontal drift (multiply by ``noise.vertical**2`` for the vertical).
    jitter : ndarray (m, m)
        Covariance of the jitter (each axis).
    """
    from scipy.linalg import toeplitz  # local import: as elsewhere in xrlab, scipy when used

    n = len(noise.drift_rate)
    a = float(np.exp(-noise.dt_s / max(noise.tau_drift_s, noise.dt_s)))
    k = np.arange(n)
    L1 = toeplitz(a ** k, np.zeros(n))                    # first stage: x1 = L1 w
    H = ((1.0 - a) * L1) @ (L1 * (noise.drift_rate * np.sqrt(noise.dt_s) * noise.drift_scale)[None, :])
    sel = np.arange(0, n, stride)
    H = H[sel]
    drift = H @ H.T
    aj = float(np.exp(-noise.dt_s / max(noise.tau_jitter_s, 1e-9)))
    sd = noise.jitter_sd_m[sel]
    jitter = sd[:, None] * toeplitz(aj ** (k[sel])) * sd[None, :]
    return drift, jitter


@dataclass(frozen=True)
class LeverArmFloor:
    """The floor of one device's lever arm on one recording (:func:`lever_arm_floor`).

    Attributes
    ----------
    covariance_m2 : ndarray (3, 3)
        The Cramér-Rao floor of the lever arm, m^2.
    oracle_lever_arm_m : ndarray (3,)
        The generalised least squares with the true noise covariance, on the recording's data.
    true_lever_arm_m : ndarray (3,)
    n_frames : int
        Frames used (after ``stride``).
    """

    covariance_m2: np.ndarray
    oracle_lever_arm_m: np.ndarray
    true_lever_arm_m: np.ndarray
    n_frames: int

    @property
    def rms_sd_m(self):
        """``sqrt(trace(covariance))``: the root-mean-square length of the floor's error, m."""
        return float(np.sqrt(np.trace(self.covariance_m2)))

    @property
    def oracle_error_m(self):
        """Length of the oracle's error on this recording, m."""
        return float(np.linalg.norm(self.oracle_lever_arm_m - self.true_lever_arm_m))

    def probability_within(self, radius_m, *, n_draws=20000, seed=0):
        """The chance that an estimator at the floor lands within ``radius_m`` of the truth
        (Monte Carlo over the floor's Gaussian)."""
        z = np.random.default_rng(seed).multivariate_normal(np.zeros(3), self.covariance_m2, n_draws)
        return float(np.mean(np.linalg.norm(z, axis=1) <= radius_m))


def lever_arm_floor(recording, device, *, stride=2):
    """The lever-arm floor of ``device`` on a :class:`xrlab.sim.testbed.SimulatedRecording`.

    Parameters
    ----------
    recording : SimulatedRecording
        Simulated in memory (``simulate_recording``): it carries ``tracking_noise``.
    device : str
        Device id, e.g. ``"MQ3"``.
    stride : int
        Every ``stride``-th device frame.

    Returns
    -------
    LeverArmFloor

    Notes
    -----
    The data model is that of :func:`xrlab.core.calib.calibrate` with everything but the lever
    arm ``l`` and the world translation ``t`` known: the device positions mapped back into the
    motion-capture world with the true world transform are ``p_M(t + offset) + R_M l + t + e``,
    ``e`` the tracking error with the covariance of :func:`noise_covariance`; ``offset`` is the
    truth's ``time_offset_s``.
    """
    from scipy.linalg import cho_factor, cho_solve  # local import: as elsewhere

    tr = recording.truth["devices"][device]
    noise = getattr(recording, "tracking_noise", {}).get(device)
    if noise is None:
        raise XrlabError(f"{recording.spec.name}: no tracking noise for {device}: the floor needs a recording "
                         "simulated in memory (xrlab.sim.testbed.simulate_recording), not one read from files")
    ref, dev = recording.gt[device], recording.xr[device]
    if dev.frame == "unity":
        dev = dev.in_frame("arkit")
    # the device's positions in the motion-capture world (true world transform, internal axes)
    T = np.asarray(tr["T_deviceworld_vicon_internal"], dtype=float)
    p_internal = dev.positions @ conversion_matrix("arkit", "vicon").T
    p_world = (p_internal - T[:3, 3]) @ T[:3, :3]
    n = len(dev)
    if len(noise.drift_rate) != n:
        raise XrlabError(f"{device}: {n} log rows but {len(noise.drift_rate)} noise frames: the log was changed "
                         "after it was simulated")
    times = dev.timestamps + float(tr["time_offset_s"])
    ok = ref.interpolation_mask(times, max_gap=0.1)
    sel = np.arange(0, n, stride)
    sel_ok = ok[sel]
    idx = sel[sel_ok]
    it = ref.interpolate(times[idx], max_gap=0.1)
    R_a, p_a = matrix_from_quat(it.orientations), it.positions
    drift, jitter = noise_covariance(noise, stride=stride)
    drift, jitter = drift[np.ix_(sel_ok, sel_ok)], jitter[np.ix_(sel_ok, sel_ok)]
    info = np.zeros((6, 6))
    rhs = np.zeros(6)
    m = len(idx)
    for ax, scale in ((0, 1.0), (1, 1.0), (2, noise.vertical)):
        C = scale * scale * drift + jitter + 1e-14 * np.eye(m)
        cf = cho_factor(C)
        J = np.zeros((m, 6))
        J[:, :3] = R_a[:, ax, :]
        J[:, 3 + ax] = 1.0
        CiJ = cho_solve(cf, J)
        info += J.T @ CiJ
        rhs += CiJ.T @ (p_world[idx, ax] - p_a[:, ax])
    est = np.linalg.solve(info, rhs)
    cov = np.linalg.inv(info)[:3, :3]
    return LeverArmFloor(cov, est[:3], np.asarray(tr["lever_arm_m"], dtype=float), m)


def calibration_errors(recording, device, *, stride=2):
    """Every estimator on one simulated recording, against its truth.

    Parameters
    ----------
    recording : SimulatedRecording
        In memory (``xrlab.sim.testbed.simulate_recording``).
    device : str
    stride : int
        For the floor (:func:`lever_arm_floor`).

    Returns
    -------
    list of dict
        One per :data:`METHODS` entry: ``method``, ``lever_arm_error_mm`` (length of the error),
        ``in_95`` (the truth inside the method's 95 % region; None where it states none),
        ``time_offset_error_ms`` and ``offset_in_95`` (where it estimates one), ``refused``
        (the message, or None), and for the floor ``floor_rms_sd_mm`` and ``p_within_2mm``.
        The clock offset is estimated as ``xrlab calibrate --time-offset estimate`` does: from
        the data, with the default prior, no search range given.
    """
    tr = recording.truth["devices"][device]
    ref, dev = recording.gt[device], recording.xr[device]
    if dev.frame == "unity":
        dev = dev.in_frame("arkit")
    truth_l = np.asarray(tr["lever_arm_m"], dtype=float)
    truth_off = float(tr["time_offset_s"])
    rows = []

    def row(method, **kw):
        rows.append({"method": method, "lever_arm_error_mm": np.nan, "in_95": None, "time_offset_error_ms": np.nan,
                     "offset_in_95": None, "refused": None, **kw})

    for method, kw in (("generalised least squares", {}), ("ordinary least squares", {"noise": "white"}),
                       ("translation only", {"rotation": False})):
        rotation = kw.pop("rotation", True)
        try:
            cal = calibrate(ref, dev, rotation=rotation, time_offset="estimate", options=CalibrationOptions(**kw))
        except XrlabError as exc:
            row(method, refused=str(exc))
            continue
        interval = cal.time_offset_interval(0.95)
        row(method, lever_arm_error_mm=1e3 * float(np.linalg.norm(cal.lever_arm_m - truth_l)),
            in_95=cal.lever_arm_in_region(truth_l), time_offset_error_ms=1e3 * (cal.time_offset_s - truth_off),
            offset_in_95=None if interval is None else bool(interval[0] <= truth_off <= interval[1]))
        if method == "translation only":
            guess = cal.lever_arm_m
    ranges = AVP_RANGES_M if device == "AVP" else ranges_around(guess)
    grid = grid_search_authors(ref, dev, ranges=ranges)
    row("authors' grid", lever_arm_error_mm=1e3 * float(np.linalg.norm(grid.lever_arm_m - truth_l)))
    floor = lever_arm_floor(recording, device, stride=stride)
    row("floor", lever_arm_error_mm=1e3 * floor.oracle_error_m, floor_rms_sd_mm=1e3 * floor.rms_sd_m,
        p_within_2mm=floor.probability_within(2e-3))
    return rows
