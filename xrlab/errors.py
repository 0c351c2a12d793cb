"""The exceptions xrlab raises.

Every error a user can cause derives from :class:`XrlabError`, so a notebook or a CLI can catch
one type. :class:`FormatError` names the file and the line (1-based) and says what to do.
"""

from __future__ import annotations

__all__ = [
    "XrlabError",
    "FormatError",
    "AlignmentError",
    "AssociationError",
    "FrameError",
    "CalibrationError",
    "SyncError",
]


class XrlabError(Exception):
    """Base class of every error xrlab raises on bad input or an impossible request."""


class FormatError(XrlabError, ValueError):
    """A file could not be read as the format it was given or detected as.

    Parameters
    ----------
    path : str or os.PathLike
        The file.
    line : int or None
        1-based line number of the offending line, or None when the problem is not on one line
        (an empty file, a missing column).
    message : str
        What is wrong and, where possible, the fix.
    """

    def __init__(self, path, line, message):
        self.path = str(path)
        self.line = line
        self.message = message
        where = f"{self.path}:{line}" if line is not None else self.path
        super().__init__(f"{where}: {message}")

    def __reduce__(self):
        # picklable, so an error raised in a process-pool worker reaches the caller intact
        return (type(self), (self.path, self.line, self.message), self.__dict__)


class AlignmentError(XrlabError, ValueError):
    """An alignment is impossible or ill-posed (static, collinear, mirrored input...)."""


class AssociationError(XrlabError, ValueError):
    """No (or too few) timestamp matches between two trajectories."""


class FrameError(XrlabError, ValueError):
    """An unknown frame convention, or two trajectories in incompatible conventions."""


class CalibrationError(XrlabError, ValueError):
    """An extrinsic calibration that the data cannot determine (e.g. too little rotation)."""


class SyncError(XrlabError, ValueError):
    """A clock-offset estimate the data or the protocol exchange cannot support."""
