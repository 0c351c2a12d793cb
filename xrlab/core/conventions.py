"""Clock offset, pose latency and the sync residual: xrlab's conventions, written once.

The definitions are the strings below (data, so that files can carry them: the simulator writes
:data:`CLOCK` into every ``truth.json`` as its ``conventions``). Every other docstring, file and
table that speaks of a clock offset uses them and points here instead of restating them:
:mod:`xrlab.core.offset` (the data-driven estimate), :mod:`xrlab.sim.clocks` (the simulated
clocks and the UDP sync), :mod:`xrlab.analysis.study` (the offsets each way of scoring applies),
:mod:`xrlab.analysis.truth` (the estimates against the simulator's truth). Times are seconds.
"""

from __future__ import annotations

__all__ = ["TIME_OFFSET", "LATENCY", "SYNC_RESIDUAL", "TRUE_OFFSET", "CLOCK"]

#: the sign of every clock offset in xrlab
TIME_OFFSET = (
    "t_reference = t_device + offset_s: a device timestamp plus the offset is the reference "
    "(motion-capture) clock's time of the same pose, so Trajectory.shifted(offset_s) puts a device log "
    "on the reference clock; a positive offset means the device stamps a pose with a smaller number "
    "than the reference clock reads for it"
)
#: how a pose latency enters the offset
LATENCY = (
    "a device whose logged pose is latency_s old (the pose it stamps t is the true pose of t - latency_s; "
    "negative for a device that predicts ahead) carries stamps latency_s too large for its poses: its "
    "data-driven offset is shifted by -latency_s. The motion alone cannot tell a latency from a clock error, "
    "so the latency is part of the offset by definition (the offset is what makes the poses agree)"
)
#: what the UDP time sync leaves on a device
SYNC_RESIDUAL = (
    "r = t_file - t_capture: the timestamp a device writes minus the reference clock's time of the "
    "capture, what the UDP time sync left (the authors' protocol does not compensate the one-way delay, "
    "so a few ms; r drifts at the device clock's rate error, clock_drift in s/s)"
)
#: the offset a data-driven estimator should find, as the simulator's truth.json gives it
TRUE_OFFSET = (
    "time_offset_s = -(mean of r over the recording + latency_s), so t_mocap = t_file + time_offset_s: "
    "the offset a data-driven estimator should find, per recording and device in truth.json "
    "(ORB3: realsense.orb_time_offset_s, the error its end alignment of the stamps left)"
)
#: the four, as truth.json's ``conventions`` holds them
CLOCK = {"time_offset": TIME_OFFSET, "latency": LATENCY, "sync_residual": SYNC_RESIDUAL, "true_offset": TRUE_OFFSET}
