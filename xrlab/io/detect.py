"""Guess a file's format from its content: :func:`detect_format`.

Rules, in order (the returned reason says which fired):

1. a folder with ``metadata.yaml``, a ``.bag``/``.db3``/``.mcap`` file, or the magic bytes of a
   ROS 1 bag, MCAP or SQLite file -> ``bag``;
2. a header line: ``timestamp pos_x ... qua_4`` space separated -> ``arkit``, comma/semicolon
   -> ``unity``; ``TimeStamp``+``TrackMode`` -> ``orb-log``; ``#timestamp`` with ``q_RS_w`` ->
   ``euroc``, with ``w_RS_S_x`` -> ``euroc-imu``, 4 columns with ``p_RS_R_x`` -> ``euroc-leica``;
   a ``#`` header naming 8 whitespace-separated TUM columns -> ``tum``; a header with
   ``tracking_timestamp_us`` and ``tx_world_device`` or ``tx_odometry_device`` -> ``aria`` (Project
   Aria MPS trajectory, :mod:`xrlab.io.aria`); any other header whose
   names match t x y z qx qy qz qw (:mod:`xrlab.io.named_csv`) -> ``csv``;
3. no header: 8 numbers -> ``tum`` (``vicon`` when the file sits in the ``gt/`` folder of a
   testbed recording, i.e. beside ``xr/`` or ``sensor/`` or inside a ``data<N>`` trial);
   12 -> ``kitti``; 20 space-separated -> ``ov-eval`` (OpenVINS' ov_eval text format with
   covariance, :mod:`xrlab.io.ov_eval`); 16 comma fields starting with two 18-digit integers -> ``unity-ticks``;
   7 comma numbers -> ``euroc-imu`` when the first is integer ns (> 1e17), else
   ``realsense-imu``; 4 with ns -> ``euroc-leica``; ``<t> <path>.png`` -> ``camera-list``.
"""

from __future__ import annotations

import re
from pathlib import Path

_HOW_TO_NAME = ("name the format: read(path, format=...) in Python, --ref-format/--est-format on the "
                "command line (tum, kitti, euroc, vicon, arkit, unity, unity-ticks, csv, bag, aria, ov-eval)")

from xrlab.errors import FormatError, XrlabError
from xrlab.io._text import is_blank, is_number, load_lines, parse_number, sniff_sep, split_fields
from xrlab.io.aria import is_aria_header
from xrlab.io.named_csv import match_columns

__all__ = ["detect_format", "FORMATS", "TRAJECTORY_FORMATS"]

#: every format name :func:`detect_format` can return
FORMATS = ("tum", "vicon", "kitti", "euroc", "euroc-imu", "euroc-leica", "arkit", "unity", "unity-ticks", "csv",
           "bag", "realsense-imu", "camera-list", "orb-log", "aria", "ov-eval")
#: the formats :func:`xrlab.io.read` turns into a Trajectory
TRAJECTORY_FORMATS = ("tum", "vicon", "kitti", "euroc", "euroc-leica", "arkit", "unity", "unity-ticks", "csv",
                      "bag", "orb-log", "aria", "ov-eval")

_APP_HEADER = ["timestamp", "pos_x", "pos_y", "pos_z", "qua_1", "qua_2", "qua_3", "qua_4"]
_MAGIC = {b"#ROSBAG V2.0": "ROS 1 bag", b"\x89MCAP": "MCAP (ROS 2) bag",
          b"SQLite format 3\x00": "SQLite (ROS 2 db3) bag"}


def in_testbed_gt(path):
    """True when ``path`` is in the ``gt/`` folder of a testbed trial (Vicon logger files)."""
    p = Path(path).resolve()
    if p.parent.name != "gt":
        return False
    trial = p.parent.parent
    return (trial / "xr").is_dir() or (trial / "sensor").is_dir() or bool(re.fullmatch(r"data\d*", trial.name))


def detect_format(path):
    """Guess the format of ``path`` from its content.

    Returns
    -------
    (str, str)
        A name of :data:`FORMATS` and the reason, e.g.
        ``("tum", "8 space-separated numbers per line, no header -> tum")``.

    Raises
    ------
    FormatError
        When no rule fits (the message says what the file looks like).
    """
    p = Path(path)
    if p.is_dir():
        if (p / "metadata.yaml").exists():
            return "bag", "folder with metadata.yaml -> bag (ROS 2)"
        raise FormatError(p, None, "a folder without metadata.yaml: not a ROS 2 bag; pass a file")
    if p.suffix.lower() in (".bag", ".db3", ".mcap"):
        return "bag", f"extension {p.suffix} -> bag"
    try:
        with open(p, "rb") as f:
            head = f.read(16)
    except OSError as e:
        raise FormatError(p, None, f"cannot read: {e.strerror or e}") from None
    for magic, what in _MAGIC.items():
        if head.startswith(magic):
            return "bag", f"starts with the magic bytes of a {what} -> bag"
    L = load_lines(p, max_bytes=1 << 16)
    lines = L.lines[:-1] if len(L.lines) > 1 else L.lines  # the chunk's last line may be cut
    sep = sniff_sep(lines)
    sep_name = {None: "space", ",": "comma", ";": "semicolon"}[sep]
    content = [s for s in lines if not is_blank(s, sep)]
    if not content:
        raise FormatError(p, None, "empty file (no data lines)")
    header = None
    data = []
    for s in content[:60]:
        st = s.lstrip()
        toks = split_fields(st.lstrip("#"), sep)
        if header is None and not data and len(toks) > 1 and not all(is_number(x) for x in toks) \
                and (st.startswith("#") or not any(is_number(x) for x in toks)):
            header = (toks, st.startswith("#"))
            continue
        if st.startswith("#"):
            continue
        data.append(split_fields(s, sep))
    if header is not None:
        return _by_header(p, header, sep, sep_name, data)
    return _by_data(p, data, sep, sep_name)


