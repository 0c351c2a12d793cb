"""The exceptions xrlab raises.

Every error a user can cause derives from :class:`XrlabError`, so a notebook or a CLI can catch
one type; it is a ``ValueError`` (bad input, not a bug), so code written against plain Python
conventions catches it too. :class:`FormatError` names the file and the line (1-based) and says
what to do; :class:`ArgumentError` names the function argument (or CLI option) that is wrong.
The one warning class, :class:`CacheWarning`, is a ``UserWarning``: a cache that cannot be
written costs time, never a result.
"""

from __future__ import annotations

__all__ = [
    "XrlabError",
    "ArgumentError",
    "FormatError",
    "AlignmentError",
    "AssociationError",
    "FrameError",
    "CalibrationError",
    "SyncError",
    "PacketError",
    "MetricError",
    "MeasureError",
    "StatsError",
    "FeatureError",
    "CacheWarning",
]


class XrlabError(ValueError):
    """Base class of every error xrlab raises on bad input or an impossible request."""


class ArgumentError(XrlabError, ValueError):
    """A bad argument to a public function: wrong type, NaN/inf, out of range, wrong shape.

    Parameters
    ----------
    argument : str
        The argument's name (``"max_diff"``) or the CLI option (``"--max-diff"``).
    message : str
        What is wrong with it and what is accepted; the full message is ``"<argument>: <message>"``.
    """

    def __init__(self, argument, message):
        self.argument = str(argument)
        self.message = message
        super().__init__(f"{self.argument}: {message}")

    def __reduce__(self):
        return (type(self), (self.argument, self.message), self.__dict__)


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


class PacketError(XrlabError, ValueError):
    """A datagram that is not a valid sync packet (:mod:`xrlab.netsync.protocol`).

    Parameters
    ----------
    reason : str
        The server counter it is filed under (``"bad_size"``, ``"bad_magic"``, ``"bad_version"``,
        ``"bad_kind"``, ``"bad_value"``).
    message : str
        What is wrong with the datagram.
    """

    def __init__(self, reason, message):
        self.reason = reason
        super().__init__(message)

    def __reduce__(self):
        return (type(self), (self.reason, str(self)), self.__dict__)


class MetricError(XrlabError, ValueError):
    """A metric that cannot be computed from the given input (lengths, delta, no pairs...)."""


class MeasureError(XrlabError, ValueError):
    """An XR measure that cannot be computed from the given input."""


class StatsError(XrlabError, ValueError):
    """Input a statistic cannot use (mismatched lengths, NaN with ``nan_policy='raise'``...)."""


class FeatureError(XrlabError, ValueError):
    """Input that the feature extractors cannot use (wrong image type, mismatched lengths...)."""


class CacheWarning(UserWarning):
    """A cache entry could not be written (the result was computed and is returned uncached)."""
