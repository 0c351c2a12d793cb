"""TUM trajectories, the Vicon logger's files (the same bytes) and KITTI pose files.

Writers
-------
:func:`write_tum` and :func:`write_vicon_csv` write ``t x y z qx qy qz qw`` with a single space,
no header, Python ``repr`` floats (the ViconLogger's own formatting). :func:`write_kitti` writes
the 12 numbers of the 3x4 ``[R | t]`` per line.
"""

from __future__ import annotations

import numpy as np

from ._write import check_frame, fmt_repr, write_lines

__all__ = ["write_tum", "write_vicon_csv", "write_kitti"]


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
