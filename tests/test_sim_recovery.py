"""Does the pipeline recover what the simulation injected? (time offsets, lever arms, error levels)"""

import json

import numpy as np
import pytest

from xrlab import io
from xrlab.core.calib import calibrate
from xrlab.core.rotations import rotation_angle
from xrlab.sim.generate import generate_recording
from xrlab.sim.specs import select_specs
from xrlab.core.offset import estimate_time_offset


def _spec(name):
    return next(s for s in select_specs() if s.name == name)


@pytest.fixture(scope="module")
def scenario(tmp_path_factory):
    root = tmp_path_factory.mktemp("rec")
    return generate_recording(_spec("S2_Rotation_Featurerich_75"), root, seed=1, duration_s=20.0, frames="none")


@pytest.mark.timeout(120)
@pytest.mark.parametrize("dev", ["AVP", "HL2", "ML2"])
def test_time_offset_recovered_within_2ms(scenario, dev):
    """estimate_time_offset finds the residual the sync protocol left (plus the device latency)."""
    truth = json.loads((scenario / "truth.json").read_text())["devices"][dev]
    ref = io.read(next((scenario / "gt").glob(f"{truth['name']}_*.csv")))
    log = io.read(next((scenario / "xr").glob(f"{truth['name']}_*.csv")))
    est = estimate_time_offset(ref, log, max_offset=0.5)
    assert est.offset_s == pytest.approx(truth["time_offset_s"], abs=0.002)
    assert abs(truth["sync_residual_mean_s"]) > 0.002  # there is something to find


@pytest.mark.timeout(180)
@pytest.mark.parametrize("name,dev", [("Calib_AppleVisionPro", "AVP"), ("Calib_MetaQuest3", "MQ3")])
def test_lever_arm_recovered_from_the_calibration_run(tmp_path, name, dev):
    """xrlab.core.calib.calibrate on a 30 s calibration run: lever arm within 25 mm (the uncalibrated
    error is the whole 12-15 cm lever arm), rotation within 4 deg."""

    trial = generate_recording(_spec(name), tmp_path, seed=0, duration_s=30.0)
    truth = json.loads((trial / "truth.json").read_text())["devices"][dev]
    ref = io.read(next((trial / "gt").glob("*.csv")))
    log = io.read(next((trial / "xr").glob("*.csv")))
    log = log.in_frame("arkit") if log.frame == "unity" else log
    cal = calibrate(ref, log, time_offset="estimate", max_offset=0.5)
    err = np.linalg.norm(np.asarray(cal.lever_arm_m) - truth["lever_arm_m"])
    assert err < 0.025
    assert np.linalg.norm(truth["lever_arm_m"]) > 0.12
    X, T = np.asarray(cal.extrinsic), np.asarray(truth["T_marker_device_rh_axes"])
    assert np.degrees(rotation_angle(X[:3, :3].T @ T[:3, :3])) < 4.0


@pytest.mark.timeout(120)
def test_error_levels_follow_the_profile():
    """At the default 60 s the per-scenario errors are of the paper's size, and the two fitted
    scales act on what they should (jitter -> RPE, drift -> APE)."""
    from xrlab.analysis import paper
    from xrlab.sim.fit import score_simulated
    from xrlab.sim.profiles import load_profiles
    from xrlab.sim.testbed import simulate_recording

    def means(rec):
        s = score_simulated([rec]).scores
        return s[s.statistic == "mean"].set_index(["device", "metric"]).value_m

    spec = _spec("S2_Side_Featurerich_50")
    base = means(simulate_recording(spec, seed=0, sensors=False))
    ps = paper.per_scenario_table()
    for dev in ("AVP", "HL2", "ML2"):
        for metric in ("RPE", "APE"):
            ref = ps[(ps.device == dev) & (ps.scenario == "S-FR-50") & (ps.metric == metric)].value_cm.item()
            assert 0.5 < 100 * base[(dev, metric)] / ref < 2.0, (dev, metric)
    prof = load_profiles()
    prof["AVP"]["jitter"] *= 2
    prof["HL2"]["drift"] *= 2
    mod = means(simulate_recording(spec, seed=0, sensors=False, profiles=prof))
    assert mod[("AVP", "RPE")] > 1.5 * base[("AVP", "RPE")]
    assert mod[("HL2", "APE")] > 1.4 * base[("HL2", "APE")]
    assert mod[("HL2", "RPE")] < 1.3 * base[("HL2", "RPE")]
    assert (mod["ML2"] == base["ML2"]).all()  # other devices' streams are untouched
