"""The sensor module on the AVP: RealSense D435i IMU and stereo IR frames, and the ORB3 baseline.

Clocks. The RealSense stamps (librealsense global time = the SBC's clock, NTP-synced to the
mocap host) carry a residual ``ntp_residual_s`` (about 1 ms). The collector starts on "Start
Collection" (50-250 ms after trial time 0) and stops on its first 100 ms poll after "End
Collection". ORB3's log and trajectory are then processed as the authors'
``process_raw_SLAM_data`` does: every TimeStamp is shifted by ``gt_last - orb_last`` (the last
AVP mocap stamp minus the last frame stamp, i.e. end alignment, which overrides the NTP sync by
up to ~0.1 s; recorded in truth.json as ``orb_time_shift_s``) and rows before the first mocap
stamp are dropped. ``xr/ORB_log.csv`` keeps every frame (all tracking states, so lost periods are
visible); ``xr/ORB_traj.csv`` only the ``TrackMode == 2`` rows.

Frames and image features. Stereo frames are 640 x 480 at 30 FPS (:mod:`xrlab.sim.render`).
The ``Brightness, Contrast, Entropy, Laplacian, NumberKeyPoints`` columns of the ORB log use
:func:`xrlab.analysis.features.image.intensity_features` and
:func:`xrlab.analysis.features.image.orb_keypoint_count` on the full-resolution left frame for every
frame that is rendered at full resolution (all of them with ``frames="full"``, every
``sample_every_s`` with ``"sample"``). All other frames use the *cheap model*: the view is
rendered at 160 x 120 at 6 Hz, its intensity statistics and FAST corners are mapped to
full-resolution equivalents by fits made on paired renders (brightness and entropy 1:1,
contrast ``0.978 x + 2.0``, Laplacian ``8.6 x^0.607``, keypoints ``min(1250, 5.05 (n + 1)^0.847 - 1)``),
then attenuated by the motion blur of the full-resolution frame (:data:`BLUR_ATTENUATION`: a
head-rate blur of 1-6 px is below one pixel of the small view, so it has to be put back), and
interpolated to 30 Hz with small frame-to-frame noise. The same timeline (:func:`forward_view`)
is what the headsets' forward cameras are taken to see (:mod:`xrlab.sim.devices`). ORB3's tracking quality (and so its
trajectory) always comes from the cheap model, so ``--frames`` changes which PNGs exist (and
the feature values of the rendered frames, slightly) but never the trajectories.
``MatchedInlier`` is modelled as ``0.45 N exp(-(blur / 12 px)^2)`` while tracking, 0 otherwise.

Auto-exposure runs on the cheap-model frames; full-resolution frames use that exposure timeline.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
import pandas as pd

from xrlab.analysis.features.image import intensity_features, orb_keypoint_count
from xrlab.core.trajectory import Trajectory
from xrlab.io.imu import ImuSeries
from xrlab.io.realsense import camera_file_names
from xrlab.sim.imu import simulate_imu
from xrlab.sim.orb import TRACK_OK, simulate_orb
from xrlab.sim.render import CameraState, Renderer, noise_variance
from xrlab.sim.rig import ORB_LEVER_ARM, REALSENSE, pose_matrix
from xrlab.sim.specs import rng_for

__all__ = ["SensorData", "simulate_sensors", "FEATURE_RATE_HZ", "keypoints_from_fast", "FRAMES_MODES", "ForwardView",
           "forward_view", "blur_attenuation", "BLUR_ATTENUATION"]

FEATURE_RATE_HZ = 6.0
FRAMES_MODES = ("none", "sample", "full")
_FAST_THRESHOLD = 12


@dataclass
class SensorData:
    """Everything the sensor module and ORB3 produce for one recording (epoch seconds)."""

    imu: ImuSeries
    cam_times: np.ndarray          # frame stamps as the collector writes them (s)
    image_names: list              # PNG file names written (subset of all frames), per camera
    orb_log: pd.DataFrame          # xr/ORB_log.csv rows
    orb_traj: Trajectory           # xr/ORB_traj.csv (TrackMode == 2 rows)
    gt_orb: Trajectory             # gt/gt_ORB.csv (AVP mocap + ORB lever arm)
    truth: dict


def keypoints_from_fast(n_fast, cap=1250.0):
    """Full-resolution ORB keypoint count equivalent to a FAST count at 160 x 120 (see module doc);
    ``cap=None``: before the extractor's 1250 cap."""
    n = np.maximum(0.0, 5.05 * (np.asarray(n_fast, float) + 1.0) ** 0.847 - 1.0)
    return n if cap is None else np.minimum(cap, n)


