"""TUM trajectories, the Vicon logger's files (the same bytes) and KITTI pose files.

Readers
-------
:func:`read_tum` reads everything evo's TUM reader reads, and more (all counted in the report):
fields separated by any run of spaces or tabs (or commas: sniffed), a header line with or
without ``#``, ``#`` comments anywhere, blank lines, a BOM, CRLF line ends, and the shared
policies of :mod:`xrlab.io._text` / :mod:`xrlab.io._common` (NaN rows dropped, unsorted rows
sorted, duplicate stamps keep the first, truncated last line dropped; ``time_order="file"``
keeps the rows as evo does). Quaternions are
``qx qy qz qw`` in the file and in the Trajectory (no reordering).

Writers
-------
:func:`write_tum` and :func:`write_vicon_csv` write ``t x y z qx qy qz qw`` with a single space,
no header, Python ``repr`` floats (the ViconLogger's own formatting). :func:`write_kitti` writes
the 12 numbers of the 3x4 ``[R | t]`` per line.
"""

from __future__ import annotations

import numpy as np

from xrlab.errors import FormatError
from xrlab.core.rotations import quat_from_matrix
from xrlab.io._common import make_trajectory
from xrlab.io._text import parse_table
from xrlab.io._write import check_frame, fmt_repr, write_lines

__all__ = ["read_tum", "read_vicon_csv", "read_kitti", "write_tum", "write_vicon_csv", "write_kitti"]

TUM_EXPECT = "t x y z qx qy qz qw"


def read_tum(path, *, name=None, frame="unknown", sep="auto", on_bad_lines="raise", time_order="sort", _fmt="tum"):
    """Read a TUM trajectory file: ``t x y z qx qy qz qw`` per line.

    Parameters
    ----------
    path : str or os.PathLike
        The file.
    name : str, optional
        Trajectory name (default: the file stem).
    frame : str
        Frame convention of the data (TUM files do not say; default ``"unknown"``).
    sep : "auto", None or str
        Field separator; "auto" sniffs (whitespace unless most lines hold commas), None = any
        whitespace.
    on_bad_lines : {"raise", "skip"}
        Malformed lines inside the data: raise :class:`~xrlab.errors.FormatError` naming the
        line (default), or drop and count them; also a junk trailer longer than a few lines
        (:func:`xrlab.io._text.max_trailer_lines`).
    time_order : {"sort", "file", "raise"}
        Unsorted rows and repeated stamps: stably sort and drop repeats (default), keep every
        row in file order as evo does, or refuse (:mod:`xrlab.io._common`).

    Returns
    -------
    (Trajectory, LoadReport)
        Seconds, metres, xyzw; ``meta["load_report"]`` is the report.
    """
    tab = parse_table(path, _fmt, ncols=8, sep=sep, on_bad_lines=on_bad_lines, expect=TUM_EXPECT)
    v = tab.values
    return make_trajectory(tab.lines.path, _fmt, v[:, 0], v[:, 1:4], v[:, 4:8], tab.line_no, tab.report,
                           name=name, frame=frame, on_bad_lines=on_bad_lines, expect=TUM_EXPECT,
                           time_order=time_order)


def read_vicon_csv(path, *, name=None, frame="vicon", on_bad_lines="raise", time_order="sort"):
    """Read a Vicon-logger file (``gt/<Device>_<timestamp>.csv``): TUM bytes, frame ``"vicon"``.

    ``t`` is the mocap host's ROS time (epoch s); the pose is the rigid body in the Vicon world
    (right-handed, z up), xyzw. Same tolerance as :func:`read_tum`.
    """
    return read_tum(path, name=name, frame=frame, on_bad_lines=on_bad_lines, time_order=time_order, _fmt="vicon")


