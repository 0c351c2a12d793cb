"""CSV files whose columns are named ``t x y z qx qy qz qw`` under any prefix, suffix or quoting.

Examples that read: ``"t_tool","x_tool",...,"qw_tool"`` (the Quest hand-eye input files),
``timestamp,pos_x,...,qua_1..qua_4`` (Unity/AVP headers: ``qua_1..4`` = x y z w as the apps
write them), ``#timestamp, p_RS_R_x [m], ..., q_RS_w []`` (EuRoC), ``time,tx,ty,tz,qx,qy,qz,qw``,
``TimeStamp,PX,...,QW`` (ORB log). Column matching, per header name (lower case, split into
alphanumeric tokens):

- time: a token ``t``, ``time``, ``timestamp``, ``stamp``, ``ts``, ``sec``, ``secs``; unit ns if a
  token is ``ns``/``nsec``/``nanoseconds`` (or ``time_unit=``), ms if ``ms``, else seconds;
- quaternion: a token ``qx..qw``; or ``qua``/``q``/``quat``/``quaternion``/``orientation``/``rot``
  with an axis token ``x y z w`` (``qua_1..qua_4`` -> x, y, z, w);
- position: a token ``px..pz``, ``tx..tz``, ``x``/``y``/``z`` (with ``p``, ``pos``, ``position``,
  ``trans``, ``translation`` or alone);
- names with a token ``v``, ``vel``, ``velocity``, ``b``, ``bias``, ``acc``, ``gyro``, ``a``,
  ``omega``, ``w`` + axis (angular rate) are not pose columns.

Two columns claiming the same role raise :class:`~xrlab.errors.FormatError` listing them; pass
``columns={"t": "...", "x": "...", ...}`` to choose.
"""

from __future__ import annotations

import re

from xrlab.errors import FormatError, XrlabError
from xrlab.io._common import make_trajectory
from xrlab.io._text import (
    is_blank,
    load_lines,
    parse_number,
    parse_table,
    seconds_from_int,
    sniff_sep,
    split_fields,
)

__all__ = ["read_named_csv", "match_columns", "ROLES"]

ROLES = ("t", "x", "y", "z", "qx", "qy", "qz", "qw")
_TIME = {"t", "time", "timestamp", "timestamps", "stamp", "ts", "sec", "secs", "seconds", "timestamp_s"}
_NS = {"ns", "nsec", "nsecs", "nanoseconds"}
_QUAT = {"q", "qua", "quat", "quaternion", "orientation", "rot", "rotation", "ori"}
_POS = {"p", "pos", "position", "trans", "translation", "t"}
_NOT_POSE = {"v", "vel", "velocity", "b", "bias", "acc", "accel", "gyro", "a", "omega", "g", "ang", "angvel"}


def _tokens(name):
    return [x for x in re.split(r"[^a-z0-9]+", name.lower()) if x]


def _role(name):
    """-> (role or None, unit or None) for one header name."""
    toks = _tokens(name)
    if not toks:
        return None, None
    ts = set(toks)
    if ts & _NOT_POSE or ("w" in ts and ts & {"x", "y", "z"} and not ts & _QUAT):
        return None, None
    for k in ("qx", "qy", "qz", "qw"):
        if k in ts:
            return k, None
    if ts & _QUAT:
        for tok in reversed(toks):
            if tok in ("x", "y", "z", "w"):
                return "q" + tok, None
            if tok in ("1", "2", "3", "4"):
                return "q" + "xyzw"[int(tok) - 1], None
        return None, None
    for k in ("px", "py", "pz", "tx", "ty", "tz"):
        if k in ts:
            return k[1], None
    axes = [tok for tok in toks if tok in ("x", "y", "z")]
    if len(axes) == 1 and (len(ts - {"x", "y", "z"}) == 0 or ts & _POS or len(toks) <= 3):
        return axes[0], None
    if ts & _TIME or any(tok.startswith("timestamp") for tok in toks):
        unit = "ns" if ts & _NS else ("ms" if "ms" in ts else None)
        return "t", unit
    return None, None


