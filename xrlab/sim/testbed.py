"""Simulate one recording of the virtual testbed in memory (no files; see :mod:`xrlab.sim.writer`).

A recording is: the head motion; the rig; per device on the rig its Vicon marker body
(:mod:`xrlab.sim.mocap`) and its own log (:mod:`xrlab.sim.devices`, with the clock residual of
:mod:`xrlab.sim.clocks`); for scenario recordings the RealSense on the AVP (IMU, stereo frames
and the ORB-SLAM3 baseline, :mod:`xrlab.sim.sensors`); and the truth that produced it all.

Timeline (trial clock, s): the Vicon logger runs from 0 to ``duration``; the Unity apps start
logging when the "Start Collection" message arrives (50-300 ms after 0); the AVP app logs from
before the start (it is not gated by the start message: it starts 2 s early here) until the
stop. The sync stream ran 60 s before the start.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from xrlab.core.conventions import CLOCK
from xrlab.core.frames import conversion_matrix
from xrlab.sim.clocks import simulate_sync
from xrlab.sim.devices import simulate_device
from xrlab.sim.mocap import mocap_times, sample_body
from xrlab.sim.motion import make_motion
from xrlab.sim.profiles import load_profiles
from xrlab.sim.rig import FILE_NAMES, make_rig
from xrlab.sim.sensors import forward_view, simulate_sensors
from xrlab.sim.specs import RecordingSpec, rng_for
from xrlab.sim.tracking import smooth_walk

__all__ = ["SimulatedRecording", "simulate_recording", "DEFAULT_DURATION_S"]

#: default trial length, s (see xrlab.sim.__doc__ for why)
DEFAULT_DURATION_S = 60.0
#: calibration runs are never shorter than this, s (the lever arm needs the rotations)
CALIB_MIN_DURATION_S = 30.0


@dataclass
class SimulatedRecording:
    """Everything one simulated recording consists of, in memory (files: :mod:`xrlab.sim.writer`;
    a recording found on disk is an :class:`xrlab.io.Recording`).

    ``gt``: device id -> marker Trajectory (Vicon world, epoch s); ``xr``: device id -> device log
    Trajectory (as written: ARKit or Unity convention); ``sensors``: :class:`xrlab.sim.sensors.SensorData`
    or None; ``truth``: JSON-serialisable dict (truth.json); ``tracking_noise``: device id ->
    :class:`xrlab.sim.tracking.TrackingNoise` of its log's position error, one value per log row
    (kept in memory only: :mod:`xrlab.sim.calibration_floor`).
    """

    spec: RecordingSpec
    gt: dict
    xr: dict
    sensors: object = None
    truth: dict = field(default_factory=dict)
    motion: object = None
    rig: object = None
    tracking_noise: dict = field(default_factory=dict)


def _shared_error(spec, seed, motion, prof, weight, t0, t1):
    """Error shared by the AVP and the XR2U on the case-study rig (same view, same motion).

    A drift walk with the XR2U's feature-rich drift rate (driven by the rig's motion) times
    ``sqrt(weight)``: the XR2U keeps ``sqrt(1 - weight)`` of its own drift, so its total error
    is unchanged while a share ``weight`` of its variance is common with the AVP.
    """
    if weight <= 0:
        return None
    rng = rng_for(seed, spec.name, "shared")
    dt = 0.01
    t = np.arange(t0 - 1.0, t1 + 1.0, dt)
    k = motion.kinematics(t)
    vs = prof["v_sat"]
    rate = prof["drift"] * (prof["m0"] + prof["k_w"] * k.angular_speed
                            + prof["k_v"] * vs * np.tanh(k.speed / vs) + prof["k_a"] * k.accel_norm)
    e = smooth_walk(rate, dt, prof["tau_drift"], rng) * np.array([1.0, 1.0, prof["vertical"]]) * np.sqrt(weight)

    def shared(tq):
        return np.column_stack([np.interp(tq, t, e[:, j]) for j in range(3)])

    return shared


def simulate_recording(spec, *, seed=0, duration_s=None, profiles=None, sensors=True, frames="none",
                       sample_every_s=5.0, image_dir=None):
    """Simulate one recording.

    Parameters
    ----------
    spec : RecordingSpec
    seed : int
        Master seed (streams are derived per recording and component).
    duration_s : float, optional
        Trial length (default :data:`DEFAULT_DURATION_S`).
    profiles : dict, optional
        Device profiles (default: ``profiles.json``).
    sensors : bool
        Simulate the RealSense and ORB3 when the recording has them (False: devices only, fast).
    frames : {"none", "sample", "full"}
        Which full-resolution stereo frames to render (see :mod:`xrlab.sim.sensors`).
    sample_every_s : float
        Spacing of the rendered frames for ``frames="sample"``, s.
    image_dir : path, optional
        The recording's ``sensor/`` folder; rendered PNGs are written there as they are made.
    """
    duration = float(duration_s or DEFAULT_DURATION_S)
    if spec.kind == "calib":
        duration = max(duration, CALIB_MIN_DURATION_S)
    profiles = profiles or load_profiles()
    epoch = spec.epoch
    motion = make_motion(spec.motion, spec.bpm, rng_for(seed, spec.name, "motion"))
    rig = make_rig(spec.rig_kind, rng_for(seed, spec.name, "rig"))
    truth = {
        "recording": spec.name, "kind": spec.kind, "group": spec.group, "motion": spec.motion,
        "environment": spec.env, "bpm": spec.bpm, "duration_s": duration, "seed": int(seed),
        "seed_derivation": "numpy SeedSequence(seed, spawn_key=(crc32(recording), crc32(component)))",
        "profiles": {d: d for d in spec.devices},
        "epoch_s": epoch, "conventions": {
            # the clock conventions, from the one place they are written (xrlab.core.conventions)
            **CLOCK, "clock_conventions_from": "xrlab.core.conventions",
            "lever_arm": "device centre in the marker body frame, m (Vicon marker axes: x fwd, y left, z up)",
            "T_marker_device": "true extrinsic, device axes internal (x fwd, y left, z up)",
            "T_marker_device_rh_axes": "the same with the device's right-handed log axes (ARKit: x right, y up, z back)",
        },
        "devices": {},
    }
    t_mocap = mocap_times(0.0, duration)
    gt, xr, noise = {}, {}, {}
    case_weight = 0.0
    if spec.kind == "avpgt":
        case_weight = float(profiles.get("_case_study", {}).get("shared_weight", {}).get(spec.motion, 0.0))
    shared = _shared_error(spec, seed, motion, profiles["XR2U"], case_weight, -3.0, duration + 1.0)
    view = None
    if spec.sensors:
        # computed whether or not the sensor files are wanted: the devices' tracking depends on it
        view = forward_view(spec, motion, rig, seed=seed, duration=duration)
    for dev in spec.devices:
        prof = profiles[dev]
        name = FILE_NAMES[dev]
        gt[dev], n_missing = sample_body(motion, rig.markers[dev], t_mocap, rng_for(seed, spec.name, f"mocap:{dev}"),
                                         epoch=epoch, name=name)
        crng = rng_for(seed, spec.name, f"clock:{dev}")
        period = 1.0 / prof["rate_hz"]
        clock = simulate_sync(crng, api=prof["api"], t_sync=epoch - 60.0, frame_period=period)
        if prof["api"] == "arkit":
            t_start = -2.0
        else:
            t_start = float(crng.uniform(0.05, 0.3))
        run = simulate_device(dev, name, motion, rig.devices[dev], spec.env, prof, clock,
                              rng_for(seed, spec.name, f"track:{dev}"), t_start=t_start,
                              t_end=duration + float(crng.uniform(0.0, 0.1)), epoch=epoch,
                              shared=shared if dev in ("AVP", "XR2U") else None,
                              drift_scale=float(np.sqrt(1.0 - case_weight)) if dev == "XR2U" else 1.0,
                              view=view)
        xr[dev] = run.traj
        noise[dev] = run.noise
        T_MD = rig.marker_to_device[dev]
        # the same extrinsic with the device's body axes as its right-handed log gives them
        # (ARKit convention: the AVP log, or a Unity log mirrored z -> -z): what calibrate() finds
        T_rh = T_MD.copy()
        T_rh[:3, :3] = T_MD[:3, :3] @ conversion_matrix("arkit", "vicon")
        truth["devices"][dev] = {
            "name": name, "profile": dev, "mocap_missing_rows": n_missing,
            "lever_arm_m": T_MD[:3, 3].tolist(), "T_marker_device": T_MD.tolist(),
            "T_marker_device_rh_axes": T_rh.tolist(),
            "T_head_marker": rig.markers[dev].tolist(), "T_head_device": rig.devices[dev].tolist(),
            **run.truth,
        }
    if spec.kind == "avpgt":
        T = np.linalg.inv(rig.devices["AVP"]) @ rig.devices["XR2U"]
        truth["case_study"] = {"shared_weight": case_weight, "T_avpdevice_xr2udevice_internal": T.tolist()}
    sens = None
    if sensors and spec.sensors:
        sens = simulate_sensors(spec, motion, rig, gt["AVP"], profiles, seed=seed, duration=duration,
                                frames=frames, sample_every_s=sample_every_s, image_dir=image_dir, view=view)
        truth["realsense"] = sens.truth
    return SimulatedRecording(spec, gt, xr, sens, truth, motion, rig, noise)
