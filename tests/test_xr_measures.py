"""XR measures (xrlab.core.xr_measures) recover what xrlab.sim.inject put in."""

from __future__ import annotations

import numpy as np
import pytest

from xrlab.sim.inject import head_motion_with_still, inject_drift, inject_jitter, inject_latency, lag_ramp
from xrlab.core.trajectory import Trajectory
from xrlab.errors import MeasureError
from xrlab.core.xr_measures import (
    drift_rate,
    runs,
    static_jitter,
    still_mask,
    tracking_loss,
    windowed_latency,
)

STILL = [(20.0, 50.0), (80.0, 100.0)]


@pytest.fixture(scope="module")
def ref():
    return head_motion_with_still(120.0, 100.0, still=STILL, seed=1)


def test_still_mask_finds_the_still_periods(ref):
    m = still_mask(ref)
    t = ref.timestamps
    inside = np.zeros(len(t), bool)
    for a, b in STILL:
        inside |= (t >= a + 0.3) & (t <= b - 0.3)
    near = np.zeros(len(t), bool)
    for a, b in STILL:
        near |= (t >= a - 0.5) & (t <= b + 0.5)
    assert m[inside].all()            # every truly still pose away from the edges
    assert not m[~near].any()         # nothing while moving
    assert len(runs(m)) == 2


def test_static_jitter_recovers_injected_rms(ref):
    est = inject_jitter(ref, rms_m=0.002, rms_deg=0.1, seed=3)
    j = static_jitter(ref, est)
    s = j.stats
    assert s["n_windows"] > 50
    assert s["pos_rms_m_median"] == pytest.approx(0.002, rel=0.10)
    assert s["ang_rms_deg_median"] == pytest.approx(0.1, rel=0.10)
    assert np.all(j.pos_p2p_m > j.pos_rms_m) and np.all(j.ang_p2p_deg > j.ang_rms_deg)
    # windows lie inside the still periods only
    assert all(any(a - 0.01 <= w0 and w1 <= b + 0.01 for a, b in STILL) for w0, w1 in zip(j.t_start, j.t_end))


def test_static_jitter_peak_to_peak_of_a_known_oscillation():
    t = np.arange(0, 10, 0.01)
    p = np.zeros((len(t), 3))
    p[:, 0] = 0.003 * np.sin(2 * np.pi * 5 * t)        # +-3 mm at 5 Hz: p2p 6 mm, rms 3/sqrt(2) mm
    q = np.tile([0, 0, 0, 1.0], (len(t), 1))
    ref = Trajectory(t, np.zeros((len(t), 3)), q)
    j = static_jitter(ref, Trajectory(t, p, q))
    assert np.median(j.pos_p2p_m) == pytest.approx(0.006, rel=0.01)
    assert np.median(j.pos_rms_m) == pytest.approx(0.003 / np.sqrt(2), rel=0.02)
    assert np.all(j.ang_rms_deg == 0)


def test_drift_rate_recovers_injected_rates(ref):
    est = inject_drift(ref, m_per_min=0.05, direction=(1, 1, 0), deg_per_min=2.0, where=STILL)
    est = inject_jitter(est, rms_m=0.001, rms_deg=0.05, seed=4)
    d = drift_rate(ref, est)
    assert d["still"].m_per_min == pytest.approx(0.05, rel=0.10)
    assert d["still"].deg_per_min == pytest.approx(2.0, rel=0.10)
    assert d["still"].m_per_min_sd < 0.005 and d["still"].n_segments == 2
    assert d["moving"].m_per_min < 0.005             # no drift injected while moving
    est2 = inject_drift(ref, m_per_min=0.03, direction=(0, 0, 1))  # drifting all the time
    d2 = drift_rate(ref, est2)
    assert d2["moving"].m_per_min == pytest.approx(0.03, rel=0.10)
    assert d2["still"].m_per_min == pytest.approx(0.03, rel=0.10)


