"""Helpers for the test suite and CI: the reduced simulated dataset the notebooks run on.

Where the checkout and the real recordings are is :func:`xrlab.config.checkout_root` and
:func:`xrlab.config.real_data_dir`.
"""

from __future__ import annotations

from pathlib import Path

from xrlab.config import checkout_root
from xrlab.sim import REDUCED, generate_dataset
from xrlab.sim.generate import COMPLETE_MARKER, mark_complete, marked_current

__all__ = ["ensure_test_dataset"]


def ensure_test_dataset() -> Path:
    """Generate (once per simulator version) the reduced dataset the notebooks run on under
    ``make test``: ``<checkout>/build/test-data``."""
    out = checkout_root() / "build" / "test-data"
    # regenerated when the simulator (code or profiles) changed since it was written
    if not marked_current(out):
        (out / COMPLETE_MARKER).unlink(missing_ok=True)
        generate_dataset(out, **REDUCED)
        mark_complete(out)
    return out
