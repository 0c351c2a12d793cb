"""Hand-eye calibration on the real Quest 2 hand-eye run (UR5e tool pose vs Unity head pose),
held to the digits the README prints for it.

Data: quest_head_trajectory (Banaszczyk et al., ISMAR-Adjunct 2024), reached only through the
``real_dir`` fixture. The robot TCP (about 30 Hz, right-handed) is the reference; the Unity
CenterEyeAnchor (about 72 Hz) is left-handed and is mirrored to right-handed first; the two
clocks are not synchronised, so the offset is estimated.

The run is the README's own command, ``xrlab calibrate calib_tool.csv calib_unity.csv
--dev-frame unity --time-offset estimate --json``, called in-process; every number of the
README's row (and of its paragraph on the residuals' autocorrelation) is read from README.md
and must be what the code prints, to the last printed digit (lever arm 0.005 mm, rotation
0.05 deg, offset 0.05 ms, RMSE 0.005 mm, pair count exact): tighter than a real change of
0.5 mm / 0.2 deg / 2 ms / 2 % would need to be caught.
"""

import contextlib
import io
import json
import re

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from xrlab.core.calib import CalibrationOptions, calibrate
from xrlab.cli import main
from xrlab.io import read
from xrlab.testing.readme import assert_printed, numbers, readme_text, row_with

pytestmark = pytest.mark.real

SUB = "quest_head_trajectory/data/experiments/quest2/hand_eye_calib_input_data"
SECTION = "On real recordings"


@pytest.fixture(scope="module")
def files(real_dir):
    d = real_dir / SUB
    return d / "calib_tool.csv", d / "calib_unity.csv"


@pytest.fixture(scope="module")
def cli_result(files):
    """``xrlab calibrate ... --json`` exactly as the README's row gives it."""
    argv = ["calibrate", str(files[0]), str(files[1]), "--dev-frame", "unity", "--time-offset", "estimate", "--json"]
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        rc = main(argv)
    assert rc == 0, err.getvalue()
    return json.loads(out.getvalue())


@pytest.fixture(scope="module")
def quest(files):
    ref = read(files[0], name="ur5e_tcp")
    dev = read(files[1], name="quest2").replace(frame="unity").in_frame("arkit")
    return ref, dev


def _claim():
    """The README row's numbers: lever arm x y z (mm) and their +-, rotation (deg), offset, +-, RMSE (mm), pairs."""
    row = row_with(SECTION, "hand-eye run")
    assert "xrlab calibrate calib_tool.csv calib_unity.csv --dev-frame unity --time-offset estimate --json" in \
        row["command / where"], "the README's command changed: update this test's argv"
    text = row["result"]
    m = re.fullmatch(r"lever arm \((.+)\) mm ± \((.+)\) mm, X rotation (.+)°, clock offset (.+) ms ± (.+) ms, "
                     r"residual RMSE (.+) mm over (.+) pairs", text)
    assert m, f"README row changed shape: {text!r}"
    return [numbers(g) for g in m.groups()]


@pytest.mark.timeout(120)
def test_readme_hand_eye_row(cli_result):
    (lx, ly, lz), se_tokens, (rot,), (off,), (off_se,), (rmse,), (pairs,) = _claim()
    la_mm = np.array(cli_result["lever_arm_m"]) * 1e3
    for v, tok, ax in zip(la_mm, (lx, ly, lz), "xyz"):
        assert_printed(v, tok, f"lever arm {ax} (mm)")
    for v, tok, ax in zip(np.array(cli_result["std_errors"]["lever_arm_m"]) * 1e3, se_tokens, "xyz"):
        assert_printed(v, tok, f"lever arm {ax} standard error (mm)")
    assert_printed(cli_result["rotation_deg"], rot, "rotation (deg)")
    assert_printed(cli_result["time_offset_s"] * 1e3, off, "clock offset (ms)")
    assert off.startswith("+")  # t_reference = t_device + offset: the robot's clock is ahead
    assert_printed(cli_result["std_errors"]["time_offset_s"] * 1e3, off_se, "offset standard error (ms)")
    assert_printed(cli_result["residual_rmse_m"] * 1e3, rmse, "residual RMSE (mm)")
    assert_printed(cli_result["n_pairs"], pairs, "pairs", exact=True)
    # every Unity pose was paired (the robot log covers the whole Unity run)
    assert cli_result["n_pairs"] == cli_result["n_device"]
    # "X rotation": the extrinsic turns about the device's x axis
    rv = Rotation.from_matrix(np.array(cli_result["extrinsic"])[:3, :3]).as_rotvec()
    assert abs(rv[0]) / np.linalg.norm(rv) > 0.999
    assert np.degrees(np.linalg.norm(rv)) == pytest.approx(cli_result["rotation_deg"], abs=1e-9)


