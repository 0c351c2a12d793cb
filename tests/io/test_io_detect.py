"""Format detection on files written by our writers, and the LoadReport object itself."""

import numpy as np
import pandas as pd
import pytest
from _io_testlib import random_imu, random_traj

from xrlab import FormatError, XrlabError
from xrlab import io
from xrlab.io import ORB_LOG_COLUMNS, LoadReport


@pytest.fixture
def files(tmp_path):
    tr = random_traj()
    df = pd.DataFrame({c: np.ones(len(tr)) for c in ORB_LOG_COLUMNS})
    df["TimeStamp"] = tr.timestamps
    df[["QX", "QY", "QZ", "QW"]] = tr.orientations
    trial = tmp_path / "S1_Side_Featurerich_50" / "data0"
    (trial / "xr").mkdir(parents=True)
    return {
        "tum": io.write_tum(tmp_path / "a.txt", tr),
        "vicon": io.write_vicon_csv(trial / "gt" / "MetaQuest3_2024_01_31.csv", tr),
        "kitti": io.write_kitti(tmp_path / "k.txt", tr),
        "euroc": io.write_euroc_gt(tmp_path / "gt.csv", tr),
        "euroc-imu": io.write_euroc_imu(tmp_path / "eimu.csv", random_imu()),
        "arkit": io.write_arkit_csv(tmp_path / "avp.csv", tr.replace(frame="arkit")),
        "unity": io.write_unity_csv(tmp_path / "u.csv", tr),
        "unity-ticks": io.write_unity_ticks(tmp_path / "ticks.txt", tr),
        "realsense-imu": io.write_realsense_imu(tmp_path / "rs.csv", random_imu()),
        "camera-list": (io.write_camera_list(tmp_path / "cam0.csv", tr.timestamps), tmp_path / "cam0.csv")[1],
        "orb-log": io.write_orb_log(tmp_path / "log.csv", df),
    }


def test_detect_written_files(files):
    for fmt, p in files.items():
        name, reason = io.detect_format(p)
        assert name == fmt, (fmt, reason)


def test_tum_not_vicon_outside_testbed(files, tmp_path):
    gt = tmp_path / "gt"
    gt.mkdir()
    p = gt / "x.txt"
    p.write_bytes(files["tum"].read_bytes())
    assert io.detect_format(p)[0] == "tum"  # a gt/ folder alone is not a testbed trial
    name, reason = io.detect_format(files["vicon"])
    assert name == "vicon" and "gt/" in reason


def test_read_frames_by_format(files):
    assert io.read(files["vicon"]).frame == "vicon"
    assert io.read(files["arkit"]).frame == "arkit"
    assert io.read(files["unity"]).frame == "unity"
    assert io.read(files["unity-ticks"]).frame == "unity"
    assert io.read(files["tum"]).frame == "unknown"
    assert io.read(files["tum"], frame="openxr").frame == "openxr"
    assert io.read(files["kitti"]).meta["time_is_index"]
    with pytest.raises(XrlabError, match="read_camera_list"):
        io.read(files["camera-list"])


def test_detect_comma_tum_and_unknown(tmp_path):
    p = tmp_path / "c.txt"
    p.write_text("1.0,0,0,0,0,0,0,1\n2.0,0,0,0,0,0,0,1\n")
    name, reason = io.detect_format(p)
    assert name == "tum" and "sep=','" in reason
    assert len(io.read(p)) == 2
    q = tmp_path / "five.txt"
    q.write_text("1 2 3 4 5\n")
    with pytest.raises(FormatError, match="5 space-separated numbers"):
        io.detect_format(q)
    h = tmp_path / "h.csv"
    h.write_text("alpha,beta\n1,2\n")
    with pytest.raises(FormatError, match="unknown header"):
        io.detect_format(h)


def test_report_accounting_and_text():
    r = LoadReport(path="f.csv", format="tum", lines_total=10, data_lines_kept=6, header=1, blank=1)
    r.refuse("nan", [4, 5])
    r.repair("unsorted", [7])
    assert r.refused_total == 2 and r.check() is r
    s = str(r)
    assert "10 lines = 6 kept + 1 header + 1 blank + 2 refused" in s and "nan: 2 (lines 4, 5)" in s
    assert "unsorted: 1" in s
    d = r.as_dict()
    assert d["refused_nan"] == 2 and d["repaired_unsorted"] == 1
    r.data_lines_kept = 7
    with pytest.raises(XrlabError, match="does not add up"):
        r.check()
