"""Hypothesis-generated malformed files for every text reader.

Each example is a file built from randomly chosen line kinds: good lines, duplicate and
unsorted stamps, NaN fields, truncated lines, wrong field counts, random garbage, blank and
comment lines, with or without BOM, CRLF and a final newline. Whatever the reader does, it
must either return data whose report accounts for every line of the input, or raise a
FormatError naming the file (and, when it names a line, a line that really is malformed).
On files without malformed lines the kept count is predicted exactly.
"""

import tempfile
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from xrlab import FormatError, XrlabError
from xrlab import io
from xrlab.io import ORB_LOG_COLUMNS
from xrlab.io.xr_logs import DOTNET_UNIX_EPOCH_TICKS

BASE_S = 1706706430
UNIT = 10 ** 5  # times are integers in units of 10 us


def _q(i):
    a = 0.001 * i
    return [0.0, 0.0, float(np.sin(a)), float(np.cos(a))]


def _sec(T):
    return f"{BASE_S + T / UNIT:.5f}"


def _ns(T):
    return str((BASE_S * UNIT + T) * 10 ** 4)


def _pose(i):
    return [repr(0.1 + 0.001 * i), repr(-0.2), repr(1.5 + 0.0001 * i)]


def _quat_txt(i):
    return [repr(v) for v in _q(i)]


def _tum(T, i):
    return [_sec(T)] + _pose(i) + _quat_txt(i)


def _kitti(T, i):
    a = 0.001 * i
    c, s = np.cos(a), np.sin(a)
    m = [c, -s, 0.0, 0.1 * i, s, c, 0.0, 0.2, 0.0, 0.0, 1.0, 0.3]
    return [repr(float(v)) for v in m]


def _euroc_gt(T, i):
    q = _quat_txt(i)
    return [_ns(T)] + _pose(i) + [q[3], q[0], q[1], q[2]]


def _imu(T, i, t):
    return [t] + [repr(0.01 * i), "-0.02", "0.03", "0.1", "-9.81", repr(0.2 + 0.001 * i)]


def _ticks(T, i):
    ticks = str((BASE_S * UNIT + T) * 100 + DOTNET_UNIX_EPOCH_TICKS)
    return [ticks, ticks, "2024", "1", "31", "13", "7", "10", "0"] + _pose(i) + _quat_txt(i)


def _orb(T, i):
    vals = {c: repr(0.5 + 0.01 * i) for c in ORB_LOG_COLUMNS}
    vals["TimeStamp"] = _sec(T)
    vals["TrackMode"] = "2"
    for c, v in zip(["PX", "PY", "PZ", "QX", "QY", "QZ", "QW"], _pose(i) + _quat_txt(i)):
        vals[c] = v
    return [vals[c] for c in ORB_LOG_COLUMNS]


# name: (reader, separator, good-line fields, header line or None, header required, timed)
SPECS = {
    "tum": (io.read_tum, " ", _tum, "# timestamp tx ty tz qx qy qz qw", False, True),
    "vicon": (io.read_vicon_csv, " ", _tum, None, False, True),
    "kitti": (io.read_kitti, " ", _kitti, None, False, False),
    "arkit": (io.read_arkit_csv, " ", _tum, "timestamp pos_x pos_y pos_z qua_1 qua_2 qua_3 qua_4", False, True),
    "unity": (io.read_unity_csv, ",", _tum, "timestamp,pos_x,pos_y,pos_z,qua_1,qua_2,qua_3,qua_4", False, True),
    "unity-ticks": (io.read_unity_ticks, ",", _ticks, None, False, True),
    "euroc": (io.read_euroc_gt, ",", _euroc_gt,
              "#timestamp, p_RS_R_x [m], p_RS_R_y [m], p_RS_R_z [m], q_RS_w [], q_RS_x [], q_RS_y [], q_RS_z []",
              False, True),
    "euroc-imu": (io.read_euroc_imu, ",", lambda T, i: _imu(T, i, _ns(T)),
                  "#timestamp [ns],w_RS_S_x [rad s^-1],w_RS_S_y [rad s^-1],w_RS_S_z [rad s^-1],"
                  "a_RS_S_x [m s^-2],a_RS_S_y [m s^-2],a_RS_S_z [m s^-2]", False, True),
    "euroc-leica": (io.read_euroc_leica, ",", lambda T, i: [_ns(T)] + _pose(i),
                    "#timestamp [ns],p_RS_R_x [m],p_RS_R_y [m],p_RS_R_z [m]", False, True),
    "csv": (io.read_named_csv, ",", lambda T, i: [f'"{x}"' for x in _tum(T, i)],
            '"t_tool","x_tool","y_tool","z_tool","qx_tool","qy_tool","qz_tool","qw_tool"', True, True),
    "realsense-imu": (io.read_realsense_imu, ",", lambda T, i: _imu(T, i, _sec(T)), None, False, True),
    "camera-list": (io.read_camera_list, " ", lambda T, i: [_sec(T), f"./data/cam0/{_sec(T)}0.png"], None, False,
                    True),
    "orb-log": (io.read_orb_log, ",", _orb, ",".join(ORB_LOG_COLUMNS), True, True),
}