def test_readme_residual_autocorrelation(quest, cli_result):
    text = " ".join(readme_text().split())
    m = re.search(r"lag-1 autocorrelation at the pose rate is ([\d.]+)\).*? here (\d+), (\d+) and ([\d.]+) times the "
                  r"independent-residual ones, which an AR\(1\) rule of thumb would put at ×(\d+).*? by up to ([\d.]+) mm "
                  r"from the ordinary least squares' \((.+?)\) mm.*?plain RMSE \(([\d.]+) mm there\)", text)
    assert m, "README's paragraph on the residuals' autocorrelation changed: update this test"
    stats = cli_result["residual_stats"]
    assert_printed(stats["lag1_autocorr"], m.group(1), "lag-1 autocorrelation")
    assert_printed(stats["std_error_inflation_ar1"], m.group(5), "AR(1) standard-error inflation")
    rho = stats["lag1_autocorr"]  # the AR(1) inflation is sqrt((1 + rho) / (1 - rho))
    assert stats["std_error_inflation_ar1"] == pytest.approx(np.sqrt((1 + rho) / (1 - rho)), rel=1e-9)
    ref, dev = quest
    white = calibrate(ref, dev, time_offset="estimate", options=CalibrationOptions(noise="white"))
    ratio = np.array(cli_result["std_errors"]["lever_arm_m"]) / np.array(white.std_errors["lever_arm_m"])
    for v, tok, ax in zip(ratio, m.group(2, 3, 4), "xyz"):
        assert_printed(v, tok, f"standard-error ratio {ax}")
    moved = np.abs(np.array(cli_result["lever_arm_m"]) - white.lever_arm_m).max() * 1e3
    assert_printed(moved, m.group(6), "lever-arm change (mm)")
    for v, tok in zip(white.lever_arm_m * 1e3, numbers(m.group(7))):
        assert_printed(v, tok, "ordinary least squares' lever arm (mm)")
    assert_printed(white.residual_rmse_m * 1e3, m.group(8), "ordinary least squares' RMSE (mm)")


@pytest.mark.timeout(120)
def test_python_api_gives_the_cli_result(quest, cli_result):
    """The README's Python recipe (read, in_frame("arkit"), calibrate) and its command agree."""
    ref, dev = quest
    cal = calibrate(ref, dev, time_offset="estimate")
    np.testing.assert_allclose(cal.lever_arm_m, cli_result["lever_arm_m"], rtol=0, atol=1e-12)
    assert cal.time_offset_s == pytest.approx(cli_result["time_offset_s"], abs=1e-12)
    assert cal.residual_rmse_m == pytest.approx(cli_result["residual_rmse_m"], rel=1e-12)
    assert cal.n_pairs == cli_result["n_pairs"]


def test_fit_quality_and_uncertainty(cli_result):
    stats = cli_result["residual_stats"]
    # measured: 0.114 deg rotation misfit, 9.0 mm worst pair
    assert stats["rot_rmse_deg"] == pytest.approx(0.1144, abs=0.002)
    assert stats["max"] == pytest.approx(9.03e-3, abs=0.1e-3)
    # the generalised least squares' standard errors: 0.24 / 0.26 / 0.79 mm (they allow for the
    # autocorrelation), with about 59 degrees of freedom; still sub-millimetre
    se = np.array(cli_result["std_errors"]["lever_arm_m"])
    np.testing.assert_allclose(se * 1e3, [0.242, 0.257, 0.789], atol=0.01)
    assert np.all(se < 1e-3) and 30 < cli_result["dof"] < 120
    assert cli_result["noise"]["model"] == "arma(2,2)"
    # the closed-form start was within 1.9 mm and 0.01 deg of the solution
    init = cli_result["initial"]
    assert np.abs(np.array(init["lever_arm_m"]) - cli_result["lever_arm_m"]).max() == pytest.approx(1.87e-3, abs=0.05e-3)
    assert init["rotation_deg"] == pytest.approx(91.053, abs=0.01)


@pytest.mark.timeout(120)
def test_quest2_translation_only_agrees_on_lever_arm(quest, cli_result):
    ref, dev = quest
    tonly = calibrate(ref, dev, rotation=False, time_offset="estimate")
    print(f"\ntranslation-only lever arm {tonly.lever_arm_m * 1e3} mm, RMSE {tonly.residual_rmse_m * 1e3:.3f} mm, "
          f"offset {tonly.time_offset_s * 1e3:.3f} ms")
    # positions do not depend on the device's axes: both models give nearly the same lever arm
    # (measured: 0.13 mm apart at most; the two generalised fits differ by their clock offsets and
    # the full model's rotation residuals, which carry the world rotation)
    diff = np.abs(np.array(cli_result["lever_arm_m"]) - tonly.lever_arm_m).max()
    assert diff < 0.3e-3
    # the translation-only model keeps the rotations' offset (estimate_time_offset, 264.5 +- 0.7 ms),
    # the full model refines it (265.2 ms): they agree within that uncertainty
    assert tonly.std_errors["time_offset_s"] == pytest.approx(0.7e-3, abs=0.1e-3)
    assert abs(cli_result["time_offset_s"] - tonly.time_offset_s) < 2 * tonly.std_errors["time_offset_s"]
