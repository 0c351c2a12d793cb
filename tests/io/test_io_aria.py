"""The Aria MPS trajectory reader (xrlab.io.aria): randomised files of both loops, frame changes,
the per-pose columns, the load report, detection and refusals; and the ov_eval and bag covariance."""

import numpy as np
import pytest
from _io_testlib import random_traj, write_bag
from hypothesis import given, settings
from hypothesis import strategies as st

from xrlab import FormatError, XrlabError
from xrlab import io

CLOSED = ("graph_uid,tracking_timestamp_us,utc_timestamp_ns,tx_world_device,ty_world_device,tz_world_device,"
          "qx_world_device,qy_world_device,qz_world_device,qw_world_device,device_linear_velocity_x_device,"
          "device_linear_velocity_y_device,device_linear_velocity_z_device,angular_velocity_x_device,"
          "angular_velocity_y_device,angular_velocity_z_device,gravity_x_world,gravity_y_world,gravity_z_world,"
          "quality_score,geo_available,tx_ecef_device,ty_ecef_device,tz_ecef_device,qx_ecef_device,qy_ecef_device,"
          "qz_ecef_device,qw_ecef_device")
OPEN = ("tracking_timestamp_us,utc_timestamp_ns,session_uid,tx_odometry_device,ty_odometry_device,tz_odometry_device,"
        "qx_odometry_device,qy_odometry_device,qz_odometry_device,qw_odometry_device,device_linear_velocity_x_odometry,"
        "device_linear_velocity_y_odometry,device_linear_velocity_z_odometry,angular_velocity_x_device,"
        "angular_velocity_y_device,angular_velocity_z_device,gravity_x_odometry,gravity_y_odometry,gravity_z_odometry,"
        "quality_score")


def _rows(n, seed, loop, uid_changes=(), utc_unknown=()):
    """``(text, truth)`` of an MPS file of ``n`` poses: device stamps in integer us, the uid changing at
    the given row indices, ``-1`` UTC where asked; ``truth`` holds what the reader must return."""
    rng = np.random.default_rng(seed)
    us = 149_202_610 + np.cumsum(rng.integers(800, 1200, n))
    p = rng.normal(scale=2.0, size=(n, 3))
    q = rng.normal(size=(n, 4))
    q /= np.linalg.norm(q, axis=1)[:, None]
    v, w, g = rng.normal(size=(n, 3)), rng.normal(size=(n, 3)), rng.normal(size=(n, 3))
    quality = rng.uniform(0, 1, n)
    utc = 1_686_767_222_002_923_694 + (us - us[0]) * 1000
    utc[list(utc_unknown)] = -1
    frame = np.cumsum(np.isin(np.arange(n), list(uid_changes)))
    uids = [f"{k:08x}-b6a0-012d-8156-257aba6bd796" for k in frame]
    lines = [CLOSED if loop == "closed" else OPEN]
    for i in range(n):
        pose = ",".join(repr(float(x)) for x in (*p[i], *q[i]))
        vel, ang, grav = (",".join(repr(float(x)) for x in a[i]) for a in (v, w, g))
        if loop == "closed":
            lines.append(f"{uids[i]},{us[i]},{utc[i]},{pose},{vel},{ang},{grav},{float(quality[i])!r},0,0,0,0,0,0,0,1")
        else:
            lines.append(f"{us[i]},{utc[i]},{uids[i]},{pose},{vel},{ang},{grav},{float(quality[i])!r}")
    truth = {"t": us / 1e6, "us": us, "p": p, "q": q, "v": v, "w": w, "g": g, "quality": quality, "utc": utc,
             "frame": frame}
    return "\n".join(lines) + "\n", truth


@settings(max_examples=25)
@given(n=st.integers(2, 60), seed=st.integers(0, 10 ** 6), loop=st.sampled_from(["closed", "open"]),
       changes=st.sets(st.integers(1, 59), max_size=3), unknown=st.sets(st.integers(0, 59), max_size=3),
       crlf=st.booleans())