def test_windowed_latency_recovers_a_ramp_from_20_to_60_ms():
    ref = inject_jitter(head_motion_with_still(120.0, 100.0, seed=2), rms_m=0.0003, rms_deg=0.03, seed=1)
    clock = -5.0

    def lag(t):
        return lag_ramp(t, 0.020, 0.060, ref.timestamps[0] - clock, ref.timestamps[-1] - clock)

    dev = inject_jitter(inject_latency(ref, lag, clock_offset_s=clock, rate_hz=72.0), rms_m=0.0005,
                        rms_deg=0.05, seed=5)
    L = windowed_latency(ref, dev, window_s=10.0, clock_offset_s=clock, max_offset=(-6.0, -4.0))
    assert len(L.t_centre) >= 10 and all(r == "" for r in L.reasons)
    truth = lag(L.t_centre)                          # linear ramp: the window mean is its centre value
    np.testing.assert_array_less(np.abs(L.latency_s - truth), 0.003)
    # the varying part, without knowing the clock offset: deviation from the recording mean
    np.testing.assert_array_less(np.abs(L.lag_s - (truth - truth.mean())), 0.003)
    assert np.all(L.uncertainty_s < 0.003)
    assert L.constant_offset_s == pytest.approx(clock - truth.mean(), abs=0.003)


def test_windowed_latency_reports_windows_it_cannot_estimate(ref):
    dev = inject_latency(ref, 0.03, clock_offset_s=0.0)
    L = windowed_latency(ref, dev, window_s=10.0, max_offset=(-1.0, 1.0))
    bad = np.isnan(L.offset_s)
    assert bad.any() and (~bad).any()
    assert all("rotation" in r for r, b in zip(L.reasons, bad) if b)      # still windows: too little rotation
    assert L.latency_s is None
    np.testing.assert_allclose(L.offset_s[~bad], -0.03, atol=0.003)


def test_tracking_loss_share_and_recovery():
    t = np.arange(0, 60, 0.01)
    p = np.column_stack([np.sin(t), np.cos(t), 0 * t])
    p[1000:1200] = p[999]                  # frozen for 2 s (lost), recovers at 12.00 s
    keep = np.ones(len(t), bool)
    keep[3000:3050] = False                # a 0.5 s hole in the timestamps
    q = np.tile([0, 0, 0, 1.0], (len(t), 1))
    est = Trajectory(t[keep], p[keep], q[keep])
    tl = tracking_loss(est, jump_speed=None)
    s = tl.stats
    assert s["n_losses"] == 2 and s["n_unrecovered"] == 0
    np.testing.assert_allclose(sorted(tl.recover_s), [0.51, 2.01], atol=1e-9)
    assert tl.lost_share == pytest.approx((2.01 + 0.51) / est.duration, rel=1e-9)
    assert tl.kinds == ("lost", "gap")


def test_bad_inputs():
    t = np.arange(10) * 0.1
    tr = Trajectory(t, np.zeros((10, 3)), np.tile([0, 0, 0, 1.0], (10, 1)))
    with pytest.raises(MeasureError, match="equal length"):
        static_jitter(tr, tr[:5])
    with pytest.raises(MeasureError, match="positive"):
        static_jitter(tr, tr, window_s=0)
    with pytest.raises(MeasureError, match="shorter than one"):
        windowed_latency(tr, tr, window_s=10.0, constant=_FakeOffset())


class _FakeOffset:
    offset_s = 0.0
    uncertainty_s = 0.0


def test_latency_spread_is_robust_to_one_window():
    from xrlab.core.xr_measures import LatencyWindows

    off = np.array([0.010, 0.011, 0.009, 0.010, 0.012, 0.008, 0.090, np.nan])
    unc = np.array([0.001] * 6 + [0.02, np.nan])
    L = LatencyWindows(np.arange(8.0), off, unc, 0.010, 0.001, None)
    assert L.usable().sum() == 7 and L.usable(0.005).sum() == 6
    assert L.spread_s(0.005) == pytest.approx(1.4826 * 0.001, rel=1e-9)
    assert L.spread_s() < 0.003                       # the 90 ms window barely moves it
    assert np.isnan(LatencyWindows(np.arange(2.0), off[:2], unc[:2], 0.0, 0.0, None).spread_s())
