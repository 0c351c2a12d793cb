"""xrlab: measure how well XR headsets track their own position.

The short list of names a notebook needs; everything else lives in the submodules.
"""

from .errors import (  # noqa: F401
    AlignmentError,
    AssociationError,
    CalibrationError,
    FormatError,
    FrameError,
    SyncError,
    XrlabError,
)
from .trajectory import Trajectory  # noqa: F401

__version__ = "0.1.0"
