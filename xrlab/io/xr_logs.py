"""Headset app logs: the Apple Vision Pro app (ARKit), the testbed's Unity apps, and raw Unity
logs stamped with .NET ``DateTime`` ticks (e.g. the Quest ``center_eye_data/*.txt`` files).

Formats (reference-testbed.md §1.2, §1.3)
-----------------------------------------
AVP app (``frame="arkit"``: right-handed, y up, -z forward)
    header ``timestamp pos_x pos_y pos_z qua_1 qua_2 qua_3 qua_4``, single-space separated rows
    ``t x y z qx qy qz qw``; t is the mocap ROS clock (epoch s), positions/quaternions Float32
    printed with Swift ``description`` (shortest round-trip text of the float32, ``1e-05``).
Unity app (``frame="unity"``: left-handed, y up, +z forward)
    header ``timestamp,pos_x,pos_y,pos_z,qua_1,qua_2,qua_3,qua_4``, comma separated, xyzw;
    C# default ``ToString()`` (Mono: ``G7`` for float, ``G15`` for double), culture dependent.
Unity raw log with ticks (``frame="unity"``)
    no header, 16 comma-separated fields ``ticks_a, ticks_b, year, month, day, hour, minute,
    second, millisecond, x, y, z, qx, qy, qz, qw``; ticks are 100 ns since 0001-01-01.
"""

from __future__ import annotations

import numpy as np

from xrlab.errors import XrlabError
from xrlab.io._common import make_trajectory
from xrlab.io._text import parse_table, seconds_from_int
from xrlab.io._write import check_frame, fmt_float32, fmt_g, fmt_repr, write_lines

__all__ = [
    "read_arkit_csv",
    "read_unity_csv",
    "read_unity_ticks",
    "ARKIT_HEADER",
    "UNITY_HEADER",
    "DOTNET_UNIX_EPOCH_TICKS",
    "write_arkit_csv",
    "write_unity_csv",
    "write_unity_ticks",
]

ARKIT_HEADER = "timestamp pos_x pos_y pos_z qua_1 qua_2 qua_3 qua_4"
UNITY_HEADER = "timestamp,pos_x,pos_y,pos_z,qua_1,qua_2,qua_3,qua_4"
#: .NET ``DateTime(1970, 1, 1).Ticks``: ticks (100 ns) from 0001-01-01 to the Unix epoch
DOTNET_UNIX_EPOCH_TICKS = 621_355_968_000_000_000


_EXPECT8 = "timestamp x y z qx qy qz qw"


def read_arkit_csv(path, *, name=None, frame="arkit", on_bad_lines="raise"):
    """Read an AVP-app log: optional header, ``t x y z qx qy qz qw`` separated by whitespace.

    Frame ``"arkit"`` (right-handed, y up, -z forward); t on the mocap clock (epoch s) as
    written by the app. Tolerance and policies as :func:`xrlab.io.tum.read_tum`.

    Returns
    -------
    (Trajectory, LoadReport)
    """
    fmt = "arkit"
    tab = parse_table(path, fmt, ncols=8, sep="auto", on_bad_lines=on_bad_lines, expect=_EXPECT8)
    v = tab.values
    return make_trajectory(tab.lines.path, fmt, v[:, 0], v[:, 1:4], v[:, 4:8], tab.line_no, tab.report,
                           name=name, frame=frame, on_bad_lines=on_bad_lines, expect=_EXPECT8)


def read_unity_csv(path, *, name=None, frame="unity", on_bad_lines="raise"):
    """Read a testbed Unity-app log: header ``timestamp,pos_x,...,qua_4``, ``t,x,y,z,qx,qy,qz,qw``.

    Frame ``"unity"`` (left-handed, y up, +z forward): **no conversion is made**; use
    ``traj.in_frame("arkit")`` etc. Culture-mangled files are read: ``;`` separators with
    decimal commas, or ``,`` separators where every value has a decimal comma (exactly twice
    the fields); both counted in ``repaired["comma_decimal"]``. A line with a count between is
    ambiguous and refused as ``wrong_field_count``.

    Returns
    -------
    (Trajectory, LoadReport)
    """
    fmt = "unity"
    tab = parse_table(path, fmt, ncols=8, sep="auto", comma_decimal=True, on_bad_lines=on_bad_lines,
                      expect=_EXPECT8)
    v = tab.values
    return make_trajectory(tab.lines.path, fmt, v[:, 0], v[:, 1:4], v[:, 4:8], tab.line_no, tab.report,
                           name=name, frame=frame, on_bad_lines=on_bad_lines, expect=_EXPECT8)


#: two tick columns further apart than this (s) count as disagreeing
TICKS_TOLERANCE_S = 1e-3


