"""xrlab: measure how well XR headsets track their own position.

The short list of names a notebook needs; everything else lives in the submodules
(``xrlab.io``, ``xrlab.sync``, ``xrlab.core.calib``, ``xrlab.core.align``, ``xrlab.core.metrics``,
``xrlab.analysis.features``, ``xrlab.analysis.stats``, ``xrlab.analysis.study``, ``xrlab.plots``, ``xrlab.sim``).

>>> import xrlab                                                     # doctest: +SKIP
>>> ref = xrlab.read("gt/MetaQuest3_2025-01-01_10-00-00.csv")        # doctest: +SKIP
>>> est = xrlab.read("xr/MetaQuest3_2025-01-01_10-00-00.csv").in_frame("arkit")  # doctest: +SKIP
>>> ref_m, est_m = xrlab.associate(ref, est, max_diff=0.05)          # doctest: +SKIP
>>> est_a, fit = xrlab.align(ref_m, est_m, method="se3")             # doctest: +SKIP  (fit.matrix: 4x4)
>>> xrlab.ape(ref_m, est_a).stats["rmse"]                            # doctest: +SKIP
"""

from xrlab.core.align import align  # noqa: F401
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
from xrlab.io import read, read_with_report  # noqa: F401
from xrlab.core.metrics import ape, rpe  # noqa: F401
from xrlab.core.associate import associate  # noqa: F401
from xrlab.core.trajectory import Trajectory  # noqa: F401

__version__ = "0.1.0"

__all__ = [
    "Trajectory", "read", "read_with_report", "associate", "align", "ape", "rpe",
    "XrlabError", "ArgumentError", "FormatError", "AlignmentError", "AssociationError", "FrameError",
    "CalibrationError", "SyncError",
]
