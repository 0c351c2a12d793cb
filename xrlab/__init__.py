"""xrlab: measure how well XR headsets track their own position.

The short list of names a notebook needs; everything else lives in the layers below
(see the README's Layout): ``xrlab.core`` (numpy/scipy: trajectory, rotations, frames, associate,
align, offset, metrics, drift, xr_measures, calib), ``xrlab.io`` (readers and writers),
``xrlab.analysis`` (study, casestudy, stats, features, paper, jobs), ``xrlab.plots``,
``xrlab.sim`` (the virtual testbed), ``xrlab.report`` (tables, claims ledger, notebooks),
``xrlab.cli`` and the optional ``xrlab.netsync`` (UDP time sync).

Conventions: metres, seconds, quaternions ``[qx, qy, qz, qw]`` (Hamilton), clock offsets
``t_reference = t_device + offset_s``, arguments ``(ref, est, *, options)``.

>>> import xrlab                                                     # doctest: +SKIP
>>> ref = xrlab.read("gt/MetaQuest3_2025-01-01_10-00-00.csv")        # doctest: +SKIP
>>> est = xrlab.read("xr/MetaQuest3_2025-01-01_10-00-00.csv").in_frame("arkit")  # doctest: +SKIP
>>> ref_m, est_m = xrlab.associate(ref, est, max_diff=0.05)          # doctest: +SKIP
>>> est_a, fit = xrlab.align(ref_m, est_m, method="se3")             # doctest: +SKIP  (fit.matrix: 4x4)
>>> xrlab.ape(ref_m, est_a).stats["rmse"]                            # doctest: +SKIP
"""

from xrlab.core.align import align
from xrlab.core.associate import associate
from xrlab.core.calib import calibrate
from xrlab.core.metrics import ape, rpe
from xrlab.core.offset import estimate_time_offset
from xrlab.core.trajectory import Trajectory
from xrlab.errors import (
    AlignmentError,
    ArgumentError,
    AssociationError,
    CalibrationError,
    FormatError,
    FrameError,
    SyncError,
    XrlabError,
)
from xrlab.io import read, read_with_report

__version__ = "0.1.0"

__all__ = [
    "Trajectory", "read", "read_with_report", "associate", "estimate_time_offset", "align", "calibrate",
    "ape", "rpe",
    "XrlabError", "ArgumentError", "FormatError", "AlignmentError", "AssociationError", "FrameError",
    "CalibrationError", "SyncError",
]