#: Blur attenuation of the full-resolution features, ``h(b) = 1 / (1 + (b / b0)^p)`` with ``b`` the
#: full-resolution blur length in px, ``(b0, p)`` per feature and environment: least-squares fits
#: on paired full-resolution renders (48 poses from the four motions per room, each rendered at
#: 0-4 rad/s about its own rotation axis with its converged exposure; residual s.d. 0.17 / 0.14
#: for the Laplacian, 0.11 for the keypoints, 0.02 for the contrast). The Laplacian's blur applies to
#: its texture part above the noise floor ``20 sigma^2`` (the 4-neighbour kernel's gain on white
#: noise, ``sigma^2`` the shot + read noise variance at the frame's level and gain); the keypoint
#: fit comes from featureless views (feature-rich views saturate at 1250) and is used in both rooms.
BLUR_ATTENUATION = {
    "featurerich": {"laplacian": (3.34, 2.19), "keypoints": (2.98, 2.27), "contrast": (23.7, 1.57)},
    "featureless": {"laplacian": (2.26, 2.61), "keypoints": (2.98, 2.27), "contrast": (300.0, 1.20)},
}


def blur_attenuation(blur_px, env, feature):
    """``h(b)`` of :data:`BLUR_ATTENUATION`: the share of a full-resolution feature left at blur ``b`` px."""
    b0, p = BLUR_ATTENUATION[env][feature]
    return 1.0 / (1.0 + (np.asarray(blur_px, float) / b0) ** p)


def _cheap_features(renderer, kin_c, idx, rng):
    """Render the low-resolution views at frame indices ``idx``; features mapped to full resolution.

    The low-resolution view is rendered without blur (a head-rate blur is below one of its
    pixels, so it would not show there); the blur of the full-resolution frame, ``fx |omega_xy|
    exposure`` px, is applied to the mapped features through :func:`blur_attenuation`.
    Columns: brightness, contrast, entropy, Laplacian, keypoints (capped at 1250), exposure (us),
    gain, blur (full-resolution px), keypoints before the cap.
    """
    st = CameraState(2500.0)
    fast = cv2.FastFeatureDetector_create(threshold=_FAST_THRESHOLD)
    out = np.zeros((len(idx), 9))
    rate = 1.0 - (1.0 - 0.35) ** (30.0 / FEATURE_RATE_HZ)  # the AE lag of 30 Hz frames, per model step
    env = renderer.env
    still = np.zeros(3)
    for j, k in enumerate(idx):
        L = renderer.radiance(pose_matrix(kin_c.R[k], kin_c.p[k]))
        exp_before, gain_before = st.exposure_us, st.gain
        img, _info = renderer.expose(L, st, still, rng, update_state=False)
        st.update(float(img.mean()) / 255.0, rate=rate)  # at the model step's rate, not one frame's
        w = kin_c.omega[k]
        blur = REALSENSE["fx"] * float(np.hypot(w[0], w[1])) * exp_before * 1e-6
        b, c, e, lap = intensity_features(img)
        lap_full = 8.6 * max(lap, 0.0) ** 0.607
        floor = 20.0 * noise_variance(b, gain_before)  # the Laplacian's gain on white noise
        tex = max(lap_full - floor, 0.0) * float(blur_attenuation(blur, env, "laplacian"))
        kp_raw = float(keypoints_from_fast(len(fast.detect(img)), cap=None))
        kp = max(0.0, (kp_raw + 1.0) * float(blur_attenuation(blur, env, "keypoints")) - 1.0)
        out[j] = (b, (0.978 * c + 2.03) * float(blur_attenuation(blur, env, "contrast")), e,
                  min(lap_full, floor) + tex, min(1250.0, kp), exp_before, gain_before, blur, kp)
    return out


@dataclass
class ForwardView:
    """What the RealSense's left camera sees over a recording (the cheap model, every frame).

    ``t`` frame times on the trial clock (s), ``features`` (N, 9) as :func:`_cheap_features`
    (interpolated between model steps, with small frame-to-frame noise), and the collector
    timeline drawn with it (``ntp`` residual, ``t_start``, ``t_end``, s), and the left camera's
    kinematics at ``t``.
    """

    t: np.ndarray
    features: np.ndarray
    ntp: float
    t_start: float
    t_end: float
    kin_cam0: object  # Kinematics of the left camera at ``t``

    def texture(self, t, kp_half):
        """Forward-view texture quality in (0, 1) at trial times ``t``: ``N / (N + kp_half)`` with
        ``N`` the blur-attenuated keypoint count before the 1250 cap."""
        n = np.interp(np.asarray(t, float), self.t, self.features[:, 8])
        return n / (n + float(kp_half))