KINDS = ["good", "good", "good", "good", "dup", "unsorted", "nan", "truncated", "wrong", "garbage", "blank",
         "comment"]
BAD = {"truncated", "wrong", "garbage"}
ALPHABET = "0123456789.,;eE+- \t#\"'naifNAIF_:x/\u00e9\ufeff"


def _build(data, fmt):
    reader, sep, make, header, header_req, timed = SPECS[fmt]
    kinds = data.draw(st.lists(st.sampled_from(KINDS), max_size=25), label="kinds")
    with_header = header is not None and (header_req or data.draw(st.booleans(), label="header"))
    lines, line_kinds, stamps = [], [], []  # stamps: of the data lines a reader may keep (10 us units)
    if with_header:
        lines.append(header)
        line_kinds.append("header")
    i, T, last_T = 0, 0, None
    for j, k in enumerate(kinds):
        if k in ("dup", "unsorted") and (last_T is None or not timed):
            k = "good"
        if k == "good":
            T = i * 1000
            fields = make(T, i)
            last_T = T
            stamps.append(T)
            i += 1
        elif k == "dup":
            fields = make(last_T, i)
            stamps.append(last_T)
        elif k == "unsorted":
            fields = make(last_T - 510 - j, i)
            stamps.append(last_T - 510 - j)
        elif k == "nan":
            fields = make(i * 1000 + 1, i)
            c = data.draw(st.integers(0, len(fields) - 1), label="nan col")
            choices = ["nan", "NaN", "inf", "-inf"] + ([""] if sep != " " else [])
            if fmt == "camera-list":
                c = 0
            fields[c] = data.draw(st.sampled_from(choices), label="nan val")
        elif k == "truncated":
            full = sep.join(make(i * 1000 + 2, i))
            cut = data.draw(st.integers(1, max(1, len(full) - 2)), label="cut")
            lines.append(full[:cut])
            line_kinds.append(k)
            continue
        elif k == "wrong":
            fields = make(i * 1000 + 3, i)
            if data.draw(st.booleans(), label="drop"):
                fields = fields[:-1]
            else:
                fields = fields + ["1.0"]
        elif k == "garbage":
            lines.append(data.draw(st.text(alphabet=ALPHABET, max_size=60), label="garbage"))
            line_kinds.append(k)
            continue
        elif k == "blank":
            lines.append(data.draw(st.sampled_from(["", "   ", "\t"] + ([sep * 3] if sep != " " else [])),
                                   label="blank"))
            line_kinds.append(k)
            continue
        else:
            lines.append("# a comment, " + str(j))
            line_kinds.append(k)
            continue
        lines.append(sep.join(fields))
        line_kinds.append(k)
    bom = data.draw(st.booleans(), label="bom")
    crlf = data.draw(st.booleans(), label="crlf")
    final_nl = data.draw(st.booleans(), label="final newline")
    nl = "\r\n" if crlf else "\n"
    text = nl.join(lines) + (nl if final_nl and lines else "")
    n_lines = len(lines)
    if lines and not final_nl and lines[-1] == "":
        n_lines -= 1  # "a\n" + "" is the file "a\n": one line
        line_kinds = line_kinds[:-1]
    raw = (b"\xef\xbb\xbf" if bom else b"") + text.encode("utf-8")
    return raw, n_lines, line_kinds, stamps


def _expected_kept(line_kinds, timed):
    """Kept lines for a file without malformed lines (None when it has some)."""
    if BAD & set(line_kinds):
        return None
    n = sum(k in ("good", "dup", "unsorted") for k in line_kinds)
    if timed:
        n -= sum(k == "dup" for k in line_kinds)
    return n


