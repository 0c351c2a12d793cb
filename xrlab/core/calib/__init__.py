"""Extrinsic calibration: the device frame in the reference body frame, with world and clock.

Model: ``T_W'M(t_dev + offset) @ X = Y @ T_WD(t_dev)`` with ``X = T_MD`` (device pose in the
marker rigid-body frame; its translation is the lever arm), ``Y = T_W'W`` (device world in the
reference world) and ``t_reference = t_device + offset``.

- :func:`calibrate` -- closed-form start + robust nonlinear least squares (the default);
- :func:`calibrate_devices` -- the same between two devices on one rig;
- :func:`grid_search_lever_arm` -- the authors' brute-force translation-only grid (baseline);
Synthetic calibration runs with known truth: :func:`xrlab.sim.calibration.simulate_calibration_run`.
"""

from xrlab.core.calib.closed_form import hand_eye_rotation, rotation_excitation  # noqa: F401
from xrlab.core.calib.grid import AVP_RANGES_M, GridSearchResult, grid_search_lever_arm  # noqa: F401
from xrlab.core.calib.solve import ROBUST_LOSSES, Calibration, CalibrationOptions, calibrate, calibrate_devices  # noqa: F401

__all__ = [
    "Calibration",
    "CalibrationOptions",
    "calibrate",
    "calibrate_devices",
    "grid_search_lever_arm",
    "GridSearchResult",
    "AVP_RANGES_M",
    "hand_eye_rotation",
    "rotation_excitation",
    "ROBUST_LOSSES",
]