def forward_view(spec, motion, rig, *, seed, duration):
    """The frame timeline and cheap-model features of a scenario recording's RealSense.

    Drawn from the recording's own random streams, so the devices (whose tracking depends on
    the view, :mod:`xrlab.sim.devices`) and the sensor files see the same view.
    """
    rs = REALSENSE
    trng = rng_for(seed, spec.name, "realsense:clock")
    ntp = float(trng.normal(0.0, 0.001))
    t_start = float(trng.uniform(0.05, 0.25))
    t_end = duration + float(trng.uniform(0.0, 0.1))
    n_fr = int(np.floor((t_end - t_start) * rs["fps"]))
    t_fr = t_start + np.arange(n_fr) / rs["fps"] + trng.normal(0, 1e-5, n_fr)
    t_fr = np.round(spec.epoch + t_fr + ntp, 6) - spec.epoch - ntp  # the stamps are written to the microsecond
    kin_c0 = motion.kinematics(t_fr, rig.realsense["cam0"])
    frng = rng_for(seed, spec.name, "realsense:render")
    step = int(round(rs["fps"] / FEATURE_RATE_HZ))
    idx = np.arange(0, n_fr, step)
    if idx[-1] != n_fr - 1:
        idx = np.append(idx, n_fr - 1)
    cf = _cheap_features(Renderer(spec.env, 0.25), kin_c0, idx, frng)
    k_all = np.arange(n_fr)
    feat = np.column_stack([np.interp(k_all, idx, cf[:, j]) for j in range(cf.shape[1])])
    jit = rng_for(seed, spec.name, "realsense:featnoise")
    between = ~np.isin(k_all, idx)
    nb = int(between.sum())
    feat[between, 0] += jit.normal(0, 0.4, nb)
    feat[between, 1] += jit.normal(0, 0.3, nb)
    feat[between, 2] += jit.normal(0, 0.01, nb)
    feat[between, 3] *= np.exp(jit.normal(0, 0.03, nb))
    kp_noise = np.exp(jit.normal(0, 0.04, nb))
    feat[between, 8] *= kp_noise
    feat[between, 4] = np.minimum(1250, np.round(feat[between, 4] * kp_noise))
    feat[:, 4] = np.round(feat[:, 4])
    return ForwardView(t_fr, feat, ntp, t_start, t_end, kin_c0)


