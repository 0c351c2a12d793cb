"""Data-driven clock offset (xrlab.core.offset) on synthetic motions with known offsets."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from xrlab.errors import SyncError
from xrlab.core.offset import OffsetSearch, TimeOffset, angular_speed_signal, estimate_time_offset, normalized_xcorr
from xrlab.core.trajectory import Trajectory


def _motion(seed, n_terms=6, fmax=0.8, amp=0.6):
    """A smooth random rotation (closed form, evaluable at any time) and a position path."""
    rng = np.random.default_rng(seed)
    f = rng.uniform(0.05, fmax, (3, n_terms))
    a = rng.uniform(0.2, 1.0, (3, n_terms)) * amp / np.sqrt(n_terms)
    ph = rng.uniform(0, 2 * np.pi, (3, n_terms))

    def rot(t):
        t = np.asarray(t)[:, None]
        rv = np.stack([(a[i] * np.sin(2 * np.pi * f[i] * t + ph[i])).sum(axis=1) for i in range(3)], axis=1)
        return Rotation.from_rotvec(rv)

    def pos(t):
        t = np.asarray(t)
        return np.column_stack([np.sin(0.3 * t), np.cos(0.21 * t), 0.1 * np.sin(0.5 * t)])

    return rot, pos


def _sample_times(rng, t0, duration, rate, jitter=0.0):
    t = t0 + np.arange(0, duration, 1.0 / rate)
    if jitter:
        t = t + rng.uniform(-jitter, jitter, len(t))
        t = np.sort(t)
        t = t[np.r_[True, np.diff(t) > 1e-6]]
    return t


def make_pair(offset, *, seed=0, duration=60.0, ref_rate=100.0, dev_rate=72.0, dev_jitter=0.002,
              noise_rad=0.002, extrinsic=True, world=True, left_handed=False, ref_epoch=1.7e9,
              dev_start=None):
    """Reference and device trajectories of one motion with ``t_ref = t_dev + offset``.

    The true motion runs on the reference clock from ``ref_epoch``; the device samples it at
    its own rate (timestamps jittered), adds orientation noise, sees it through an extrinsic
    body rotation, another world frame and optionally a left-handed convention (z mirrored).
    ``dev_start`` (reference clock) lets the device start later than the reference.
    """
    rng = np.random.default_rng(seed + 1000)
    rot, pos = _motion(seed)
    tr = _sample_times(rng, ref_epoch, duration, ref_rate)
    ref = Trajectory(tr, pos(tr - ref_epoch), rot(tr - ref_epoch).as_quat(), name="ref")
    d0 = ref_epoch + (dev_start if dev_start is not None else 0.0)
    ttrue = _sample_times(rng, d0 + 0.5, duration - 1.0 - (dev_start or 0.0), dev_rate, dev_jitter)
    R = rot(ttrue - ref_epoch)
    X = Rotation.from_rotvec([0.3, -1.2, 0.5]) if extrinsic else Rotation.identity()
    A = Rotation.from_rotvec([0.0, 2.0, 0.1]) if world else Rotation.identity()
    N = Rotation.from_rotvec(rng.normal(0, noise_rad, (len(ttrue), 3)))
    Rd = A * R * X * N
    M = Rd.as_matrix()
    if left_handed:
        F = np.diag([1.0, 1.0, -1.0])
        M = F @ M @ F
    qd = Rotation.from_matrix(M).as_quat()
    dev = Trajectory(ttrue - offset, pos(ttrue - ref_epoch), qd, name="dev")
    return ref, dev


@pytest.mark.parametrize(
    "offset, kw",
    [
        (0.0123, {}),  # small
        (-2.4567, {"dev_rate": 90.0}),  # a few seconds, 90 Hz
        (1.7e9 - 12.3456, {}),  # device on boot time, reference on Unix time: no overlap at all
        (-3600.0 + 0.0789, {"left_handed": True}),  # time zone, Unity-like handedness
        (0.5, {"noise_rad": 0.01, "dev_jitter": 0.004}),  # noisy headset
        (7.25, {"ref_rate": 30.0, "dev_rate": 72.0, "seed": 3}),  # robot at 30 Hz
    ],
)
def test_recovers_known_offset_within_2ms(offset, kw):
    ref, dev = make_pair(offset, **kw)
    res = estimate_time_offset(ref, dev)
    assert isinstance(res, TimeOffset)
    assert res.method == "angular-speed-xcorr+rotation-fit"
    assert abs(res.offset_s - offset) < 2e-3, (res.offset_s - offset, res)
    assert res.correlation_peak > 0.9
    assert 0 < res.uncertainty_s < 2e-3
    # apply() puts the device on the reference clock: t_reference = t_device + offset_s, exactly
    np.testing.assert_array_equal(res.apply(dev).timestamps, dev.timestamps + res.offset_s)


def test_without_refinement_close_and_refinement_helps():
    offset = 4.321
    ref, dev = make_pair(offset, seed=5, noise_rad=0.004)
    coarse = estimate_time_offset(ref, dev, refine=False)
    fine = estimate_time_offset(ref, dev)
    assert coarse.method == "angular-speed-xcorr"
    assert abs(coarse.offset_s - offset) < 5e-3
    assert abs(fine.offset_s - offset) <= abs(coarse.offset_s - offset) + 1e-4
    assert coarse.uncertainty_s > 0


def test_without_bootstrap():
    ref, dev = make_pair(0.3, seed=8)
    r = estimate_time_offset(ref, dev, max_offset=0.5, search=OffsetSearch(n_boot=0))
    assert abs(r.offset_s - 0.3) < 2e-3 and np.isnan(r.details["bootstrap_std_s"])
    assert 0 < r.uncertainty_s == r.details["curvature_std_s"]


def test_partial_overlap_device_starts_late():
    # the device covers only the last 40 of the reference's 90 s
    offset = -100.0
    ref, dev = make_pair(offset, duration=90.0, dev_start=50.0, seed=2)
    res = estimate_time_offset(ref, dev)
    assert abs(res.offset_s - offset) < 2e-3
    assert res.details["overlap_s"] == pytest.approx(dev.duration, abs=0.5)


def test_max_offset_restricts_search():
    ref, dev = make_pair(0.8, seed=4)
    assert abs(estimate_time_offset(ref, dev, max_offset=1.0).offset_s - 0.8) < 2e-3
    with pytest.raises(SyncError, match="overlap|correlation"):
        estimate_time_offset(ref, dev, max_offset=(5.0, 6.0))


def test_uncertainty_tracks_error_scale():
    # over several noise draws the errors are of the order of the reported uncertainty
    errs, uncs = [], []
    for seed in range(4):
        ref, dev = make_pair(1.0, seed=seed, noise_rad=0.01, duration=40.0)
        r = estimate_time_offset(ref, dev)
        errs.append(r.offset_s - 1.0)
        uncs.append(r.uncertainty_s)
    assert np.sqrt(np.mean(np.square(errs))) < 5 * np.mean(uncs) + 2e-4


def test_too_little_rotation_raises():
    t = np.arange(0, 30, 0.01)
    q = np.tile([0, 0, 0, 1.0], (len(t), 1))
    still = Trajectory(t, np.zeros((len(t), 3)), q, name="still")
    ref, _ = make_pair(0.0)
    with pytest.raises(SyncError, match="too little rotation"):
        estimate_time_offset(ref, still)
    with pytest.raises(SyncError, match="too little rotation"):
        estimate_time_offset(still, ref)


def test_periodic_motion_is_ambiguous_unless_bounded():
    t = np.arange(0, 40, 0.01)
    rv = np.column_stack([0.8 * np.sin(2 * np.pi * t / 2.0), np.zeros_like(t), np.zeros_like(t)])
    q = Rotation.from_rotvec(rv).as_quat()
    ref = Trajectory(t, np.zeros((len(t), 3)), q, name="ref")
    dev = Trajectory(t - 0.3, np.zeros((len(t), 3)), q, name="dev")
    with pytest.raises(SyncError, match="ambiguous"):
        estimate_time_offset(ref, dev)
    res = estimate_time_offset(ref, dev, max_offset=0.45, refine=False)
    assert abs(res.offset_s - 0.3) < 5e-3


def test_unrelated_motions_raise_weak_correlation():
    ref, _ = make_pair(0.0, seed=1)
    _, other = make_pair(0.0, seed=2)
    with pytest.raises(SyncError, match="weak correlation|ambiguous"):
        estimate_time_offset(ref, other, search=OffsetSearch(min_correlation=0.8))


def test_rejects_bad_input():
    ref, dev = make_pair(0.0)
    with pytest.raises(SyncError):
        estimate_time_offset(ref, dev[:5])
    with pytest.raises(SyncError):
        estimate_time_offset(ref, dev, search=OffsetSearch(grid_dt=0.0))
    with pytest.raises(SyncError):
        estimate_time_offset(ref.positions, dev)


def test_gaps_are_masked_not_interpolated():
    offset = 2.0
    ref, dev = make_pair(offset, seed=6)
    m = (dev.timestamps - dev.timestamps[0] < 20) | (dev.timestamps - dev.timestamps[0] > 24)  # 4 s lost
    gappy = dev[m]
    x, mask = angular_speed_signal(gappy, 0.005)
    assert (~mask).sum() * 0.005 == pytest.approx(4.0 + 0.1, abs=0.2)
    assert np.all(x[~mask] == 0)
    assert abs(estimate_time_offset(ref, gappy).offset_s - offset) < 2e-3


def test_normalized_xcorr_matches_direct_pearson():
    rng = np.random.default_rng(0)
    x = rng.normal(size=300)
    y = x[50:200] + 0.1 * rng.normal(size=150)
    lags, r, n = normalized_xcorr(x, y, min_overlap=20)
    k = np.nanargmax(r)
    assert lags[k] == 50
    for L in (-100, -3, 0, 7, 120, 250):
        i = np.arange(len(y))
        ok = (i + L >= 0) & (i + L < len(x))
        j = np.flatnonzero(lags == L)[0]
        if ok.sum() >= 20:
            assert r[j] == pytest.approx(np.corrcoef(x[i[ok] + L], y[ok])[0, 1], abs=1e-9)
            assert n[j] == ok.sum()
        else:
            assert np.isnan(r[j])


def test_long_run_is_fast_enough_to_finish():
    # one hour at 100 Hz vs 72 Hz: the FFT correlation keeps this tractable (timing in benchmarks/)
    ref, dev = make_pair(123.456, duration=3600.0, seed=7)
    res = estimate_time_offset(ref, dev, refine=False, search=OffsetSearch(grid_dt=0.01))
    assert abs(res.offset_s - 123.456) < 5e-3


@pytest.fixture(scope="module")
def periodic_recording():
    """A metronome-paced head rotation (75 BPM, 60 s) of the simulated testbed: its angular speed
    repeats every half bar, so correlation peaks 1.6 s apart are nearly as high as the true one."""
    from xrlab.sim.specs import all_specs
    from xrlab.sim.testbed import simulate_recording

    (spec,) = [s for s in all_specs() if s.name == "S1_Rotation_Featurerich_75"]
    return simulate_recording(spec, seed=0, duration_s=60.0, sensors=False)


@pytest.mark.slow
def test_prior_chooses_among_the_periodic_peaks_and_finds_the_truth(periodic_recording):
    rec = periodic_recording
    chose = 0
    for dev in ("AVP", "MQ3", "XR2U"):
        ref, d = rec.gt[dev], rec.xr[dev]
        truth = rec.truth["devices"][dev]["time_offset_s"]
        with pytest.raises(SyncError, match="ambiguous time offset"):
            estimate_time_offset(ref, d, prior=None, search=OffsetSearch(n_boot=0))
        res = estimate_time_offset(ref, d, search=OffsetSearch(n_boot=50))   # prior="auto": one clock
        assert abs(res.offset_s - truth) < 2e-3, dev
        assert res.details["prior"].startswith("0 +- 1 s")
        chose += "prior_choice" in res.details
        # the sync protocol's offset as the prior works alike
        net = TimeOffset(0.004, 0.002, "mean", None, 80)
        assert abs(estimate_time_offset(ref, d, prior=net, search=OffsetSearch(n_boot=0)).offset_s - truth) < 2e-3
        assert abs(estimate_time_offset(ref, d, prior=0.01, search=OffsetSearch(n_boot=0)).offset_s - truth) < 2e-3
    assert chose == 3


def test_prior_never_overrides_a_clearly_stronger_peak():
    """Overlapping files whose clocks differ by 2.46 s (outside the prior's 1 s): the motion is not
    periodic, the true peak stands alone, and it is taken."""
    ref, dev = make_pair(-2.4567, seed=3)
    shift = dev.timestamps[0] - ref.timestamps[0]
    assert abs(shift) < 10.0                      # the two files overlap: the 'auto' prior applies
    res = estimate_time_offset(ref, dev)
    assert abs(res.offset_s + 2.4567) < 2e-3 and "prior_choice" not in res.details


def test_recordings_on_other_clocks_are_searched_everywhere():
    ref, dev = make_pair(1003.25, seed=4)         # no overlap in time: no prior
    res = estimate_time_offset(ref, dev)
    assert abs(res.offset_s - 1003.25) < 2e-3 and res.details["prior"] is None
