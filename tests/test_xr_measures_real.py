"""XR measures on the real Quest 2 / Quest Pro robot-arm calibration runs (skipped without
../shared/data/real): the raw headset log against the robot's tool pose from its bag."""

import numpy as np
import pytest

import xrlab
from xrlab.core.drift import segment_drift
from xrlab.core.offset import OffsetSearch, estimate_time_offset
from xrlab.core.xr_measures import static_jitter, still_mask, tracking_loss, windowed_latency

RUNS = {"quest2": "Quest 2", "quest_pro": "Quest Pro"}


@pytest.fixture(scope="module", params=sorted(RUNS))
def calib_run(request, real_dir):
    q = real_dir / "quest_head_trajectory" / "data" / "experiments" / request.param
    tool = xrlab.read(q / "tcp_bags" / "calib.bag")
    head = xrlab.read(q / "center_eye_data" / "calib.txt")
    return tool, head.in_frame("arkit")


def test_jitter_of_a_headset_held_by_a_robot(calib_run):
    tool, head = calib_run
    assert still_mask(tool).sum() > 100                     # the arm pauses during the run
    off = estimate_time_offset(tool, head)
    ref, est = xrlab.associate(tool, head, max_diff=0.02, offset=off.offset_s, method="interpolate")
    j = static_jitter(ref, est)
    s = j.stats
    assert s["n_windows"] >= 10 and s["still_s"] > 5
    # sub-millimetre, sub-0.1 degree: a tracked headset that is not moving
    assert 1e-6 < s["pos_rms_m_median"] < 1e-3 and 0 < s["ang_rms_deg_median"] < 0.1
    assert tracking_loss(head).stats["n_losses"] == 0


def test_latency_windows_on_a_real_run(calib_run):
    tool, head = calib_run
    whole = estimate_time_offset(tool, head)
    L = windowed_latency(tool, head, window_s=10.0, constant=whole, search=OffsetSearch(n_boot=50))
    ok = L.usable(0.01)
    assert ok.sum() >= 10                                    # most 10 s windows give an estimate
    assert L.spread_s(0.01) < 0.005                          # the lag varies by a few ms at most
    assert abs(np.median(L.offset_s[ok]) - whole.offset_s) < 0.005


def test_drift_of_euroc_vio_runs(real_dir):
    e = real_dir / "euroc_vio"
    gt = xrlab.read(e / "groundtruth" / "MH_01_easy.txt")
    res = {}
    for kind in ("mono", "stereo"):
        est = xrlab.read(e / "results" / "euroc_mono_stereo" / "laptop" / f"vio_{kind}" / f"laptop_vio_{kind}_MH_01"
                         / "stamped_traj_estimate.txt")
        r, s = xrlab.associate(gt, est, max_diff=0.01)
        s, _ = xrlab.align(r, s, method="sim3")
        res[kind] = segment_drift(r, s, lengths=[1.0, 5.0, 20.0]).stats
    for kind, st in res.items():
        # a drone VIO drifts by a few % of the distance, and relatively less over longer segments
        assert 0.1 < st["t_err_pct"] < 10, kind
        assert st["lengths"]["1"]["t_err_pct"] > st["lengths"]["20"]["t_err_pct"], kind
    assert res["stereo"]["t_err_pct"] < res["mono"]["t_err_pct"]
