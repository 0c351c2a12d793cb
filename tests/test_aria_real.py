"""The real Project Aria recording (../shared/data/real/aria_mps_sample, projectaria_tools' MPS
sample): ``xrlab ape`` and ``xrlab traj`` need no format option, time the poses by the device clock
(tracking_timestamp_us), and agree with a computation written here from the CSV with numpy alone."""

import json

import numpy as np
import pytest

import xrlab
from xrlab.cli import main

FOLDER = "aria_mps_sample/trajectory"


@pytest.fixture(scope="module")
def files(real_dir):
    d = real_dir / FOLDER
    return d / "closed_loop_trajectory.csv", d / "open_loop_trajectory.csv"


def _numpy_poses(path, t_col, first_pose_col):
    """Device time (s) and t x y z qx qy qz qw from the CSV with numpy only."""
    a = np.loadtxt(path, delimiter=",", skiprows=1, usecols=[t_col, *range(first_pose_col, first_pose_col + 7)])
    return a[:, 0] / 1e6, a[:, 1:4], a[:, 4:8]


def _umeyama_se3(x, y):
    """R, t minimising |R x + t - y| (Umeyama 1991, no scale), numpy only."""
    mx, my = x.mean(axis=0), y.mean(axis=0)
    U, _, Vt = np.linalg.svd((y - my).T @ (x - mx) / len(x))
    S = np.eye(3)
    S[2, 2] = np.sign(np.linalg.det(U) * np.linalg.det(Vt))
    R = U @ S @ Vt
    return R, my - R @ mx


def run(capsys, *argv):
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    assert code == 0, err
    return json.loads(out), err


@pytest.mark.timeout(120)
def test_ape_closed_vs_open_loop_equals_numpy(capsys, files):
    closed, open_ = files
    js, err = run(capsys, "ape", closed, open_, "--align", "se3", "--json")
    assert "format aria" in err and "closed loop" in err and "open loop" in err
    t_ref, p_ref, _ = _numpy_poses(closed, 1, 3)     # graph_uid, tracking_timestamp_us, utc, tx..qw
    t_est, p_est, _ = _numpy_poses(open_, 0, 3)      # tracking_timestamp_us, utc, session_uid, tx..qw
    common, i, j = np.intersect1d(t_ref, t_est, return_indices=True)  # both files share the device stamps
    R, t = _umeyama_se3(p_est[j], p_ref[i])
    e = np.linalg.norm(p_est[j] @ R.T + t - p_ref[i], axis=1)
    want = {"n": len(common), "rmse": np.sqrt(np.mean(e ** 2)), "mean": e.mean(), "median": np.median(e),
            "std": e.std(), "min": e.min(), "max": e.max(), "sse": np.sum(e ** 2)}
    assert js["n"] == want["n"] == 11517
    for k, v in want.items():
        assert js[k] == pytest.approx(v, rel=1e-9), k
    assert js["completion"] == pytest.approx(1.0)
    assert 0.004 < js["rmse"] < 0.007    # measured: 5.65 mm


@pytest.mark.timeout(120)
def test_traj_facts_on_the_device_clock(capsys, files):
    closed, _ = files
    js, err = run(capsys, "traj", closed, "--json")
    t, p, _ = _numpy_poses(closed, 1, 3)
    assert js["n"] == len(t) == 11517
    assert js["t_start"] == pytest.approx(t[0], abs=1e-9) and js["t_end"] == pytest.approx(t[-1], abs=1e-9)
    assert js["duration_s"] == pytest.approx(t[-1] - t[0], rel=1e-12)     # 11.395 s, not the 100 ms UTC steps
    assert js["path_length_m"] == pytest.approx(np.linalg.norm(np.diff(p, axis=0), axis=1).sum(), rel=1e-12)
    assert js["path_length_m"] == pytest.approx(7.67, abs=0.01)          # MPS summary.json: 7.67 m
    assert js["rate_hz"] == pytest.approx((len(t) - 1) / (t[-1] - t[0]), rel=1e-12)
    dt = np.diff(t)
    assert js["gaps"] == [[a, b] for a, b in zip(t[:-1][dt > 3 * np.median(dt)], t[1:][dt > 3 * np.median(dt)])]


def test_the_columns_and_the_utc_steps(files):
    closed, open_ = files
    c, o = xrlab.read(closed), xrlab.read(open_)
    assert c.meta["aria_loop"] == "closed" and o.meta["aria_loop"] == "open"
    assert c.meta["frame_changes"] == [] and len(c.meta["frame_uids"]) == 1
    assert {"quality_score", "linear_velocity_body", "angular_velocity_body", "gravity_world", "utc_s"} <= set(c.columns)
    assert "linear_velocity_world" in o.columns
    assert ((c.columns["quality_score"] >= 0) & (c.columns["quality_score"] <= 1)).all()
    utc = c.columns["utc_s"]
    assert len(np.unique(utc)) < len(utc) / 50         # UTC advances in 100 ms steps: it cannot time 1 kHz poses
    assert (np.diff(c.timestamps) > 0).all()


@pytest.mark.timeout(120)
def test_drift_sdm_and_recall_run_on_it(capsys, files):
    closed, open_ = files
    js, _ = run(capsys, "drift", closed, open_, "--method", "sdm", "--json")
    assert js["n"] >= 1 and js["tolerance_m"] == 0.01 and 0 < js["sdm_m_per_m"] < 0.1
    js, _ = run(capsys, "ape", closed, open_, "--align", "se3", "--json", "--recall", "0.05,5", "--recall", "0.001,0.1")
    assert js["recall"][0] == {"t_m": 0.05, "r_deg": 5.0, "recall": 1.0}
    assert js["recall"][1]["recall"] < 0.5