def read_unity_ticks(path, *, name=None, frame="unity", time_column="auto", on_bad_lines="raise"):
    """Read a raw Unity log stamped with .NET ``DateTime`` ticks (16 fields, no header).

    Fields: ``ticks_a, ticks_b, year, month, day, hour, minute, second, millisecond, x, y, z,
    qx, qy, qz, qw``. Ticks are 100 ns since 0001-01-01, converted exactly (int64) to Unix
    seconds assuming they are UTC: ``t = (ticks - 621355968000000000) / 1e7``.

    Which column is the time: the two tick columns need not agree. In the Quest Pro log of
    the real data ``ticks_a`` runs exactly 3600 s ahead of ``ticks_b`` (a local-time clock at
    UTC+1), while ``ticks_b`` agrees with the date-time fields and with the robot's ROS (UTC)
    clock. ``time_column="auto"`` (default) takes the tick column that matches the date-time
    fields to the millisecond on more rows (``ticks_b`` on a tie); ``"a"`` or ``"b"`` force it.
    Rows where the two columns differ by more than :data:`TICKS_TOLERANCE_S` are kept and
    counted in ``repaired["ticks_disagree"]``; the median difference is in the notes and in
    ``meta["ticks_a_minus_b_s"]``. A partially written last line is dropped
    (``refused["truncated_last_line"]``).

    Returns
    -------
    (Trajectory, LoadReport)
        Frame ``"unity"`` (left-handed), no conversion.
    """
    fmt = "unity-ticks"
    if time_column not in ("auto", "a", "b"):
        raise XrlabError(f"time_column must be 'auto', 'a' or 'b', got {time_column!r}")
    expect = "ticks_a, ticks_b, Y, M, D, h, m, s, ms, x, y, z, qx, qy, qz, qw"
    tab = parse_table(path, fmt, ncols=16, sep=",", int_cols=tuple(range(9)), header="auto",
                      on_bad_lines=on_bad_lines, expect=expect)
    rep = tab.report
    n = len(tab.line_no)
    ta = tab.ints[0] - DOTNET_UNIX_EPOCH_TICKS
    tb = tab.ints[1] - DOTNET_UNIX_EPOCH_TICKS
    fields_ms = _date_fields_ms(tab.ints, n)
    match_a = int((np.abs(ta // 10_000 - fields_ms) <= 1).sum())
    match_b = int((np.abs(tb // 10_000 - fields_ms) <= 1).sum())
    col = time_column if time_column != "auto" else ("a" if match_a > match_b else "b")
    ticks = ta if col == "a" else tb
    diff = (ta - tb).astype(np.float64) / 1e7
    dis = np.abs(diff) > TICKS_TOLERANCE_S
    meta = {"time_column": "ticks_" + col, "ticks_a_minus_b_s": float(np.median(diff)) if n else 0.0}
    if n:
        rep.notes.append(f"time = ticks_{col} as UTC (date-time fields match ticks_a on {match_a}, ticks_b on "
                         f"{match_b} of {n} rows)")
    if dis.any():
        rep.repair("ticks_disagree", tab.line_no[dis])
        rep.notes.append(f"ticks_a - ticks_b: median {np.median(diff[dis]):.6f} s on the {int(dis.sum())} "
                         f"disagreeing rows (tolerance {TICKS_TOLERANCE_S} s)")
    t = seconds_from_int(ticks, 10_000_000)
    v = tab.values
    return make_trajectory(tab.lines.path, fmt, t, v[:, 9:12], v[:, 12:16], tab.line_no, rep, name=name,
                           frame=frame, on_bad_lines=on_bad_lines, meta=meta, expect=expect)


def _date_fields_ms(ints, n):
    """Unix milliseconds from the year..millisecond fields; rows that are not a valid date get
    -10**15 ms, which matches no tick."""
    if n == 0:
        return np.zeros(0, np.int64)
    Y, M, D, h, m, s, ms = (ints[c] for c in range(2, 9))
    ok = (Y >= 1970) & (Y <= 9999) & (M >= 1) & (M <= 12) & (D >= 1) & (D <= 31) & (h < 24) & (m < 60) & (s < 61)
    out = np.full(n, -(10 ** 15), dtype=np.int64)
    if ok.any():
        ym = ((Y[ok] - 1970) * 12 + (M[ok] - 1)).astype("datetime64[M]")
        days = (ym.astype("datetime64[D]") - np.datetime64("1970-01-01", "D")).astype(np.int64) + D[ok] - 1
        out[ok] = (((days * 24 + h[ok]) * 60 + m[ok]) * 60 + s[ok]) * 1000 + ms[ok]
    return out


def write_arkit_csv(path, traj, *, precision="device"):
    """Write an AVP-app log (``xr/AppleVisionPro_<timestamp>.csv``).

    Parameters
    ----------
    path : str or os.PathLike
        Output file; parent folders are created.
    traj : Trajectory
        In the ARKit convention (frame ``"arkit"``, ``"openxr"`` or ``"unknown"``; another frame
        raises :class:`~xrlab.errors.FrameError`: the writer writes numbers, it does not convert).
        Timestamps in seconds on the mocap clock, xyzw quaternions.
    precision : {"device", "full"}
        ``"device"`` (default) writes positions and quaternions as the app does: rounded to
        float32 and printed shortest (Swift ``Float.description``); the timestamp is a Double,
        written with ``repr``. ``"full"`` writes every value with ``repr`` (float64, exact).

    Returns
    -------
    pathlib.Path
    """
    check_frame(traj, ("arkit", "openxr"), "write_arkit_csv", "arkit")
    t = fmt_repr(traj.timestamps[:, None])
    vals = np.column_stack([traj.positions, traj.orientations])
    v = _values(vals, precision, "write_arkit_csv", float32=True)
    return write_lines(path, (" ".join(a + b) for a, b in zip(t, v)), header=ARKIT_HEADER)


def write_unity_csv(path, traj, *, precision="device", decimal_comma=False):
    """Write a testbed Unity-app log (``xr/<Device>_<timestamp>.csv``, MQ3 / HL2 / ML2 / XR2U).

    Parameters
    ----------
    path : str or os.PathLike
        Output file; parent folders are created.
    traj : Trajectory
        Already in Unity's left-handed convention (frame ``"unity"`` or ``"unknown"``; another
        frame raises :class:`~xrlab.errors.FrameError`; convert with ``traj.in_frame("unity")``).
    precision : {"device", "full"}
        ``"device"`` (default): C# (Mono) ``ToString()``: ``G15`` for the double timestamp,
        ``G7`` for the float positions and quaternions (``-1.854077E-05``). ``"full"``: ``repr``.
    decimal_comma : bool
        Reproduce the culture bug of a device set to e.g. German: decimal commas while the
        field separator stays ``,`` (a line then has up to twice the fields). For testing readers.

    Returns
    -------
    pathlib.Path
    """
    check_frame(traj, ("unity",), "write_unity_csv", "unity")
    if precision == "device":
        t = fmt_g(traj.timestamps[:, None], 15)
        v = fmt_g(np.column_stack([traj.positions, traj.orientations]), 7)
    else:
        t = fmt_repr(traj.timestamps[:, None])
        v = _values(np.column_stack([traj.positions, traj.orientations]), precision, "write_unity_csv")
    rows = (a + b for a, b in zip(t, v))
    if decimal_comma:
        rows = ([s.replace(".", ",") for s in r] for r in rows)
    return write_lines(path, (",".join(r) for r in rows), header=UNITY_HEADER)


def write_unity_ticks(path, traj, *, ticks_a_offset_s=0.0):
    """Write a raw Unity log stamped with .NET ticks (16 fields, no header; see module doc).

    ``ticks_b`` and the date fields are the trajectory's Unix time in UTC; ``ticks_a`` is the
    same plus ``ticks_a_offset_s`` seconds (e.g. 3600 to mimic a local-time column, as in the
    Quest Pro log). Positions and quaternions are written with C# ``G7``. Frame must be
    ``"unity"`` or ``"unknown"``.
    """
    check_frame(traj, ("unity",), "write_unity_ticks", "unity")
    t = np.asarray(traj.timestamps, dtype=np.float64)
    if len(t) and (t.min() < 0 or t.max() > 253402300799):
        raise XrlabError("write_unity_ticks: timestamps must be Unix seconds within years 1970..9999")
    sec = np.floor(t)
    ticks_b = (sec.astype(np.int64) * 10_000_000 + np.round((t - sec) * 1e7).astype(np.int64)
               + DOTNET_UNIX_EPOCH_TICKS)  # split so the 1e16-sized product stays exact
    ticks_a = ticks_b + int(round(ticks_a_offset_s * 1e7))
    ms = (ticks_b - DOTNET_UNIX_EPOCH_TICKS) // 10_000
    dt = ms.astype("datetime64[ms]")
    years = dt.astype("datetime64[Y]").astype(int) + 1970
    months = dt.astype("datetime64[M]").astype(int) % 12 + 1
    days = (dt.astype("datetime64[D]") - dt.astype("datetime64[M]")).astype(int) + 1
    sod = (dt - dt.astype("datetime64[D]")).astype(np.int64)  # ms of day
    hh, mm, ss, mmm = sod // 3_600_000, sod // 60_000 % 60, sod // 1000 % 60, sod % 1000
    v = fmt_g(np.column_stack([traj.positions, traj.orientations]), 7)
    ints = np.column_stack([ticks_a, ticks_b, years, months, days, hh, mm, ss, mmm]).tolist()
    return write_lines(path, (",".join(map(str, i)) + "," + ",".join(r) for i, r in zip(ints, v)))


def _values(vals, precision, writer, float32=False):
    if precision == "device" and float32:
        return fmt_float32(vals)
    if precision in ("device", "full"):
        return fmt_repr(vals)
    raise XrlabError(f"{writer}: precision must be 'device' or 'full', got {precision!r}")