def _by_header(p, header, sep, sep_name, data):
    toks, hashed = header
    low = [t.strip().lower() for t in toks]
    if low == _APP_HEADER:
        if sep is None:
            return "arkit", "header 'timestamp pos_x ... qua_4', space separated -> arkit (AVP app)"
        return "unity", f"header 'timestamp,pos_x,...,qua_4', {sep_name} separated -> unity (Unity app)"
    if "timestamp" in low and "trackmode" in low:
        return "orb-log", "header with TimeStamp and TrackMode -> orb-log (ORB-SLAM3 log)"
    joined = " ".join(low)
    if sep is None and len(low) == 20 and "pr11" in low and "pt33" in low:
        return "ov-eval", "header naming t x y z qx qy qz qw Pr11..Pr33 Pt11..Pt33 -> ov-eval (OpenVINS, with covariance)"
    if sep == "," and is_aria_header(low):
        loop = "closed loop (T_world_device)" if "tx_world_device" in low else "open loop (T_odometry_device)"
        return "aria", f"header with tracking_timestamp_us and MPS pose columns -> aria (Project Aria MPS, {loop})"
    if low[0].startswith("timestamp") and hashed and sep == ",":
        if "q_rs_w" in joined:
            return "euroc", "'#timestamp' header with q_RS_w columns -> euroc (ground truth, w-first quaternion)"
        if "w_rs_s_x" in joined and "a_rs_s_x" in joined:
            return "euroc-imu", "'#timestamp' header with w_RS_S / a_RS_S columns -> euroc-imu"
        if len(low) == 4 and "p_rs_r_x" in joined:
            return "euroc-leica", "'#timestamp' header with 4 columns p_RS_R_x.. -> euroc-leica (positions only)"
    try:
        match_columns(toks)
    except XrlabError as e:
        raise FormatError(p, None, f"unknown header {toks}: {e}") from None
    if hashed and sep is None and len(toks) == 8:
        return "tum", "'#' header with 8 space-separated column names -> tum"
    return "csv", f"header naming t x y z qx qy qz qw columns ({sep_name} separated) -> csv"


def _by_data(p, data, sep, sep_name):
    if not data:
        raise FormatError(p, None, "only comments; no data lines")
    counts = {}
    for row in data:
        counts[len(row)] = counts.get(len(row), 0) + 1
    n = max(counts, key=counts.get)
    rows = [r for r in data if len(r) == n]
    first = rows[0]
    numeric = all(all(is_number(x) for x in r) for r in rows[:20])
    if n == 2 and sep is None and is_number(first[0]) and re.search(r"\.(png|jpe?g|pgm|bmp|tiff?)$", first[1], re.I):
        return "camera-list", "lines '<t> <image path>' -> camera-list"
    if not numeric:
        raise FormatError(p, None, f"no header and non-numeric fields ({n} {sep_name}-separated fields, e.g. "
                          f"{first[:4]}); {_HOW_TO_NAME}")
    big = abs(parse_number(first[0])) > 1e17
    if n == 8:
        if sep is None and in_testbed_gt(p):
            return "vicon", "8 space-separated numbers per line, no header, in a testbed gt/ folder -> vicon"
        how = "" if sep is None else f" (read with sep={sep!r})"
        if big and sep == ",":
            return "euroc", "8 comma-separated numbers starting with integer ns -> euroc"
        return "tum", f"8 {sep_name}-separated numbers per line, no header -> tum{how}"
    if n == 12 and sep is None:
        return "kitti", "12 space-separated numbers per line -> kitti (3x4 poses, no timestamps)"
    if n == 20 and sep is None:
        return "ov-eval", ("20 space-separated numbers per line -> ov-eval (OpenVINS ov_eval: t x y z qx qy qz qw "
                           "and the orientation and position covariances)")
    if n == 16 and sep == "," and all(re.fullmatch(r"\d{17,19}", x) for x in first[:2]):
        return "unity-ticks", "16 comma-separated fields starting with two .NET tick counts -> unity-ticks"
    if n == 7 and sep == ",":
        if big:
            return "euroc-imu", "7 comma-separated numbers starting with integer ns -> euroc-imu"
        return "realsense-imu", "7 comma-separated numbers, t in seconds -> realsense-imu (t, gyro, accel)"
    if n == 4 and sep == "," and big:
        return "euroc-leica", "4 comma-separated numbers starting with integer ns -> euroc-leica"
    raise FormatError(p, None, f"{n} {sep_name}-separated numbers per line matches no known format; {_HOW_TO_NAME}")
