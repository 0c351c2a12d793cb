"""The plain facts of one trajectory: size, duration, path length, mean rate, time span, gaps.

What ``xrlab traj`` prints (``--json``: one object per file). Seconds and metres, as the
:class:`~xrlab.core.trajectory.Trajectory` holds them.
"""

from __future__ import annotations

import numpy as np

__all__ = ["trajectory_facts"]


def trajectory_facts(traj, *, gap_factor=3.0):
    """The facts of ``traj`` as a JSON-ready dict.

    Parameters
    ----------
    traj : Trajectory
        Seconds, metres.
    gap_factor : float
        A step ``t[i+1] - t[i]`` longer than ``gap_factor * median(step)`` is a gap (needs at
        least 3 poses).

    Returns
    -------
    dict
        ``name``; ``n`` poses; ``duration_s``; ``path_length_m``; ``rate_hz`` ``(n - 1) /
        duration`` (None for a zero duration); ``t_start``, ``t_end`` (s, None when empty);
        ``gaps``: ``[t_before, t_after]`` (s) of each gap, in time order.
    """
    t = traj.timestamps
    n = len(t)
    dur = traj.duration
    gaps = []
    if n > 2:
        dt = np.diff(t)
        k = np.flatnonzero(dt > gap_factor * np.median(dt))
        gaps = [[float(t[i]), float(t[i + 1])] for i in k]
    return {"name": traj.name, "n": n, "duration_s": dur, "path_length_m": traj.path_length(),
            "rate_hz": (n - 1) / dur if dur > 0 else None,
            "t_start": float(t[0]) if n else None, "t_end": float(t[-1]) if n else None, "gaps": gaps}
