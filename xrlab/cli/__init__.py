"""The ``xrlab`` command line: one sub-command per module in this package.

Each sub-command module defines an ``add_<command>_parser(subparsers)`` (listed in
:data:`SUBCOMMAND_MODULES`), which adds its parser and sets ``func`` (its ``run_<command>``, a
callable taking the parsed ``args`` and returning an exit code). Options are
validated by their argparse ``type=`` (:mod:`xrlab.cli._args`): a bad value is reported by argparse
(``xrlab CMD: error: argument --opt: ...``, exit 2). Bad input found later raises an
:class:`~xrlab.errors.XrlabError`; this dispatcher prints its message and exits with 2. As a last
resort an ``OSError`` (a file that vanished or cannot be written) or a ``UnicodeDecodeError`` is
reported the same way, naming the path, never as a traceback.
"""

from __future__ import annotations

import argparse
import importlib
import importlib.util
import sys

from xrlab import __version__
from xrlab.errors import XrlabError

#: sub-command modules and the function of each that adds its parser(s), in help order (a module
#: not yet present is simply not offered)
SUBCOMMAND_MODULES = [
    ("metrics_cmd", "add_metrics_parsers"),      # xrlab ape, xrlab rpe
    ("drift_cmd", "add_drift_parser"),           # xrlab drift
    ("calibrate_cmd", "add_calibrate_parser"),   # xrlab calibrate
    ("sync_cmd", "add_sync_parsers"),            # xrlab sync-server, xrlab sync-client
    ("simulate_cmd", "add_simulate_parser"),     # xrlab simulate
    ("study_cmd", "add_study_parser"),           # xrlab study
    ("reproduce_cmd", "add_reproduce_parser"),   # xrlab reproduce
    ("traj_cmd", "add_traj_parser"),             # xrlab traj
    ("res_cmd", "add_res_parser"),               # xrlab res
]


def build_parser():
    parser = argparse.ArgumentParser(prog="xrlab", description=__doc__.splitlines()[0])
    parser.add_argument("--version", action="version", version=f"xrlab {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name, add_parser in SUBCOMMAND_MODULES:
        if importlib.util.find_spec(f"{__name__}.{name}") is None:
            continue
        getattr(importlib.import_module(f"{__name__}.{name}"), add_parser)(sub)
    return parser


def main(argv=None):
    """Run one command line (``argv`` without the program name; default ``sys.argv[1:]``) and return
    its exit status: 0 success, 1 a command's own failure (e.g. a notebook failed), 2 bad input
    (a bad option too: argparse's message, then 2; ``--help`` and ``--version`` return 0)."""
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:
        return exc.code if isinstance(exc.code, int) else (0 if exc.code is None else 2)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    try:
        return int(args.func(args) or 0)
    except XrlabError as exc:
        return _fail(args, exc)
    except UnicodeDecodeError as exc:
        return _fail(args, f"a file is not UTF-8 text ({exc.reason} at byte {exc.start}); "
                           "give a text file in one of the supported formats")
    except OSError as exc:
        where = " -> ".join(str(f) for f in (exc.filename, exc.filename2) if f is not None)
        return _fail(args, f"{where + ': ' if where else ''}{exc.strerror or exc}")


def _fail(args, message):
    print(f"xrlab {args.command}: error: {message}", file=sys.stderr)
    return 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
