"""The ``xrlab`` command line: one sub-command per module in this package.

Each sub-command module defines ``register(subparsers)``, which adds its parser and sets
``func`` (a callable taking the parsed ``args`` and returning an exit code). Bad input raises
an :class:`~xrlab.errors.XrlabError`; this dispatcher prints its message and exits with 2.
"""

from __future__ import annotations

import argparse
import importlib
import importlib.util
import sys

from ..errors import XrlabError

#: sub-command modules, in help order (a module not yet present is simply not offered)
SUBCOMMAND_MODULES = [
    "metrics_cmd",      # xrlab ape, xrlab rpe
    "drift_cmd",        # xrlab drift
    "calibrate_cmd",    # xrlab calibrate
    "sync_cmd",         # xrlab sync-server
    "simulate_cmd",     # xrlab simulate
    "study_cmd",        # xrlab study
    "reproduce_cmd",    # xrlab reproduce
    "traj_cmd",         # xrlab traj
    "res_cmd",          # xrlab res
]


def build_parser():
    parser = argparse.ArgumentParser(prog="xrlab", description=__doc__.splitlines()[0])
    from .. import __version__

    parser.add_argument("--version", action="version", version=f"xrlab {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in SUBCOMMAND_MODULES:
        if importlib.util.find_spec(f"{__name__}.{name}") is None:
            continue
        importlib.import_module(f"{__name__}.{name}").register(sub)
    return parser


def main(argv=None):
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    try:
        return int(args.func(args) or 0)
    except XrlabError as exc:
        print(f"xrlab {args.command}: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
