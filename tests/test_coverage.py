"""Completion and recall (xrlab.core.coverage): a simulated recording with a known tracking loss,
evo issue #673's case (a run that lost most of the sequence scores a lower APE), and the rules."""

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

import xrlab
from xrlab.core.coverage import completion, recall
from xrlab.core.trajectory import Trajectory
from xrlab.errors import MeasureError
from xrlab.sim.inject import head_motion_with_still, inject_jitter, inject_latency

DURATION_S = 60.0
LOST = ((10.0, 19.0), (30.0, 39.0))  # 18 s of 60 s: 30 % of the time


@pytest.fixture(scope="module")
def recording():
    """Mocap at 120 Hz, a headset at 72 Hz on a clock 2.5 s behind with 3 mm / 0.3 deg jitter,
    and the same headset with no pose inside LOST."""
    ref = head_motion_with_still(DURATION_S, 120.0, seed=3, name="mocap")
    dev = inject_jitter(inject_latency(ref, 0.0, clock_offset_s=2.5, rate_hz=72.0), rms_m=0.003, rms_deg=0.3, seed=1)
    t_ref = dev.timestamps + 2.5
    lost = np.zeros(len(dev), bool)
    for a, b in LOST:
        lost |= (t_ref > a) & (t_ref < b)
    return ref, dev, dev[~lost]


def test_completion_of_a_30_percent_loss(recording):
    ref, full, lossy = recording
    c = completion(ref, lossy, max_diff=0.01, offset=2.5)
    assert c.completion == pytest.approx(0.70, abs=0.01)
    assert len(c.lost) == 2
    for (a, b), (lo, hi) in zip(LOST, c.lost):
        assert lo == pytest.approx(a, abs=0.03) and hi == pytest.approx(b, abs=0.03)
    assert completion(ref, full, max_diff=0.01, offset=2.5).completion == pytest.approx(1.0, abs=1e-3)
    # the wrong clock offset: the estimate covers only the overlap of the shifted spans
    assert completion(ref, lossy, max_diff=0.01, offset=0.0).completion < 0.7


def test_recall_counts_the_lost_poses_as_failures(recording):
    ref, full, lossy = recording
    good = recall(ref, full, thresholds=[(0.05, 5.0)], max_diff=0.01, offset=2.5)
    assert good.recall[0] == pytest.approx(1.0, abs=1e-3)
    r = recall(ref, lossy, thresholds=[(0.05, 5.0), (0.001, 0.1)], max_diff=0.01, offset=2.5)
    share_lost = np.mean([any(a < t < b for a, b in LOST) for t in ref.timestamps])
    assert r.n_missing == pytest.approx(share_lost * r.n, abs=10)
    assert r.recall[0] == pytest.approx(1 - share_lost, abs=2e-3)
    assert r.recall[1] < 0.05  # 1 mm / 0.1 deg: the 3 mm jitter fails it


def test_evo_673_a_mostly_lost_run_ranks_below_one_that_tracked(recording):
    """evo #673: APE sees only the poses that exist, so the run that lost 80 % of the sequence (and
    was accurate while it tracked) gets the lower APE; completion and recall rank it below."""
    ref, full, _ = recording
    noisy = inject_jitter(full, rms_m=0.02, rms_deg=1.0, seed=2)          # tracks throughout, 2 cm noise
    t_ref = full.timestamps + 2.5
    brief = full[(t_ref > 5.0) & (t_ref < 17.0)]                         # 12 s of 60 s, 3 mm noise
    scores = {}
    for name, est in (("throughout", noisy), ("mostly lost", brief)):
        r, e = xrlab.associate(ref, est, max_diff=0.01, offset=2.5)
        e, fit = xrlab.align(r, e, method="se3")
        scores[name] = (xrlab.ape(r, e).stats["rmse"], completion(ref, est, offset=2.5).completion,
                        recall(ref, fit.apply(est), thresholds=[(0.05, 5.0)], offset=2.5).recall[0])
    (ape_a, comp_a, rec_a), (ape_b, comp_b, rec_b) = scores["throughout"], scores["mostly lost"]
    assert ape_b < ape_a            # the bug report: APE prefers the run that lost tracking
    assert comp_b < 0.25 < 0.99 < comp_a
    assert rec_b < 0.25 < 0.9 < rec_a


def test_a_low_rate_device_is_not_lost_between_its_samples():
    t = np.arange(0, 10, 0.01)
    q = np.tile([0, 0, 0, 1.0], (len(t), 1))
    ref = Trajectory(t, np.zeros((len(t), 3)), q)
    slow = ref[::10]  # 10 Hz, steps of 0.1 s > 2 x max_diff
    c = completion(ref, slow, max_diff=0.01)
    assert c.completion == pytest.approx((9.9 + 0.01) / 9.99)  # only past its last sample (9.9 s)
    assert c.lost.tolist() == [[pytest.approx(9.91), pytest.approx(9.99)]]
    assert recall(ref, slow, max_diff=0.01).n_missing == 8  # 9.92 .. 9.99
    assert recall(ref, slow[:50], max_diff=0.01).n_missing == 508  # past 4.9 s + 10 ms: 4.92 .. 9.99


def test_recall_interpolates_and_uses_lamar_errors():
    t = np.arange(0, 2, 0.1)
    q = np.tile([0, 0, 0, 1.0], (len(t), 1))
    p = np.column_stack([t, 0 * t, 0 * t])
    ref = Trajectory(t, p, q)
    est = Trajectory(t[::2], p[::2] + [0, 0.03, 0], q[::2])
    r = recall(ref, est, thresholds=[(0.031, 1.0), (0.029, 1.0)], max_diff=0.01)
    assert np.allclose(r.t_err_m[:-1], 0.03)  # interpolated between the estimate's samples
    assert r.recall == (pytest.approx((len(t) - 1) / len(t)), 0.0)  # the last query is past est's end


@given(st.lists(st.floats(0.05, 0.95), min_size=0, max_size=4), st.floats(0.001, 0.05))
def test_completion_adds_up(cuts, max_diff):
    """tracked + lost = duration, intervals inside the reference span and disjoint, for any loss."""
    t = np.arange(0, 10, 0.01)
    q = np.tile([0, 0, 0, 1.0], (len(t), 1))
    ref = Trajectory(t, np.zeros((len(t), 3)), q)
    keep = np.ones(len(t), bool)
    for c in cuts:
        keep &= ~((t > 10 * c) & (t < 10 * c + 0.5))
    est = ref[keep]
    c = completion(ref, est, max_diff=max_diff)
    assert 0 <= c.completion <= 1
    assert c.tracked_s + c.lost_s == pytest.approx(c.duration_s)
    lost = np.sum(c.lost[:, 1] - c.lost[:, 0]) if len(c.lost) else 0.0
    assert lost == pytest.approx(c.lost_s, abs=1e-9)
    assert (np.diff(c.lost.reshape(-1)) >= 0).all()


def test_refusals():
    t = np.arange(5.0)
    q = np.tile([0, 0, 0, 1.0], (5, 1))
    tr = Trajectory(t, np.zeros((5, 3)), q)
    with pytest.raises(MeasureError, match="max_diff"):
        completion(tr, tr, max_diff=-1)
    with pytest.raises(MeasureError, match="two poses"):
        completion(tr[:1], tr)
    with pytest.raises(MeasureError, match="thresholds"):
        recall(tr, tr, thresholds=[(0.05,)])
    with pytest.raises(MeasureError, match="thresholds"):
        recall(tr, tr, thresholds=[(0.05, -5)])
    with pytest.raises(MeasureError, match="valid has"):
        completion(tr, tr, valid=[True])