def simulate_sensors(spec, motion, rig, avp_gt, profiles, *, seed, duration, frames="none", sample_every_s=5.0,
                     image_dir=None, view=None):
    """Simulate the RealSense and ORB3 of a scenario recording.

    Parameters
    ----------
    image_dir : path, optional
        The recording's ``sensor/`` folder: PNGs are written to ``cam0/`` and ``cam1/`` under it
        as they are rendered (``frames`` "sample" or "full"). Without it no PNG is written.
    view : ForwardView, optional
        The recording's :func:`forward_view` if already computed (the devices use it too).
    """
    if frames not in FRAMES_MODES:
        raise ValueError(f"frames must be one of {FRAMES_MODES}, got {frames!r}")
    rs = REALSENSE
    epoch = spec.epoch
    if view is None:
        view = forward_view(spec, motion, rig, seed=seed, duration=duration)
    ntp, t_start, t_end, t_fr = view.ntp, view.t_start, view.t_end, view.t
    n_fr = len(t_fr)
    T_body, T_c1 = rig.realsense["body"], rig.realsense["cam1"]

    # ---- IMU
    t_imu, gyro, accel, imu_truth = simulate_imu(lambda t: motion.kinematics(t, T_body), t_start, t_end,
                                                 rng_for(seed, spec.name, "realsense:imu"))
    imu = ImuSeries(epoch + t_imu + ntp, gyro, accel, name="realsense", frame="realsense",
                    meta={"source": "xrlab.sim"})

    # ---- frames: the cheap-model features of every frame
    kin_c0 = view.kin_cam0
    kin_b = motion.kinematics(t_fr, T_body)
    body = motion.kinematics(t_fr)
    feat = view.features[:, :8].copy()
    k_all = np.arange(n_fr)
    n_kp_model = feat[:, 4].copy()  # what drives ORB3 (independent of the frames mode)
    exposure, gain, blur = feat[:, 5], feat[:, 6], feat[:, 7]

    # ---- full-resolution frames (PNGs) and their features
    if frames == "full":
        render_idx = k_all
    elif frames == "sample":
        every = max(1, int(round(sample_every_s * rs["fps"])))
        render_idx = k_all[::every]
    else:
        render_idx = np.zeros(0, int)
    stamps = epoch + t_fr + ntp
    names_all = camera_file_names(stamps)
    names = [names_all[k] for k in render_idx]
    if len(render_idx):
        full = Renderer(spec.env, 1.0)
        kin_c1 = motion.kinematics(t_fr[render_idx], T_c1)
        prng = rng_for(seed, spec.name, "realsense:pixels")
        if image_dir is not None:
            for cam in ("cam0", "cam1"):
                (Path(image_dir) / cam).mkdir(parents=True, exist_ok=True)
        for j, k in enumerate(render_idx):
            imgs = []
            for kin, kk in ((kin_c0, k), (kin_c1, j)):
                st = CameraState(exposure[k], gain[k])
                L = full.radiance(pose_matrix(kin.R[kk], kin.p[kk]))
                img, _ = full.expose(L, st, kin.omega[kk], prng)
                imgs.append(img)
            b, c, e, lap = intensity_features(imgs[0])
            feat[k, :5] = (b, c, e, lap, orb_keypoint_count(imgs[0]))
            if image_dir is not None:
                for cam, img in zip(("cam0", "cam1"), imgs):
                    cv2.imwrite(str(Path(image_dir) / cam / names_all[k]), img)

    # ---- ORB3
    orb = simulate_orb(kin_b, n_kp_model, profiles["ORB3"], rng_for(seed, spec.name, "track:ORB3"), body=body)
    ok = orb["state"] == TRACK_OK
    inl = np.where(ok, 0.45 * feat[:, 4] * np.exp(-(blur / 12.0) ** 2), 0.0).round()
    # IMU sample attached to each frame: the last row at or before the frame stamp
    j_imu = np.clip(np.searchsorted(t_imu, t_fr, side="right") - 1, 0, len(t_imu) - 1)
    gt_last = float(avp_gt.timestamps[-1])
    gt_first = float(avp_gt.timestamps[0])
    orb_raw = stamps
    shift = gt_last - float(orb_raw[-1])
    t_orb = orb_raw + shift
    log = pd.DataFrame({
        "TimeStamp": t_orb, "TrackMode": orb["state"].astype(int),
        "PX": orb["p"][:, 0], "PY": orb["p"][:, 1], "PZ": orb["p"][:, 2],
        "QX": orb["quat"][:, 0], "QY": orb["quat"][:, 1], "QZ": orb["quat"][:, 2], "QW": orb["quat"][:, 3],
        "Brightness": feat[:, 0], "Contrast": feat[:, 1], "Entropy": feat[:, 2], "Laplacian": feat[:, 3],
        "MatchedInlier": inl.astype(int), "NumberKeyPoints": feat[:, 4].astype(int),
        "ACCx": accel[j_imu, 0], "ACCy": accel[j_imu, 1], "ACCz": accel[j_imu, 2],
        "AngVelx": gyro[j_imu, 0], "AngVely": gyro[j_imu, 1], "AngVelz": gyro[j_imu, 2],
    })
    # 8 significant digits: OpenCV's threaded reductions differ in the last bits between runs
    # with different thread counts; rounding keeps the files byte-identical for a seed
    for c in ("Brightness", "Contrast", "Entropy", "Laplacian"):
        log[c] = [float(f"{v:.8g}") for v in log[c].to_numpy()]
    keep = t_orb >= gt_first
    log = log[keep].reset_index(drop=True)
    okk = ok[keep]
    orb_traj = Trajectory(log["TimeStamp"].to_numpy()[okk], log[["PX", "PY", "PZ"]].to_numpy()[okk],
                          log[["QX", "QY", "QZ", "QW"]].to_numpy()[okk], name="ORB3", frame="unknown",
                          meta={"source": "xrlab.sim"})
    gt_orb = avp_gt.transform(pose_matrix(t=ORB_LEVER_ARM), right=True).replace(name="gt_ORB", frame="vicon")
    truth = {
        "ntp_residual_s": ntp, "collector_start_s": t_start, "collector_end_s": t_end,
        "orb_time_shift_s": shift,
        "orb_time_offset_s": float(-(shift + ntp)),
        "orb_time_offset_note": "t_mocap = t_orb_file + orb_time_offset_s (end alignment error)",
        "T_marker_body": rig.realsense["T_M_B"].tolist(), "T_body_cam0": rig.realsense["T_B_C0"].tolist(),
        "baseline_m": rs["baseline"], "imu": imu_truth, "orb": orb["truth"],
        "frames_mode": frames, "frames_rendered": int(len(render_idx)), "n_frames": int(n_fr),
        "feature_model": f"cheap 160x120 model at {FEATURE_RATE_HZ:g} Hz; full-resolution features on rendered frames",
        "mean_exposure_us": float(exposure.mean()), "mean_blur_px": float(blur.mean()),
    }
    return SensorData(imu, stamps, names, log, orb_traj, gt_orb, truth)
