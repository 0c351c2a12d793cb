"""The cheap image-feature model follows full-resolution renders under motion blur.

The ORB log's per-frame features come from a 160 x 120 render mapped to 640 x 480 equivalents
(:mod:`xrlab.sim.sensors`). A head-rate blur (1-6 px at full resolution) is below one pixel of
the small render, so the model applies a fitted attenuation; here it is checked against full
renders of the same views, blurred by the renderer itself.
"""

from types import SimpleNamespace

import numpy as np
import pytest

from xrlab.analysis.features.image import intensity_features, orb_keypoint_count
from xrlab.sim.motion import make_motion
from xrlab.sim.render import CameraState, Renderer
from xrlab.sim.rig import make_rig
from xrlab.sim.sensors import _cheap_features, blur_attenuation

RATES = (0.0, 1.5, 3.0)  # rad/s about the camera's own rotation axis


def _views(kind, n=3, seed=11):
    motion = make_motion(kind, 50, np.random.default_rng(seed))
    rig = make_rig("S2", np.random.default_rng(seed + 1))
    return motion.kinematics(np.linspace(3.0, 17.0, n), rig.realsense["cam0"])


def _full(renderer, R, p, omega, rng):
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, p
    L = renderer.radiance(T)
    st = CameraState(2500.0)
    for _ in range(12):  # converge the auto-exposure at rest, then one frame at the rate
        renderer.expose(L, st, np.zeros(3), rng)
    img, info = renderer.expose(L, CameraState(st.exposure_us, st.gain), omega, rng)
    _, _, _, lap = intensity_features(img)
    return lap, orb_keypoint_count(img), info["blur_px"]


def _cheap(renderer, R, p, omega, rng):
    k = 12  # the same pose repeated: the model's auto-exposure converges, the last row is read
    kin = SimpleNamespace(R=np.repeat(R[None], k, 0), p=np.repeat(p[None], k, 0), omega=np.repeat(omega[None], k, 0))
    row = _cheap_features(renderer, kin, np.arange(k), rng)[-1]
    return row[3], row[4], row[7]


@pytest.mark.parametrize("env", ["featurerich", "featureless"])
def test_cheap_model_blur_tracks_full_renders(env):
    full, low = Renderer(env, 1.0), Renderer(env, 0.25)
    rng = np.random.default_rng(0)
    lap_err, kp_err, blur_err = [], [], []
    for kind in ("rotate", "patrol", "inspect"):
        kin = _views(kind)
        for j in range(len(kin.p)):
            axis = kin.omega[j] / max(np.linalg.norm(kin.omega[j]), 1e-9)
            f = {w: _full(full, kin.R[j], kin.p[j], axis * w, rng) for w in RATES}
            c = {w: _cheap(low, kin.R[j], kin.p[j], axis * w, rng) for w in RATES}
            for w in RATES[1:]:
                # the fall with blur relative to the same view at rest, full render vs model
                lap_err.append(np.log(f[w][0] / f[0.0][0]) - np.log(c[w][0] / c[0.0][0]))
                if f[0.0][1] < 1200:  # keypoints saturate at 1250 in textured views
                    kp_err.append(np.log((f[w][1] + 1) / (f[0.0][1] + 1)) - np.log((c[w][1] + 1) / (c[0.0][1] + 1)))
                blur_err.append(f[w][2] - c[w][2])
    assert np.max(np.abs(blur_err)) < 0.1  # the same blur length (px) from both exposures
    assert abs(np.median(lap_err)) < 0.25 and np.mean(np.abs(lap_err)) < 0.4
    if env == "featurerich":
        assert not kp_err  # every feature-rich view saturates the 1250 keypoints: no fall to compare
    else:
        assert len(kp_err) >= 10 and abs(np.median(kp_err)) < 0.35 and np.mean(np.abs(kp_err)) < 0.6


def test_blur_attenuation_is_monotone_and_one_at_rest():
    b = np.linspace(0.0, 20.0, 81)
    for env in ("featurerich", "featureless"):
        for feature in ("laplacian", "keypoints", "contrast"):
            h = blur_attenuation(b, env, feature)
            assert h[0] == pytest.approx(1.0, abs=1e-12) and np.all(np.diff(h) < 0) and h[-1] > 0


def test_device_jitter_answers_to_the_forward_view():
    """The same device, motion and random streams: a poorly textured forward view (few
    keypoints) gives a larger frame-to-frame error than a rich one, and no view (calibration
    runs) equals a saturated one up to the cones' own visibility."""
    from xrlab.sim.clocks import simulate_sync
    from xrlab.sim.devices import simulate_device
    from xrlab.sim.profiles import load_profiles
    from xrlab.sim.sensors import ForwardView

    prof = load_profiles()["MQ3"]
    motion = make_motion("rotate", 75, np.random.default_rng(2))
    rig = make_rig("S1", np.random.default_rng(3))
    t = np.arange(0.0, 20.0, 1 / 30)

    def run(n_keypoints):
        view = None
        if n_keypoints is not None:
            feats = np.zeros((len(t), 9))
            feats[:, 8] = n_keypoints
            view = ForwardView(t, feats, 0.0, 0.0, 20.0, None)
        clock = simulate_sync(np.random.default_rng(4), api="unity", t_sync=-60.0, frame_period=1 / 72)
        return simulate_device("MQ3", "MetaQuest3", motion, rig.devices["MQ3"], "featurerich", prof, clock,
                               np.random.default_rng(5), t_start=0.5, t_end=19.5, epoch=0.0, view=view)

    def step_error(run_):
        # frame-to-frame displacement of the estimate minus the truth's (the jitter's share)
        truth = motion.kinematics(run_.t_capture - prof["latency_s"], rig.devices["MQ3"]).p
        from xrlab.core.frames import convert_pq

        p, _ = convert_pq(run_.traj.positions, np.repeat(np.eye(3)[None], len(truth), 0), "unity", "vicon")
        return float(np.median(np.abs(np.linalg.norm(np.diff(p, axis=0), axis=1)
                                      - np.linalg.norm(np.diff(truth, axis=0), axis=1))))

    rich, poor, none = run(5000.0), run(5.0), run(None)
    assert step_error(poor) > 1.5 * step_error(rich)  # measured: x1.97
    assert 0.7 < step_error(none) / step_error(rich) < 1.3
