"""Validating argparse ``type=`` callables shared by the sub-commands.

argparse reports a bad value as ``xrlab CMD: error: argument --opt: <message>`` and exits with 2,
before any work is done. Every option of every sub-command takes one of these (or ``choices=``).
Numbers are parsed with a plain decimal grammar (Python's ``float()`` also takes ``0_5``, ``inf``,
``nan`` and ``infinity``; these refuse all of them), then checked by :mod:`xrlab.core.checks`.

Files are checked where the path is given: a path that does not exist, a folder where a file is
needed (or the reverse), or one this process may not read gives one message naming it. What is
*in* a file (empty, truncated, not UTF-8, wrong schema) is the reader's to report.
"""

from __future__ import annotations

import argparse
import math
import os
import tempfile

from xrlab.core import checks
from xrlab.core.drift import KITTI_LENGTHS_M, ROOM_LENGTHS_M
from xrlab.errors import ArgumentError
from xrlab.io._text import INT_RE, NUMBER_RE

__all__ = [
    "finite_float", "nonneg_float", "positive_float", "positive_int", "nonneg_int", "port",
    "host_port", "comma_choices", "existing_path", "existing_file", "existing_dir", "output_dir", "dir_or_new",
    "segment_lengths", "recall_threshold",
]

# the files' number grammar (strtod decimals in ASCII digits: no underscores, no inf/nan words,
# no hex, no other scripts' digits, which Python's float() and \d would accept)
_NUMBER = NUMBER_RE
_INT = INT_RE


def _decimal(text, *, integer=False):
    """``text`` as a float (or int); argparse.ArgumentTypeError when it is not a decimal number."""
    s = str(text).strip()
    if not (_INT if integer else _NUMBER).fullmatch(s):
        what = "an integer" if integer else "a finite decimal number (e.g. 0.5, 1e-3)"
        raise argparse.ArgumentTypeError(f"must be {what}, got {text!r}")
    return int(s) if integer else float(s)


def _checked(fn, text, **kw):
    try:
        return fn(text, "value", **kw)
    except ArgumentError as exc:
        raise argparse.ArgumentTypeError(f"{exc.message} (got {text!r})" if "got" not in exc.message
                                         else exc.message) from None


def _typed(name, parse, **kw):
    def f(text):
        return _checked(checks.integer if parse == "int" else checks.number,
                        _decimal(text, integer=parse == "int"), **kw)

    f.__name__ = name  # argparse names the type in some messages
    return f


finite_float = _typed("finite_float", "float")
nonneg_float = _typed("nonneg_float", "float", low=0.0)
positive_float = _typed("positive_float", "float", low=0.0, low_open=True)
positive_int = _typed("positive_int", "int", low=1)
nonneg_int = _typed("nonneg_int", "int", low=0)
port = _typed("port", "int", low=0, high=65535)


def host_port(text):
    """``HOST:PORT`` (HOST may be empty: 127.0.0.1) -> ``(host, port)`` with a port in 0..65535."""
    host, sep, p = str(text).rpartition(":")
    if not sep:
        raise argparse.ArgumentTypeError(f"expected HOST:PORT (e.g. 127.0.0.1:5005), got {text!r}")
    try:
        return host or "127.0.0.1", port(p)
    except argparse.ArgumentTypeError as exc:
        raise argparse.ArgumentTypeError(f"port {exc}") from None


def segment_lengths(text):
    """``--lengths``: ``(lengths, labels)``, positive finite metres, no repeats; ``room``
    (:data:`~xrlab.core.drift.ROOM_LENGTHS_M`) or ``kitti`` (:data:`~xrlab.core.drift.KITTI_LENGTHS_M`)
    or ``L1,L2,...``. The labels are the user's own spelling (the JSON keys)."""
    word = str(text).strip().lower()
    if word in ("room", "kitti"):
        vals = ROOM_LENGTHS_M if word == "room" else KITTI_LENGTHS_M
        return vals, [f"{v:g}" for v in vals]
    labels = [s.strip() for s in str(text).split(",")]
    vals = []
    for s in labels:
        try:
            v = _decimal(s)  # the CLI's number grammar: no 0_5, no other scripts' digits
        except argparse.ArgumentTypeError:
            raise argparse.ArgumentTypeError(f"{text!r}: {s!r} is not a number (metres, e.g. --lengths 0.5,1,2)") from None
        if not (math.isfinite(v) and v > 0):
            raise argparse.ArgumentTypeError(f"{text!r}: {s!r} must be a positive, finite length in metres")
        vals.append(v)
    if len(set(vals)) != len(vals):
        raise argparse.ArgumentTypeError(f"{text!r}: a length is given twice")
    return tuple(vals), labels


