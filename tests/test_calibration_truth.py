"""Calibration held to the simulator's truth on its own realistic calibration recordings
(xrlab.sim.calibration_truth; the full table over seeds 0-4 is benchmarks/bench_calib_truth.py).

What is promised: no recording refused as ``xrlab calibrate --time-offset estimate`` runs it; the
clock offset within 2 ms of the truth; the lever arm closer to the truth than the ordinary least
squares it replaced and near the floor; and the floor itself: no estimator reaches 2 mm on these
60 s recordings (the best linear unbiased estimator's expected error exceeds it on every device).
"""

import numpy as np
import pytest

from xrlab.sim.calibration_truth import calibration_errors, lever_arm_floor, noise_covariance
from xrlab.sim.specs import all_specs
from xrlab.sim.testbed import simulate_recording

pytestmark = pytest.mark.slow

CALIB = [s for s in all_specs() if s.kind == "calib"]


@pytest.fixture(scope="module")
def seed0():
    """The five calibration recordings of seed 0 (60 s), in memory, with their rows."""
    out = {}
    for spec in CALIB:
        rec = simulate_recording(spec, seed=0, duration_s=60.0, sensors=False)
        out[spec.devices[0]] = (rec, {r["method"]: r for r in calibration_errors(rec, spec.devices[0])})
    return out


@pytest.mark.timeout(300)
def test_every_recording_calibrates_with_its_clock_within_2_ms(seed0):
    for dev, (_, rows) in seed0.items():
        g = rows["generalised least squares"]
        assert g["refused"] is None, (dev, g["refused"])
        assert abs(g["time_offset_error_ms"]) < 2.0, dev
        # the ordinary least squares let the position drift pull the offset (up to 17.7 ms on seed 0)
    ols = [abs(rows["ordinary least squares"]["time_offset_error_ms"]) for _, rows in seed0.values()]
    assert max(ols) > 5.0


def test_lever_arm_beats_the_ordinary_least_squares_and_nears_the_floor(seed0):
    def rms(method):
        return float(np.sqrt(np.mean([rows[method]["lever_arm_error_mm"] ** 2 for _, rows in seed0.values()])))

    gls, ols, grid, floor = (rms(m) for m in ("generalised least squares", "ordinary least squares", "authors' grid",
                                              "floor"))
    assert gls < 0.8 * ols and gls < 0.8 * grid
    assert gls < 1.3 * floor
    held = sum(bool(rows["generalised least squares"]["in_95"]) for _, rows in seed0.values())
    assert held >= 4                      # of 5: the 95 % regions are honest (25 recordings: 22 held)


def test_two_millimetres_is_below_the_floor(seed0):
    """The best linear unbiased estimator, given the true noise covariance and every unknown but
    the lever arm and the world translation, still errs by 3.6-5.3 mm RMS on these recordings:
    its chance of landing within 2 mm is at most a quarter on every device."""
    for dev, (_, rows) in seed0.items():
        f = rows["floor"]
        assert 2.5 < f["floor_rms_sd_mm"] < 8.0, dev
        assert f["p_within_2mm"] < 0.25, dev


def test_the_floor_covariance_matches_a_monte_carlo_of_the_simulated_drift():
    """noise_covariance is the simulator's own drift: re-drawing the drift's white noise reproduces it."""
    from xrlab.sim.tracking import smooth_walk

    rec = simulate_recording(CALIB[1], seed=3, duration_s=30.0, sensors=False)
    nz = rec.tracking_noise["MQ3"]
    drift, _ = noise_covariance(nz, stride=40)
    rng = np.random.default_rng(0)
    draws = np.stack([smooth_walk(nz.drift_rate, nz.dt_s, nz.tau_drift_s, rng, dims=1)[::40, 0] * nz.drift_scale
                      for _ in range(1500)])
    emp = draws.T @ draws / len(draws)
    np.testing.assert_allclose(np.diag(emp), np.diag(drift), rtol=0.15)
    i, j = 10, 14
    assert emp[i, j] == pytest.approx(drift[i, j], rel=0.15)


def test_floor_refuses_a_recording_without_its_noise(seed0):
    rec, _ = seed0["MQ3"]
    import dataclasses

    from xrlab.errors import XrlabError

    bare = dataclasses.replace(rec, tracking_noise={})
    with pytest.raises(XrlabError, match="no tracking noise for MQ3: the floor needs a recording simulated in memory"):
        lever_arm_floor(bare, "MQ3")
    cut = dataclasses.replace(rec, xr={**rec.xr, "MQ3": rec.xr["MQ3"][:-5]})
    with pytest.raises(XrlabError, match="log rows but"):
        lever_arm_floor(cut, "MQ3")