def match_columns(header, columns=None):
    """Map roles ``t x y z qx qy qz qw`` to column indices of ``header`` (list of names).

    Returns
    -------
    (dict role -> index, time unit or None)

    Raises
    ------
    XrlabError
        A role missing or claimed by several columns (the message lists them).
    """
    header = [h.strip().lstrip("#").strip() for h in header]
    found, unit = {}, None
    if columns:
        bad = set(columns) - set(ROLES)
        if bad:
            raise XrlabError(f"columns= keys must be among {ROLES}, got {sorted(bad)}")
        for role, col in columns.items():
            if col not in header:
                raise XrlabError(f"column {col!r} (for {role!r}) not in the header {header}")
            found[role] = [header.index(col)]
    for i, h in enumerate(header):
        role, u = _role(h)
        if role is None or (columns and role in columns):
            continue
        found.setdefault(role, []).append(i)
        if role == "t":
            unit = u
    dup = {r: [header[i] for i in ix] for r, ix in found.items() if len(ix) > 1}
    missing = [r for r in ROLES if r not in found]
    if dup or missing:
        parts = []
        if missing:
            parts.append(f"no column for {', '.join(missing)}")
        if dup:
            parts.append("; ".join(f"{r!r} claimed by {names}" for r, names in dup.items()))
        raise XrlabError(f"header {header}: {'; '.join(parts)}; pass columns={{'t': ..., 'x': ..., ...}}")
    return {r: ix[0] for r, ix in found.items()}, unit


def read_named_csv(path, *, name=None, frame="unknown", columns=None, time_unit="auto", on_bad_lines="raise"):
    """Read a CSV with a header naming the pose columns (see module doc for the matching).

    Parameters
    ----------
    columns : dict, optional
        Explicit role -> header name, e.g. ``{"t": "stamp"}``; the other roles are matched.
    time_unit : {"auto", "s", "ms", "us", "ns"}
        Unit of the time column; "auto" takes ns/ms from the column name, else seconds.
        ns stamps are parsed as exact integers.

    Returns
    -------
    (Trajectory, LoadReport)
    """
    fmt = "csv"
    units = {"s": 1, "ms": 10 ** 3, "us": 10 ** 6, "ns": 10 ** 9}
    if time_unit != "auto" and time_unit not in units:
        raise XrlabError(f"time_unit must be 'auto' or one of {sorted(units)}, got {time_unit!r}")
    L = load_lines(path)
    sep = sniff_sep(L.lines)
    first = next((i for i, s in enumerate(L.lines) if not is_blank(s, sep)), None)
    if first is None:
        raise FormatError(L.path, None, "empty file; expected a header naming t x y z qx qy qz qw")
    header = split_fields(L.lines[first].lstrip().lstrip("#"), sep)
    try:
        roles, unit = match_columns(header, columns)
    except XrlabError as e:
        raise FormatError(L.path, first + 1, str(e)) from None
    if time_unit != "auto":
        unit = time_unit
    elif unit is None:
        unit = _guess_unit(L.lines, first, sep, roles["t"])
    int_cols = (roles["t"],) if unit != "s" else ()
    use = tuple(roles[r] for r in ROLES)
    tab = parse_table(L, fmt, ncols=len(header), sep=sep, int_cols=int_cols, use_cols=use,
                      on_bad_lines=on_bad_lines, expect=f"{len(header)} fields like the header")
    if tab.header is None:
        raise FormatError(L.path, first + 1, "the first line holds numbers; a named CSV needs a header line")
    v = tab.values
    if unit == "s":
        t = v[:, roles["t"]]
    else:
        t = seconds_from_int(tab.ints[roles["t"]], units[unit])
    p = v[:, [roles["x"], roles["y"], roles["z"]]]
    q = v[:, [roles["qx"], roles["qy"], roles["qz"], roles["qw"]]]
    tab.report.notes.append("columns: " + ", ".join(f"{r}={header[roles[r]]!r}" for r in ROLES)
                            + f"; time unit {unit}")
    return make_trajectory(L.path, fmt, t, p, q, tab.line_no, tab.report, name=name, frame=frame,
                           on_bad_lines=on_bad_lines, meta={"columns": {r: header[roles[r]] for r in ROLES}},
                           expect="t x y z qx qy qz qw columns")


def _guess_unit(lines, first, sep, col):
    """ns when the first data line's time is above 1e14 (Unix ns), else seconds."""
    for s in lines[first + 1:first + 50]:
        toks = split_fields(s, sep)
        if len(toks) > col:
            try:
                return "ns" if abs(parse_number(toks[col])) > 1e14 else "s"
            except ValueError:
                continue
    return "s"