def read_kitti(path, *, name=None, frame="unknown", on_bad_lines="raise", rate=None):
    """Read a KITTI pose file: 12 numbers per line, the rows of ``[R | t]`` (3x4).

    KITTI files carry no time: ``t`` is the frame index (0, 1, ... counting every data line,
    refused ones included, so indices stay aligned with the sequence), or index / ``rate`` s
    if ``rate`` (Hz) is given. ``meta["time_is_index"]`` is True when no rate was given;
    ``meta["n_frames"]`` is the number of frames in the file (its data lines, refused ones
    included), so :func:`xrlab.core.associate.associate_by_index` pairs frames, not positions.
    A matrix whose rotation part is not orthonormal (``|R^T R - I| > 1e-2``) is a bad line
    (``refused["bad_rotation"]`` under ``on_bad_lines="skip"``).

    Returns
    -------
    (Trajectory, LoadReport)
    """
    fmt = "kitti"
    tab = parse_table(path, fmt, ncols=12, sep=None, header="auto", on_bad_lines=on_bad_lines,
                      expect="r11 r12 r13 tx r21 r22 r23 ty r31 r32 r33 tz")
    rep = tab.report
    M = tab.values.reshape(-1, 3, 4)
    R = M[:, :, :3]
    err = np.abs(np.einsum("nji,njk->nik", R, R) - np.eye(3)).max(axis=(1, 2)) if len(R) else np.zeros(0)
    det = np.linalg.det(R) if len(R) else np.zeros(0)
    bad = ~((err <= 1e-2) & (det > 0))
    if bad.any():
        k = int(np.argmax(bad))
        if on_bad_lines == "raise":
            raise FormatError(tab.lines.path, int(tab.line_no[k]),
                              f"the 3x3 part is not a rotation (|R^T R - I| = {err[k]:.3g}, det = {det[k]:.3g}; "
                              f"{int(bad.sum())} such lines); pass on_bad_lines='skip' to drop and count them")
        rep.refuse("bad_rotation", tab.line_no[bad])
    keep = ~bad
    line_no = tab.line_no[keep]
    frame_index = np.searchsorted(tab.data_line_no, line_no).astype(np.float64)
    t = frame_index / rate if rate else frame_index
    q = quat_from_matrix(R[keep])
    # frames in the file: every data line, refused ones included, but not a junk trailer
    meta = {"time_is_index": rate is None, "n_frames": len(tab.data_line_no) - rep.refused.get("junk_after_data", 0)}
    return make_trajectory(tab.lines.path, fmt, t, M[keep, :, 3], q, line_no, rep, name=name, frame=frame,
                           on_bad_lines=on_bad_lines, meta=meta, expect="12 numbers per line")


def write_tum(path, traj):
    """Write a trajectory as a TUM file: ``t x y z qx qy qz qw``, one space, no header.

    Parameters
    ----------
    path : str or os.PathLike
        Output file; parent folders are created.
    traj : Trajectory
        Seconds, metres, xyzw quaternions. Any frame (TUM files do not record it).

    Returns
    -------
    pathlib.Path
        The file written. Floats are Python ``repr`` (shortest text that reads back exactly).
    """
    a = np.column_stack([traj.timestamps, traj.positions, traj.orientations])
    return write_lines(path, (" ".join(r) for r in fmt_repr(a)))


def write_vicon_csv(path, traj):
    """Write a Vicon-logger file (``gt/<Device>_<timestamp>.csv``): the same bytes as TUM.

    ``t`` is the mocap host's ROS time (epoch seconds), the pose is the rigid body in the Vicon
    world (right-handed, z up). A trajectory whose frame is neither ``"vicon"`` nor
    ``"unknown"`` is refused with :class:`~xrlab.errors.FrameError`.
    """
    check_frame(traj, ("vicon",), "write_vicon_csv", "vicon")
    return write_tum(path, traj)


def write_kitti(path, traj):
    """Write a KITTI pose file: per pose the first three rows of ``T`` (12 numbers, one space).

    Timestamps are not stored (KITTI files have none); readers use the frame index.
    """
    T = traj.poses()[:, :3, :].reshape(len(traj), 12)
    return write_lines(path, (" ".join(r) for r in fmt_repr(T)))
