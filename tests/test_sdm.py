"""Monado's segment drift per metre / per second (xrlab.core.sdm) against closed forms."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from xrlab.core.sdm import segment_drift_per_metre
from xrlab.core.trajectory import Trajectory
from xrlab.errors import MetricError
from xrlab.sim.inject import head_motion_with_still


def _drifting(ref, rate_m_per_m, direction=(0.0, 0.0, 1.0)):
    """``ref`` plus an error growing by ``rate`` metres per metre of reference path."""
    d = np.asarray(direction) / np.linalg.norm(direction)
    return ref.replace(positions=ref.positions + rate_m_per_m * ref.distances()[:, None] * d, name="est")


@pytest.mark.parametrize("rate", [0.005, 0.01, 0.03])
def test_constant_drift_rate_gives_the_closed_form_segment_length(rate):
    """Error growing d m per m of path: every segment is tolerance / d long and SDM = d (within 5 %),
    on a head motion (the simulator's calibration motion: 200 Hz, 120 s, 8.7 m of path)."""
    ref = head_motion_with_still(120.0, 200.0, seed=5)
    # an estimate in another world frame: the anchoring aligns it
    T = Rotation.from_rotvec([0.1, -0.4, 1.2]).as_matrix()
    est = _drifting(ref, rate)
    M = np.eye(4)
    M[:3, :3], M[:3, 3] = T, [3.0, -1.0, 0.5]
    est = est.transform(M)
    res = segment_drift_per_metre(ref, est, tolerance_m=0.01)
    closed = 0.01 / rate
    assert len(res) >= 4
    assert res.stats["mean_length_m"] == pytest.approx(closed, rel=0.05)
    assert res.stats["median_length_m"] == pytest.approx(closed, rel=0.05)
    assert res.stats["sdm_m_per_m"] == pytest.approx(rate, rel=0.05)
    speed = ref.path_length() / ref.duration
    assert res.stats["sds_m_per_s"] == pytest.approx(rate * speed, rel=0.35)  # speed varies along the motion
    assert (res.max_error_m > 0.01).all()
    assert (res.first[1:] == res.last[:-1]).all()  # re-anchored at the pose that ended the segment


def test_the_unfinished_last_segment():
    t = np.arange(0, 8.76, 0.01)
    q = np.tile([0, 0, 0, 1.0], (len(t), 1))
    ref = Trajectory(t, np.column_stack([t, 0 * t, 0 * t]), q)   # 1 m/s, 8.75 m
    est = _drifting(ref, 0.004)                                   # 2.5 m segments: 3 full, 1.25 m cut
    drop = segment_drift_per_metre(ref, est)
    keep = segment_drift_per_metre(ref, est, unfinished="keep")
    assert len(keep) == len(drop) + 1 and keep.unfinished[-1] and not keep.unfinished[:-1].any()
    assert drop.stats["n_unfinished_dropped"] == 1
    assert drop.stats["sdm_m_per_m"] == pytest.approx(0.004, rel=0.02)
    assert keep.stats["sdm_m_per_m"] > drop.stats["sdm_m_per_m"] * 1.05  # Monado's bias
    assert drop.stats["sds_m_per_s"] == pytest.approx(0.004, rel=0.02)


def test_a_perfect_estimate_has_no_finished_segment():
    t = np.arange(0, 5.0, 0.01)
    ref = Trajectory(t, np.column_stack([t, t, 0 * t]), np.tile([0, 0, 0, 1.0], (len(t), 1)))
    res = segment_drift_per_metre(ref, ref)
    assert len(res) == 0 and res.stats["sdm_m_per_m"] is None
    assert len(segment_drift_per_metre(ref, ref, unfinished="keep")) == 1


def test_refusals():
    t = np.arange(5.0)
    tr = Trajectory(t, np.zeros((5, 3)), np.tile([0, 0, 0, 1.0], (5, 1)))
    with pytest.raises(MetricError, match="equal length"):
        segment_drift_per_metre(tr, tr[:3])
    with pytest.raises(MetricError, match="tolerance_m"):
        segment_drift_per_metre(tr, tr, tolerance_m=0)
    with pytest.raises(MetricError, match="unfinished"):
        segment_drift_per_metre(tr, tr, unfinished="maybe")


def test_cli_sdm_json_results_and_plot(tmp_path, capsys):
    import json

    from xrlab import io
    from xrlab.cli import main
    from xrlab.io.evo_results import load_results

    t = np.arange(0, 20.0, 0.01)
    ref = Trajectory(t, np.column_stack([t, np.sin(t), 0 * t]), np.tile([0, 0, 0, 1.0], (len(t), 1)))
    gt, est = io.write_tum(tmp_path / "gt.txt", ref), io.write_tum(tmp_path / "est.txt", _drifting(ref, 0.005))
    zp, png = tmp_path / "sdm.zip", tmp_path / "sdm.png"
    assert main(["drift", str(gt), str(est), "--method", "sdm", "--json", "--save-results", str(zp),
                 "--save-plot", str(png)]) == 0
    js = json.loads(capsys.readouterr().out)
    assert js["sdm_m_per_m"] == pytest.approx(0.005, rel=0.02) and js["tolerance_m"] == 0.01
    back = load_results(zp, trajectories=False)
    assert back.n == js["n"] and back.stats["mean"] == pytest.approx(js["sdm_m_per_m"])
    assert png.stat().st_size > 0