def test_random_mps_files_read_back(tmp_path_factory, n, seed, loop, changes, unknown, crlf):
    changes = {c for c in changes if c < n}
    unknown = {u for u in unknown if u < n}
    text, truth = _rows(n, seed, loop, changes, unknown)
    path = tmp_path_factory.mktemp("aria") / f"{loop}_loop_trajectory.csv"
    path.write_bytes(text.replace("\n", "\r\n").encode() if crlf else text.encode())
    assert io.detect_format(path)[0] == "aria"
    tr, rep = io.read_with_report(path)
    assert rep.lines_total == n + 1 and rep.header == 1 and rep.data_lines_kept == n and rep.refused_total == 0
    # the device clock, exactly (integer us), never the UTC column
    np.testing.assert_array_equal(tr.timestamps, truth["us"] // 10 ** 6 + (truth["us"] % 10 ** 6) / 1e6)
    np.testing.assert_allclose(tr.timestamps, truth["t"], rtol=0, atol=1e-12)
    np.testing.assert_array_equal(tr.positions, truth["p"])
    np.testing.assert_allclose(tr.orientations, truth["q"], rtol=0, atol=1e-15)
    np.testing.assert_array_equal(tr.columns["quality_score"], truth["quality"])
    np.testing.assert_array_equal(tr.columns["angular_velocity_body"], truth["w"])
    np.testing.assert_array_equal(tr.columns["gravity_world"], truth["g"])
    vel = "linear_velocity_body" if loop == "closed" else "linear_velocity_world"
    np.testing.assert_array_equal(tr.columns[vel], truth["v"])
    assert ("linear_velocity_world" in tr.columns) == (loop == "open")
    utc = tr.columns["utc_s"]
    assert np.isnan(utc[sorted(unknown)]).all() and np.isfinite(np.delete(utc, sorted(unknown))).all()
    np.testing.assert_array_equal(tr.columns["frame_index"], truth["frame"])
    assert [c[0] for c in tr.meta["frame_changes"]] == sorted(changes)
    assert len(tr.meta["frame_uids"]) == len(changes) + 1
    assert tr.meta["aria_loop"] == loop
    # the columns travel with a selection
    half = tr[::2]
    np.testing.assert_array_equal(half.columns["quality_score"], truth["quality"][::2])


def test_unsorted_nan_and_duplicate_rows_keep_their_columns(tmp_path):
    text, truth = _rows(6, 1, "closed")
    lines = text.splitlines()
    lines[2], lines[3] = lines[3], lines[2]                 # unsorted
    lines.insert(5, lines[4])                                # a repeated device stamp
    f = lines[6].split(",")
    f[19] = "nan"                                            # NaN quality score
    lines[6] = ",".join(f)
    path = tmp_path / "closed_loop_trajectory.csv"
    path.write_text("\n".join(lines) + "\n")
    tr, rep = io.read_with_report(path)
    assert rep.repaired["unsorted"] == 1 and rep.refused == {"duplicate_timestamp": 1, "nan": 1}
    assert (np.diff(tr.timestamps) > 0).all() and len(tr) == 5
    kept = [0, 1, 2, 3, 5]
    np.testing.assert_array_equal(tr.columns["quality_score"], truth["quality"][kept])
    np.testing.assert_array_equal(tr.positions, truth["p"][kept])


def test_frame_changes_split_segments(tmp_path):
    from xrlab.core.xr_measures import frame_segments

    text, _ = _rows(40, 2, "open", uid_changes=(15, 30))
    path = tmp_path / "open_loop_trajectory.csv"
    path.write_text(text)
    tr = io.read(path)
    seg = frame_segments(tr, jump_speed=None)
    assert seg["start_idx"].tolist() == [0, 15, 30] and seg["end_idx"].tolist() == [14, 29, 39]
    assert seg["kind"].tolist() == ["tracking", "jump", "jump"]
    assert tr.meta["frame_uids"][0] in seg["reason"][1] and "coordinate frame changed" in seg["reason"][2]


@pytest.mark.parametrize("header, match", [
    ("tracking_timestamp_us,tx_world_device,ty_world_device", "lacks the pose columns"),
    ("tracking_timestamp_us,tx_world_device,tx_odometry_device", "both"),
    ("tracking_timestamp_us,tracking_timestamp_us,tx_world_device", "twice"),
])
def test_bad_headers(tmp_path, header, match):
    path = tmp_path / "a.csv"
    path.write_text(header + "\n1,2,3\n")
    with pytest.raises(FormatError, match=match):
        io.read(path, format="aria")


def test_bad_rows_name_the_line(tmp_path):
    text, _ = _rows(8, 3, "closed")
    lines = text.splitlines()
    lines[4] = lines[4].replace(",", ",,", 1)       # a field too many
    path = tmp_path / "closed_loop_trajectory.csv"
    path.write_text("\n".join(lines) + "\n")
    with pytest.raises(FormatError, match=r":5: .*fields"):
        io.read(path)
    tr, rep = io.read_with_report(path, on_bad_lines="skip")
    assert rep.refused == {"wrong_field_count": 1} and len(tr) == 7


def test_no_header_is_refused(tmp_path):
    path = tmp_path / "a.csv"
    path.write_text("1,2,3,4,5,6,7,8\n")
    with pytest.raises(FormatError, match="no header"):
        io.read(path, format="aria")


# ------------------------------------------------------------------------- ov_eval and bag covariance
def _covariances(n, rng):
    A = rng.normal(size=(n, 6, 6))
    cov = A @ np.swapaxes(A, 1, 2) + 0.1 * np.eye(6)
    cov[:, :3, 3:] = 0.0
    cov[:, 3:, :3] = 0.0   # the format has no cross terms
    return cov


@settings(max_examples=20)
@given(n=st.integers(1, 40), seed=st.integers(0, 10 ** 6))
def test_ov_eval_round_trip(tmp_path_factory, n, seed):
    rng = np.random.default_rng(seed)
    tr = random_traj(n=n, seed=seed)
    tr = tr.replace(columns={"covariance": _covariances(n, rng)})
    path = io.write_ov_eval(tmp_path_factory.mktemp("ov") / "stamped_traj_estimate.txt", tr)
    assert io.detect_format(path)[0] == "ov-eval"
    back, rep = io.read_with_report(path)
    assert rep.data_lines_kept == n == rep.lines_total
    np.testing.assert_array_equal(back.timestamps, tr.timestamps)
    np.testing.assert_array_equal(back.positions, tr.positions)
    np.testing.assert_array_equal(back.columns["covariance"], tr.columns["covariance"])
    assert back.meta["covariance_orientation_frame"] == "body"


def test_ov_eval_field_order(tmp_path):
    path = tmp_path / "e.txt"
    #            t   x y z qx qy qz qw  Pr11..Pr33 (orientation)  Pt11..Pt33 (position)
    path.write_text("# timestamp tx ty tz qx qy qz qw Pr11 Pr12 Pr13 Pr22 Pr23 Pr33 Pt11 Pt12 Pt13 Pt22 Pt23 Pt33\n"
                    "1.0 1 2 3 0 0 0 1  1 0.1 0.2 2 0.3 3  10 1 2 20 3 30\n")
    tr = io.read(path)
    c = tr.columns["covariance"][0]
    np.testing.assert_array_equal(c[3:, 3:], [[1, 0.1, 0.2], [0.1, 2, 0.3], [0.2, 0.3, 3]])
    np.testing.assert_array_equal(c[:3, :3], [[10, 1, 2], [1, 20, 3], [2, 3, 30]])
    with pytest.raises(XrlabError, match="no \\(N, 6, 6\\) 'covariance'"):
        io.write_ov_eval(tmp_path / "x.txt", random_traj(n=3))


@pytest.mark.timeout(60)
@pytest.mark.parametrize("msgtype", ["geometry_msgs/msg/PoseWithCovarianceStamped", "nav_msgs/msg/Odometry"])
def test_bag_covariance_is_kept(tmp_path, msgtype):
    tr = random_traj(n=12)
    cov = _covariances(12, np.random.default_rng(4))
    cov[:, :3, 3:] = 0.5   # ROS carries cross terms: kept as they are
    p = write_bag(tmp_path / "c.bag", tr, msgtype=msgtype, covariance=cov)
    back, rep = io.read_bag(p)
    np.testing.assert_array_equal(back.columns["covariance"], cov)
    assert back.meta["covariance_orientation_frame"] == "unspecified"
    assert "covariance" not in io.read(write_bag(tmp_path / "plain.bag", tr)).columns
