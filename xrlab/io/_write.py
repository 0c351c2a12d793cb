"""Small helpers shared by the writers: opening files and formatting floats like the loggers do."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from xrlab.errors import FrameError, XrlabError

__all__ = []


def open_for_write(path):
    """Create the parent folders and return the :class:`~pathlib.Path`."""
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    return p


def write_lines(path, lines, header=None):
    """Write ``header`` (if any) and ``lines`` with ``\\n`` line ends, final newline included."""
    p = open_for_write(path)
    with open(p, "w", encoding="utf-8", newline="\n") as f:
        if header is not None:
            f.write(header + "\n")
        for line in lines:
            f.write(line)
            f.write("\n")
    return p


def fmt_repr(a):
    """Rows of a 2-D float array as Python ``repr`` strings (shortest round-trip), one list per row."""
    return [list(map(repr, row)) for row in np.asarray(a, dtype=np.float64).tolist()]


def fmt_float32(a):
    """Shortest round-trip text of the float32 value (like Swift's ``Float.description``)."""
    a32 = np.asarray(a, dtype=np.float32)
    return [[str(v) for v in row] for row in a32]


def fmt_g(a, digits):
    """C# ``ToString()`` of Mono/Unity: ``G7`` for float, ``G15`` for double (``1.854077E-05``)."""
    spec = f".{digits}G"
    return [[format(v, spec) for v in row] for row in np.asarray(a, dtype=np.float64).tolist()]


def check_frame(traj, allowed, writer, fix_frame):
    """Refuse a trajectory whose frame convention does not match what the file format holds."""
    if traj.frame not in allowed and traj.frame != "unknown":
        raise FrameError(
            f"{writer}: trajectory {traj.name!r} is in frame {traj.frame!r}, the format holds "
            f"{' or '.join(allowed)} data; the writer writes numbers and does not convert: pass "
            f"traj.in_frame({fix_frame!r})"
        )


def check_finite(a, what, writer):
    a = np.asarray(a, dtype=np.float64)
    if a.size and not np.isfinite(a).all():
        raise XrlabError(f"{writer}: {what} has non-finite values; drop them before writing")
    return a
