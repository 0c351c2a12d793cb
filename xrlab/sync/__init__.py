"""Clocks: timestamp association, data-driven clock offsets, and the UDP time-sync protocol.

Convention everywhere: ``t_reference = t_device + offset_s``.
"""

from .associate import associate, associate_by_index, associate_with_report, matching_indices  # noqa: F401
from .offset import TimeOffset, estimate_time_offset  # noqa: F401

__all__ = ["associate", "associate_by_index", "associate_with_report", "matching_indices",
           "TimeOffset", "estimate_time_offset"]
