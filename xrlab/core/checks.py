"""Argument checks for the public API: one place that turns a bad argument into an
:class:`~xrlab.errors.ArgumentError` naming it, instead of a ``TypeError``/``IndexError`` from numpy
deep inside. Each check returns the value, converted (``float``, ``int``), so a function starts with
``max_diff = checks.number(max_diff, "max_diff", low=0)``. ``error=`` raises a module's own
subclass instead (e.g. ``MetricError``), with the message ``"<name>: <what is wrong>"``. The CLI's
argparse types (:mod:`xrlab.cli._args`) parse text and then call these.
"""

from __future__ import annotations

import math
import numbers
import os

from xrlab.errors import ArgumentError

__all__ = ["trajectory", "number", "integer", "choice", "path"]


def _fail(error, name, message):
    raise (ArgumentError(name, message) if error is ArgumentError else error(f"{name}: {message}"))


def _shown(value):
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


#: what :func:`trajectory` requires of a trajectory (the attributes of
#: :class:`xrlab.core.trajectory.Trajectory` the core reads); tested by attribute so that this
#: module, the lowest of the core, does not import the trajectory module
_TRAJECTORY_ATTRIBUTES = ("timestamps", "positions", "orientations", "frame", "name", "meta", "interpolate")


def trajectory(value, name, *, error=ArgumentError):
    """``value`` if it is an :class:`xrlab.core.trajectory.Trajectory` (has its attributes
    ``timestamps``, ``positions``, ``orientations``, ``frame``, ``name``, ``meta`` and
    ``interpolate``; a class is refused)."""
    if isinstance(value, type) or not all(hasattr(value, a) for a in _TRAJECTORY_ATTRIBUTES):
        _fail(error, name, f"must be an xrlab Trajectory (xrlab.read(path) gives one), got "
                                  f"{type(value).__name__}")
    return value


def _range_text(low, high, low_open, high_open):
    parts = []
    if low is not None:
        parts.append(f"{'>' if low_open else '>='} {low:g}")
    if high is not None:
        parts.append(f"{'<' if high_open else '<='} {high:g}")
    return " and ".join(parts)


def number(value, name, *, low=None, high=None, low_open=False, high_open=False, finite=True, none=False,
           error=ArgumentError):
    """``value`` as a float: a real number (not a bool or a string), finite unless ``finite=False``
    (NaN is always refused), within ``[low, high]`` (``low_open``/``high_open``: exclusive).
    ``none=True`` lets None through."""
    if value is None and none:
        return None
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        _fail(error, name, f"must be a number{' or None' if none else ''}, got {_shown(value)} "
                                  f"({type(value).__name__})")
    v = float(value)
    if math.isnan(v) or (finite and math.isinf(v)):
        _fail(error, name, f"must be a finite number, got {v}")
    if ((low is not None and (v < low or (low_open and v == low)))
            or (high is not None and (v > high or (high_open and v == high)))):
        _fail(error, name, f"must be {_range_text(low, high, low_open, high_open)}, got {v:g}")
    return v


def integer(value, name, *, low=None, high=None, none=False, error=ArgumentError):
    """``value`` as an int: an integer (a float with an integral value is accepted), within
    ``[low, high]``; ``none=True`` lets None through."""
    if value is None and none:
        return None
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        _fail(error, name, f"must be an integer{' or None' if none else ''}, got {_shown(value)} "
                                  f"({type(value).__name__})")
    if isinstance(value, numbers.Integral):
        v = int(value)
    else:
        f = float(value)
        if not (math.isfinite(f) and f == int(f)):
            _fail(error, name, f"must be an integer, got {f}")
        v = int(f)
    if (low is not None and v < low) or (high is not None and v > high):
        _fail(error, name, f"must be {_range_text(low, high, False, False)}, got {v}")
    return v


def choice(value, name, choices, *, error=ArgumentError):
    """``value`` if it is one of ``choices``."""
    try:
        ok = value in choices
    except TypeError:  # unhashable against a set/dict
        ok = False
    if not ok:
        _fail(error, name, f"must be one of {', '.join(map(str, choices))}; got {_shown(value)}")
    return value


def path(value, name, *, error=ArgumentError):
    """``value`` if it is a path (str or os.PathLike), not None or a number."""
    if isinstance(value, bytes) or not isinstance(value, (str, os.PathLike)):
        _fail(error, name, f"must be a path (str or pathlib.Path), got {_shown(value)} ({type(value).__name__})")
    if not os.fspath(value):
        _fail(error, name, "must be a path, got an empty string")
    return value