@pytest.mark.timeout(120)
@pytest.mark.parametrize("fmt", list(SPECS))
@settings(derandomize=True, max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(data=st.data())
def test_malformed_files(fmt, data):
    reader, sep, make, header, header_req, timed = SPECS[fmt]
    raw, n_lines, line_kinds, stamps = _build(data, fmt)
    mode = data.draw(st.sampled_from(["raise", "skip"]), label="on_bad_lines")
    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / ("cam0.csv" if fmt == "camera-list" else "f.csv")
        path.write_bytes(raw)
        try:  # auto-detection on the same bytes: it may refuse the file (naming it) or read it
            tr, r2 = (io.read_imu if fmt in ("euroc-imu", "realsense-imu") else io.read_with_report)(
                path, on_bad_lines="skip")
        except XrlabError as e:  # e.g. detected as a format of the other kind (pose vs IMU)
            assert str(path) in str(e)
        else:  # what it read is accounted for, line by line
            r2.check()
            assert r2.lines_total == n_lines
        try:
            obj, rep = reader(path, on_bad_lines=mode)
        except FormatError as e:
            assert str(path) in str(e)
            if e.line is not None:
                assert mode == "raise", f"on_bad_lines='skip' must not raise for a line: {e}"
                assert 1 <= e.line <= n_lines and f"{path}:{e.line}:" in str(e)
                assert line_kinds[e.line - 1] in BAD | {"nan", "header"}, (line_kinds[e.line - 1], str(e))
                assert BAD & set(line_kinds), f"raised for a file without malformed lines: {e}"
            if getattr(e, "report", None) is not None:
                e.report.check()
                assert e.report.lines_total == n_lines
            return
        except XrlabError as e:  # pragma: no cover - a failure
            raise AssertionError(f"a non-FormatError XrlabError: {e!r}")
    rep.check()
    assert rep.lines_total == n_lines
    length = len(obj.trajectory) if fmt == "orb-log" else len(obj)
    assert length == rep.data_lines_kept
    exp = _expected_kept(line_kinds, timed)
    if exp is not None:
        assert rep.data_lines_kept == exp, (line_kinds, str(rep))
        assert rep.refused_total == sum(k == "nan" for k in line_kinds) + (
            sum(k == "dup" for k in line_kinds) if timed else 0)
        if timed:  # each unsorted line is earlier than the good line before it: moved once
            assert rep.repaired.get("unsorted", 0) == sum(k == "unsorted" for k in line_kinds)
    if timed and exp is not None:  # the kept stamps are those written, sorted, each once
        t = obj.trajectory.timestamps if fmt == "orb-log" else obj.timestamps
        want = BASE_S + np.unique(stamps) / UNIT
        np.testing.assert_allclose(t, want, rtol=0, atol=2e-6)


@pytest.mark.parametrize("fmt", list(SPECS))
def test_binary_and_empty_files(tmp_path, fmt):
    reader = SPECS[fmt][0]
    b = tmp_path / "bin.csv"
    b.write_bytes(b"\x00\x01\x02garbage\x00")
    with pytest.raises(FormatError, match="binary"):
        reader(b)
    e = tmp_path / "empty.csv"
    e.write_bytes(b"")
    with pytest.raises(FormatError):
        reader(e)
    with pytest.raises(FormatError, match="cannot read"):
        reader(tmp_path / "missing.csv")


@settings(derandomize=True, max_examples=50, deadline=None)
@given(raw=st.binary(max_size=300))
def test_detect_format_random_bytes(raw):
    with tempfile.TemporaryDirectory() as d:
        p = Path(d) / "x.txt"
        p.write_bytes(raw)
        try:
            name, reason = io.detect_format(p)
        except FormatError as e:
            assert str(p) in str(e)
            return
        assert name in io.FORMATS and reason


@pytest.mark.timeout(60)
@settings(derandomize=True, max_examples=30, deadline=None)
@given(raw=st.binary(max_size=400), prefix=st.booleans())
def test_bag_reader_random_bytes(raw, prefix):
    with tempfile.TemporaryDirectory() as d:
        p = Path(d) / "x.bag"
        p.write_bytes((b"#ROSBAG V2.0\n" if prefix else b"") + raw)
        with pytest.raises(FormatError, match="bag"):
            io.read_bag(p)


@pytest.mark.timeout(60)
def test_truncated_bag(tmp_path):
    from _io_testlib import random_traj, write_bag

    p = write_bag(tmp_path / "a.bag", random_traj(n=30))
    raw = p.read_bytes()
    # a ROS 1 bag's index is at its end, so any cut bag is refused as a whole, naming the file
    # (neither cut reads: there is no partial result whose report could be checked)
    for cut in (len(raw) // 3, len(raw) - 7):
        q = tmp_path / f"cut{cut}.bag"
        q.write_bytes(raw[:cut])
        with pytest.raises(FormatError, match=rf"cut{cut}\.bag: not a readable ROS 1 / ROS 2 bag"):
            io.read_bag(q)


def test_mid_file_garbage_message_names_line_and_fix(tmp_path):
    p = tmp_path / "MetaQuest3_x.csv"
    good = "1.0 0 0 0 0 0 0 1\n2.0 0 0 0 0 0 0 1\n"
    p.write_text(good + "oops\n" + "3.0 0 0 0 0 0 0 1\n")
    with pytest.raises(FormatError) as ei:
        io.read_tum(p)
    e = ei.value
    assert e.line == 3 and f"{p}:3:" in str(e) and "1 field, expected 8" in str(e) and "on_bad_lines='skip'" in str(e)
    tr, rep = io.read_tum(p, on_bad_lines="skip")
    assert len(tr) == 3 and rep.refused == {"wrong_field_count": 1} and rep.examples["wrong_field_count"] == [3]


def test_policies_counted(tmp_path):
    p = tmp_path / "t.txt"
    p.write_bytes(b"\xef\xbb\xbf# t x y z qx qy qz qw\r\n"
                  b"2.0\t0 0 0 0 0 0 1\r\n"
                  b"1.0  0 0 0 0 0 0 1 \r\n"    # unsorted, double space, trailing space
                  b"1.0 9 9 9 0 0 0 1\r\n"      # duplicate of the line above: the first is kept
                  b"\r\n"
                  b"3.0 nan 0 0 0 0 0 1\r\n"
                  b"4.0 0 0 0 0 0 0 1\r\n"
                  b"5.0 0 0")                  # truncated last line, no newline
    tr, rep = io.read_tum(p)
    assert rep.lines_total == 8 and rep.header == 1 and rep.blank == 1
    assert rep.refused == {"duplicate_timestamp": 1, "nan": 1, "truncated_last_line": 1}
    assert rep.repaired["unsorted"] == 2  # the two rows stamped 1.0 come after 2.0
    np.testing.assert_array_equal(tr.timestamps, [1.0, 2.0, 4.0])
    assert tr.positions[0, 0] == 0.0  # first of the duplicates kept
    assert "BOM" in str(rep) or "byte-order" in str(rep)
    assert "CRLF" in str(rep)


def test_utf16_and_old_mac(tmp_path):
    p = tmp_path / "u16.txt"
    p.write_bytes("1.0 0 0 0 0 0 0 1\n2.0 0 0 0 0 0 0 1\n".encode("utf-16"))
    assert len(io.read_tum(p)[0]) == 2
    m = tmp_path / "mac.txt"
    m.write_bytes(b"1.0 0 0 0 0 0 0 1\r2.0 0 0 0 0 0 0 1\r")
    tr, rep = io.read_tum(m)
    assert len(tr) == 2 and rep.lines_total == 2


def test_bad_quaternion(tmp_path):
    p = tmp_path / "q.txt"
    p.write_text("1.0 0 0 0 0 0 0 1\n2.0 0 0 0 1 2 3 4\n3.0 0 0 0 0 0 0 1\n")
    with pytest.raises(FormatError, match="norm") as ei:
        io.read_tum(p)
    assert ei.value.line == 2
    tr, rep = io.read_tum(p, on_bad_lines="skip")
    assert rep.refused == {"bad_quaternion": 1} and len(tr) == 2


def test_invalid_option_values(tmp_path):
    p = tmp_path / "a.txt"
    p.write_text("1.0 0 0 0 0 0 0 1\n")
    with pytest.raises(XrlabError, match="on_bad_lines"):
        io.read_tum(p, on_bad_lines="ignore")
    with pytest.raises(XrlabError, match="time_column"):
        io.read_unity_ticks(p, time_column="c")
    with pytest.raises(XrlabError, match="time_unit"):
        io.read_named_csv(p, time_unit="h")


def test_every_reason_a_reader_uses_is_listed():
    """REFUSE_REASONS / REPAIR_REASONS say they list every reason: check it against the readers' source."""
    import re

    from xrlab.io import report

    src = "\n".join(p.read_text(encoding="utf-8") for p in Path(io.__file__).parent.glob("*.py"))
    refused = set(re.findall(r'\.refuse\(\s*"([a-z_]+)"', src))
    refused |= set(re.findall(r'(?:status\[[^\]]+\] =|reason =) \("([a-z_]+)"', src))
    repaired = set(re.findall(r'\.repair\(\s*"([a-z_]+)"', src))
    assert {"bad_rotation", "wrong_field_count", "unparseable_number"} <= refused  # the patterns do match
    assert "float_formatted_int" in repaired
    assert refused - set(report.REFUSE_REASONS) == set()
    assert repaired - set(report.REPAIR_REASONS) == set()
