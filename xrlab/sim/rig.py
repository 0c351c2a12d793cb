"""The helmet rig of paper §3.1: where every marker body, device centre and sensor sits.

Frames (all right-handed, metres):

- ``H``, the head pivot (see :mod:`xrlab.sim.motion`): x forward, y left, z up.
- ``M_d``, the Vicon rigid body of device ``d``: registered in Vicon Tracker with its axes
  parallel to the head's (x forward, y left, z up), up to a mounting tilt of about 1 deg.
  The lever arms of the authors' calibration (reference-testbed §3.6) are expressed in it.
- ``D_d``, the device centre and the device's own body axes, in the *internal* convention
  (x forward, y left, z up; :mod:`xrlab.sim.testbed` converts to ARKit / Unity axes at the
  file boundary). ``T_M_D = [R_true | t_true]``.
- ``B``, the RealSense D435i body (its IMU): RealSense axes (x right, y down, z forward),
  rigid on the AVP's marker body; ``C0`` / ``C1`` the left / right IR cameras.

True values. The lever arms ``t_true`` are the authors' calibrated offsets (they are what the
authors' scoring applies, so with them the authors' ground truth lands on the true device
centre). The rotations ``R_true`` are small and not observable by position metrics; the ML2
(~26 deg, mostly about z) and HL2 (~19 deg: 16 about x, 11 about z) follow the rotations the
authors tried and abandoned; the others are a few degrees.

Placement. The AVP is worn (centre 10 cm in front of and 12 cm above the pivot); the two
3D-printed heads are stacked above it, lower head centre +0.28 m, upper head +0.52 m above
the AVP. Group S1: MQ3 on the lower head, XR2U on the upper; group S2: HL2 lower, ML2 upper.
The case-study rig (paper §6) mounts the XR2U on a fake head fixed to the AVP, at the offset
the authors hard-coded in ``get_traj_from_avpgt``: (0.010, 0.094, -0.060) m in the AVP's
ARKit device axes.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.spatial.transform import Rotation

from xrlab.analysis.paper import AUTHORS_AVP_TO_XR2U_M, AUTHORS_LEVER_ARMS_M
from xrlab.core.frames import conversion_matrix
from xrlab.core.rotations import pose_matrix

__all__ = ["DEVICES", "FILE_NAMES", "GROUPS", "LEVER_ARMS", "TRUE_ROTATIONS_DEG", "ORB_LEVER_ARM",
           "AVPGT_LEVER_ARM", "REALSENSE", "Rig", "make_rig", "pose_matrix"]

#: short ids in table order and the file / Vicon object names the authors use
DEVICES = ("AVP", "MQ3", "ML2", "XR2U", "HL2")
FILE_NAMES = {"AVP": "AppleVisionPro", "MQ3": "MetaQuest3", "XR2U": "XReal2Ultra",
              "ML2": "MagicLeap2", "HL2": "Hololens2"}
GROUPS = {"S1": ("MQ3", "XR2U", "AVP"), "S2": ("HL2", "ML2", "AVP")}

#: authors' calibrated marker -> device-centre offsets (m, marker frame) = the simulation's truth
#: (:data:`xrlab.analysis.paper.AUTHORS_LEVER_ARMS_M` without ORB3)
LEVER_ARMS = {d: t for d, t in AUTHORS_LEVER_ARMS_M.items() if d != "ORB3"}
#: true marker -> device rotations, rotation vector in degrees (marker axes)
TRUE_ROTATIONS_DEG = {
    "AVP": (1.0, -2.0, 1.5),
    "MQ3": (-1.5, 2.5, 1.0),
    "XR2U": (2.0, 1.0, -3.0),
    "ML2": (3.0, 5.0, 25.0),
    "HL2": (16.0, 0.0, 11.0),
}
#: RealSense body (ORB3 output point) on the AVP marker body, m (benchmarks.py)
ORB_LEVER_ARM = AUTHORS_LEVER_ARMS_M["ORB3"]
#: AVP device -> XR2U device in the case-study rig, m, in the AVP's ARKit device axes
AVPGT_LEVER_ARM = AUTHORS_AVP_TO_XR2U_M

#: D435i constants (reference-testbed §1.4, §1.5)
REALSENSE = dict(
    width=640, height=480, fps=30.0, fx=390.419, fy=390.419, cx=324.634, cy=237.641,
    baseline=0.0499892, imu_rate=200.0,
    T_b_c1_t=(0.002313, -0.003716, -0.008346),
    noise_gyro=1.6881411323706878e-3, noise_acc=1.2207254442641528e-2,
    gyro_walk=1.6640888988727792e-5, acc_walk=3.2245614068403440e-4,
    hfov_deg=87.0, vfov_deg=58.0, tilt_down_deg=6.0,
)

_CENTRES = {"worn": (0.10, 0.0, 0.12), "lower": (0.10, 0.0, 0.40), "upper": (0.10, 0.0, 0.64)}
_SLOTS = {"S1": {"AVP": "worn", "MQ3": "lower", "XR2U": "upper"},
          "S2": {"AVP": "worn", "HL2": "lower", "ML2": "upper"}}
#: rotation taking RealSense axes (x right, y down, z fwd) into head/marker axes (x fwd, y left, z up)
_R_M_REALSENSE = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])


def _rotvec_deg(v):
    return Rotation.from_rotvec(np.deg2rad(np.asarray(v, float))).as_matrix()


@dataclass(frozen=True)
class Rig:
    """Rigid placements in the head frame ``H`` (4x4 poses ``T_H_X``) for one recording.

    Attributes
    ----------
    markers, devices : dict device id -> (4, 4)
        Marker rigid body and device centre/axes of each device on the rig.
    marker_to_device : dict device id -> (4, 4)
        The true ``T_M_D`` (lever arm and rotation).
    realsense : dict name -> (4, 4) or None
        ``"body"`` (IMU, the ORB3 output point), ``"cam0"``, ``"cam1"`` (RealSense axes), when the
        RealSense is on the rig (it rides on the AVP in the scenario recordings).
    """

    devices: dict
    markers: dict
    marker_to_device: dict
    realsense: dict | None = None
    meta: dict = field(default_factory=dict)


def true_marker_to_device(dev):
    """The true ``T_M_D`` of a device (its calibrated lever arm and the small true rotation)."""
    return pose_matrix(_rotvec_deg(TRUE_ROTATIONS_DEG[dev]), LEVER_ARMS[dev])


def make_rig(kind, rng=None):
    """The rig of a recording.

    Parameters
    ----------
    kind : str
        ``"S1"`` or ``"S2"`` (helmet groups), ``"AVPGT"`` (case study: AVP worn, XR2U on the
        AVP), or ``"calib:<DEV>"`` (one device worn alone for its calibration run).
    rng : numpy.random.Generator, optional
        Draws the ~1 deg mounting tilts of the marker bodies (fixed defaults without it).
    """
    rng = rng or np.random.default_rng(12345)
    devices, markers, m2d = {}, {}, {}

    def place(dev, T_H_D):
        T_M_D = true_marker_to_device(dev)
        devices[dev] = T_H_D
        markers[dev] = T_H_D @ np.linalg.inv(T_M_D)
        m2d[dev] = T_M_D

    def centred(dev, slot):
        # marker body tilted by ~1 deg w.r.t. the head; device axes = marker axes * R_true
        R_mount = _rotvec_deg(rng.normal(0, 0.7, 3))
        T_M_D = true_marker_to_device(dev)
        R_H_D = R_mount @ T_M_D[:3, :3]
        return pose_matrix(R_H_D, _CENTRES[slot])

    realsense = None
    if kind in ("S1", "S2"):
        for dev, slot in _SLOTS[kind].items():
            place(dev, centred(dev, slot))
    elif kind == "AVPGT":
        place("AVP", centred("AVP", "worn"))
        T_A = devices["AVP"]
        t_int = conversion_matrix("arkit", "vicon") @ np.asarray(AVPGT_LEVER_ARM)
        T_A_X = pose_matrix(_rotvec_deg((1.5, -2.0, 2.5)), t_int)
        place("XR2U", T_A @ T_A_X)
    elif kind.startswith("calib:"):
        dev = kind.split(":", 1)[1]
        place(dev, centred(dev, "worn"))
    else:
        raise ValueError(f"unknown rig kind {kind!r}")

    if "AVP" in markers and kind in ("S1", "S2"):
        rs = REALSENSE
        R_tilt = Rotation.from_rotvec([np.deg2rad(rs["tilt_down_deg"]), 0, 0]).as_matrix()  # about x (right)
        R_M_B = _R_M_REALSENSE @ R_tilt.T @ _rotvec_deg(rng.normal(0, 0.3, 3))
        # tilt: rotating the camera about its x axis by -tilt looks down (y is down)
        T_M_B = pose_matrix(R_M_B, ORB_LEVER_ARM)
        T_H_B = markers["AVP"] @ T_M_B
        T_B_C0 = pose_matrix(_rotvec_deg((0.2, -0.3, 0.1)), rs["T_b_c1_t"])
        T_C0_C1 = pose_matrix(None, (rs["baseline"], 0.0, 0.0))
        realsense = {"body": T_H_B, "cam0": T_H_B @ T_B_C0, "cam1": T_H_B @ T_B_C0 @ T_C0_C1,
                     "T_M_B": T_M_B, "T_B_C0": T_B_C0}
    return Rig(devices, markers, m2d, realsense, {"kind": kind})