def recall_threshold(text):
    """``--recall T,R``: ``(translation m, rotation deg)``, both positive and finite, the rotation at
    most 180 deg (e.g. ``0.05,5``: 5 cm and 5 degrees, LaMAR's kind of threshold)."""
    parts = [s.strip() for s in str(text).split(",")]
    if len(parts) != 2:
        raise argparse.ArgumentTypeError(f"{text!r}: give TRANSLATION_M,ROTATION_DEG, e.g. 0.05,5")
    try:
        t_m, r_deg = (_decimal(s) for s in parts)
    except argparse.ArgumentTypeError:
        raise argparse.ArgumentTypeError(f"{text!r}: both parts must be decimal numbers (metres, degrees), "
                                         "e.g. 0.05,5") from None
    if not (math.isfinite(t_m) and t_m > 0):
        raise argparse.ArgumentTypeError(f"{text!r}: the translation threshold must be > 0 metres")
    if not (math.isfinite(r_deg) and 0 < r_deg <= 180):
        raise argparse.ArgumentTypeError(f"{text!r}: the rotation threshold must be in (0, 180] degrees")
    return t_m, r_deg


def comma_choices(choices):
    """A type for ``a,b,...`` where each item is one of ``choices``; returns the list (no empty)."""
    def f(text):
        items = [w.strip() for w in str(text).split(",") if w.strip()]
        bad = [w for w in items if w not in choices]
        if bad or not items:
            raise argparse.ArgumentTypeError(
                f"{'unknown ' + ', '.join(map(repr, bad)) if bad else 'empty'}; give a comma-separated list "
                f"of {', '.join(choices)}")
        return items

    f.__name__ = "comma_choices"
    return f


def _readable_problem(p):
    """Why ``p`` (an existing path) cannot be read by this process, or None."""
    try:
        if os.path.isdir(p):
            os.listdir(p)
        else:
            with open(p, "rb") as fh:
                fh.read(1)
    except PermissionError:
        return f"{p}: permission denied (this process may not read it)"
    except OSError as exc:
        return f"{p}: cannot read: {exc.strerror or exc}"
    return None


def existing_path(text):
    """A file or a folder (a ROS 2 bag is a folder) that exists and can be read."""
    p = str(text)
    if not p:
        raise argparse.ArgumentTypeError("empty path")
    if not os.path.exists(p):
        raise argparse.ArgumentTypeError(f"{p}: not found (no such file or folder)")
    why = _readable_problem(p)
    if why:
        raise argparse.ArgumentTypeError(why)
    return p


def existing_file(text):
    """A regular file that exists and can be read."""
    p = existing_path(text)
    if os.path.isdir(p):
        raise argparse.ArgumentTypeError(f"{p}: is a folder, expected a file")
    return p


def existing_dir(text):
    """A folder that exists and can be listed."""
    p = existing_path(text)
    if not os.path.isdir(p):
        raise argparse.ArgumentTypeError(f"{p}: is not a folder")
    return p


def output_dir(text):
    """A folder to write into: an existing writable folder, or a new one whose nearest existing
    parent is a writable folder."""
    p = str(text)
    if not p:
        raise argparse.ArgumentTypeError("empty path")
    if os.path.exists(p) and not os.path.isdir(p):
        raise argparse.ArgumentTypeError(f"{p}: exists and is not a folder; give a folder to write into")
    parent = os.path.abspath(p)
    while not os.path.exists(parent):
        parent = os.path.dirname(parent)
    if not os.path.isdir(parent):
        raise argparse.ArgumentTypeError(f"{p}: {parent} is a file, so the folder cannot be created")
    if not os.access(parent, os.W_OK | os.X_OK) or _not_writable(parent):
        raise argparse.ArgumentTypeError(f"{p}: cannot write into {parent} (read-only or permission denied)")
    return p


def dir_or_new(text):
    """An existing folder that can be read (input: never required to be writable), or a new one that
    can be created (e.g. a dataset root that a command generates when it is absent)."""
    return existing_dir(text) if os.path.exists(str(text)) else output_dir(text)


def _not_writable(folder):
    """True when creating a file in ``folder`` fails (os.access says yes to root on a read-only mount)."""
    try:
        with tempfile.TemporaryFile(dir=folder):
            pass
    except OSError:
        return True
    return False
