"""``xrlab calibrate`` on simulated files with known truth."""

import json

import numpy as np
import pytest

from xrlab.sim.calibration import MQ3_LEVER_ARM_M, rigid, simulate_calibration_run
from xrlab.cli import main
from xrlab.io import write_tum


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    d = tmp_path_factory.mktemp("calib_cli")
    run = simulate_calibration_run(duration_s=40, extrinsic=rigid((3.0, -8.0, 5.0), MQ3_LEVER_ARM_M),
                                   time_offset_s=0.731, seed=21)
    ref = write_tum(d / "gt.txt", run.reference)
    dev = write_tum(d / "xr.txt", run.device)
    # the same device log as a Unity app writes it (left-handed: z mirrored)
    unity = write_tum(d / "xr_unity.txt", run.device.replace(frame="arkit").in_frame("unity"))
    return run, ref, dev, unity


def _json(capsys, argv):
    rc = main(argv)
    out = capsys.readouterr()
    assert rc == 0, out.err
    return json.loads(out.out)


@pytest.mark.timeout(60)
def test_cli_json_estimates_offset(files, capsys):
    run, ref, dev, _ = files
    out = _json(capsys, ["calibrate", str(ref), str(dev), "--time-offset", "estimate", "--json"])
    for key in ("time_offset_s", "lever_arm_m", "extrinsic", "world", "residual_rmse_m", "n_pairs", "std_errors"):
        assert key in out
    assert abs(out["time_offset_s"] - run.time_offset_s) < 2e-3
    assert np.abs(np.array(out["lever_arm_m"]) - run.lever_arm_m).max() < 5e-4
    np.testing.assert_allclose(np.array(out["extrinsic"])[:3, 3], out["lever_arm_m"])
    assert np.array(out["world"]).shape == (4, 4)
    assert out["residual_rmse_m"] < 1.5e-3
    assert out["time_offset_convention"] == "t_reference = t_device + time_offset_s"


@pytest.mark.timeout(60)
def test_cli_unity_device_is_converted(files, capsys):
    run, ref, _, unity = files
    out = _json(capsys, ["calibrate", str(ref), str(unity), "--dev-frame", "unity", "--time-offset",
                         str(run.time_offset_s), "--json", "--dev-format", "tum"])
    assert any("unity -> arkit" in n and "mirror" in n for n in out["notes"])
    assert out["device_frame"] == "arkit"
    assert out["residual_rmse_m"] < 1.5e-3
    assert out["time_offset_s"] == run.time_offset_s and out["std_errors"]["time_offset_s"] is None
    # the lever arm does not depend on the device's axes
    assert np.abs(np.array(out["lever_arm_m"]) - run.lever_arm_m).max() < 5e-4


def test_cli_refuses_unconverted_mirror(files, capsys):
    run, ref, _, unity = files
    rc = main(["calibrate", str(ref), str(unity), "--time-offset", str(run.time_offset_s)])
    err = capsys.readouterr().err
    assert rc == 2 and "reflection" in err and "in_frame('arkit')" in err


def test_cli_text_output_and_bad_offset(files, capsys):
    run, ref, dev, _ = files
    assert main(["calibrate", str(ref), str(dev), "--time-offset", str(run.time_offset_s)]) == 0
    out = capsys.readouterr().out
    assert "lever arm (marker frame)" in out and "extrinsic T_MD" in out and "residual RMSE" in out
    assert main(["calibrate", str(ref), str(dev), "--time-offset", "soon"]) == 2
    assert "--time-offset" in capsys.readouterr().err
