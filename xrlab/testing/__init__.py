"""Helpers for the test suite and CI: where the real recordings are, the reduced dataset."""

from __future__ import annotations

import os
from pathlib import Path

__all__ = ["project_root", "real_data_dir", "ensure_test_dataset"]


def project_root() -> Path:
    """The checkout's root (the folder holding ``pyproject.toml``)."""
    return Path(__file__).resolve().parents[2]


def real_data_dir() -> Path | None:
    """The real recordings: ``$XRLAB_REAL_DATA`` or ``../shared/data/real`` beside the checkout.

    Returns None when absent, so tests can skip with a reason.
    """
    env = os.environ.get("XRLAB_REAL_DATA")
    p = Path(env) if env else project_root().parent / "shared" / "data" / "real"
    return p if p.is_dir() else None


def ensure_test_dataset() -> Path:
    """Generate (once per simulator version) the reduced dataset the notebooks run on under ``make test``."""
    from xrlab.sim.generate import COMPLETE_MARKER, mark_complete, marked_current

    out = project_root() / "build" / "test-data"
    # regenerated when the simulator (code or profiles) changed since it was written
    if not marked_current(out):
        from xrlab.sim import REDUCED, generate_dataset

        (out / COMPLETE_MARKER).unlink(missing_ok=True)
        generate_dataset(out, **REDUCED)
        mark_complete(out)
    return out
