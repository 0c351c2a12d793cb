"""Extrinsic calibration on the real Quest 2 hand-eye run (UR5e tool pose vs Unity head pose).

Data: quest_head_trajectory (Banaszczyk et al., ISMAR-Adjunct 2024), reached only through the
``real_dir`` fixture. The robot TCP (about 30 Hz, right-handed) is the reference; the Unity
CenterEyeAnchor (about 72 Hz) is left-handed and is mirrored to right-handed first; the two
clocks are not synchronised, so the offset is estimated.
"""

import numpy as np
import pytest

from xrlab.calib import calibrate
from xrlab.io import read

pytestmark = pytest.mark.real

SUB = "quest_head_trajectory/data/experiments/quest2/hand_eye_calib_input_data"


@pytest.fixture(scope="module")
def quest(real_dir):
    d = real_dir / SUB
    ref = read(d / "calib_tool.csv", name="ur5e_tcp")
    dev = read(d / "calib_unity.csv", name="quest2").replace(frame="unity").in_frame("arkit")
    return ref, dev


@pytest.mark.timeout(120)
def test_quest2_hand_eye(quest):
    ref, dev = quest
    cal = calibrate(ref, dev, time_offset="estimate")
    print("\n" + cal.summary())
    print("std errors:", {k: v for k, v in cal.to_dict()["std_errors"].items()})
    print("residual stats:", cal.residual_stats)
    assert cal.n_pairs > 0.95 * cal.n_device
    # a few mm of position misfit and a fraction of a degree of rotation misfit over 234 s
    assert cal.residual_rmse_m < 5e-3
    assert cal.residual_stats["rot_rmse_deg"] < 0.5
    # the headset sits ~0.29 m from the tool flange, its axes ~90 deg from the tool's
    assert 0.2 < np.linalg.norm(cal.lever_arm_m) < 0.4
    assert 80 < cal.rotation_deg < 100
    # the standard errors are sub-millimetre even after the AR(1) inflation
    inflated = np.array(cal.std_errors["lever_arm_m"]) * cal.residual_stats["std_error_inflation_ar1"]
    assert np.all(inflated < 5e-3)
    # the closed-form start was already close, and the refinement did not worsen the fit
    assert np.abs(cal.initial["lever_arm_m"] - cal.lever_arm_m).max() < 5e-3
    assert cal.residual_rmse_m <= cal.initial["residual_rmse_m"] * 1.01


@pytest.mark.timeout(120)
def test_quest2_translation_only_agrees_on_lever_arm(quest):
    ref, dev = quest
    full = calibrate(ref, dev, time_offset="estimate")
    tonly = calibrate(ref, dev, rotation=False, time_offset="estimate")
    print(f"\ntranslation-only lever arm {tonly.lever_arm_m * 1e3} mm, RMSE {tonly.residual_rmse_m * 1e3:.2f} mm")
    # positions do not depend on the device's axes: both models give the same lever arm
    assert np.abs(full.lever_arm_m - tonly.lever_arm_m).max() < 1e-3
    assert abs(full.time_offset_s - tonly.time_offset_s) < 2e-3
