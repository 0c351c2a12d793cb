"""``--jobs N|serial`` and ``--scheduler ADDRESS``: where a sub-command runs its jobs.

Both end up as the one ``executor=`` argument of :mod:`xrlab.analysis.jobs`: ``--jobs serial`` is
``"serial"`` (in this process), ``--jobs N`` is ``N`` local worker processes, ``--scheduler`` is a
``dask.distributed`` client's ``get_executor()`` (a cluster); neither is the machine's default
pool (``None``).
"""

from __future__ import annotations

import argparse
import contextlib
import re

from xrlab.analysis.jobs import SERIAL
from xrlab.cli._args import positive_int
from xrlab.errors import XrlabError

__all__ = ["jobs_value", "scheduler_address", "add_executor_options", "open_executor"]

#: a dask.distributed address: [PROTOCOL://]HOST:PORT (tcp://10.0.0.5:8786, tls://..., 10.0.0.5:8786)
_ADDRESS = re.compile(r"(?:[a-z][a-z0-9+.-]*://)?[^\s/:]+:(\d{1,5})")

#: seconds to wait for the scheduler before giving up
CONNECT_TIMEOUT_S = 10


def jobs_value(text):
    """argparse type of ``--jobs``: ``"serial"`` or a positive number of worker processes."""
    if str(text).strip() == SERIAL:
        return SERIAL
    try:
        return positive_int(text)
    except argparse.ArgumentTypeError as exc:
        raise argparse.ArgumentTypeError(f"give a number of worker processes (>= 1) or 'serial' ({exc})") from None


def scheduler_address(text):
    """argparse type of ``--scheduler``: ``[PROTOCOL://]HOST:PORT``, e.g. ``tcp://10.0.0.5:8786``."""
    m = _ADDRESS.fullmatch(str(text).strip())
    if not m or not 0 < int(m.group(1)) <= 65535:
        raise argparse.ArgumentTypeError(f"expected a dask.distributed scheduler address such as "
                                         f"tcp://HOST:8786, got {text!r}")
    return str(text).strip()


def add_executor_options(parser, *, jobs_help, scheduler_help=None):
    """Add ``--jobs`` (and ``--scheduler`` when ``scheduler_help`` is given), mutually exclusive."""
    group = parser.add_mutually_exclusive_group()
    group.add_argument("--jobs", metavar="N|serial", type=jobs_value, default=None, help=jobs_help)
    if scheduler_help is not None:
        group.add_argument("--scheduler", metavar="ADDRESS", type=scheduler_address, default=None,
                           help=scheduler_help + " (needs `pip install distributed`; every worker must see the "
                                                 "dataset at the same path)")


@contextlib.contextmanager
def open_executor(args):
    """The ``executor=`` value the parsed ``--jobs``/``--scheduler`` ask for; a scheduler's client is
    closed on exit. XrlabError (exit 2) when ``distributed`` is missing or the scheduler is unreachable."""
    address = getattr(args, "scheduler", None)
    if address is None:
        yield args.jobs
        return
    try:
        import distributed  # local import: optional dependency, only for --scheduler
    except ImportError:
        raise XrlabError("--scheduler needs the dask.distributed package: pip install distributed "
                         "(or run without --scheduler)") from None
    try:
        client = distributed.Client(address, timeout=CONNECT_TIMEOUT_S)
    except (OSError, TimeoutError, ValueError) as exc:
        raise XrlabError(f"--scheduler {address}: cannot connect ({type(exc).__name__}: {exc}); start one "
                         "with `dask scheduler` and workers with `dask worker ADDRESS`") from None
    try:
        yield client.get_executor()
    finally:
        client.close()
