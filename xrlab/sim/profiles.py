"""Device error profiles: data in ``profiles.json`` beside this module (one entry per device).

The meaning of every key is documented in :mod:`xrlab.sim.tracking` (error model),
:mod:`xrlab.sim.features` (cameras, ``n_half``, ``omega_blur``) and :mod:`xrlab.sim.testbed`
(``api``, ``rate_hz``, ``period_jitter_s``, ``drop_prob``, ``latency_s``). Keys starting with
``_`` are documentation and fit provenance.
"""

from __future__ import annotations

import copy
import json
from functools import lru_cache
from pathlib import Path

__all__ = ["PROFILE_PATH", "load_profiles", "save_profiles"]

PROFILE_PATH = Path(__file__).with_name("profiles.json")


@lru_cache(maxsize=8)
def _load(path):
    with open(path, encoding="utf-8") as f:
        return json.load(f)


def load_profiles(path=None):
    """All device profiles as a dict ``{device id: dict}`` (a deep copy: safe to modify).

    The ``_doc`` / ``_fit`` entries are kept; device ids are the keys without a leading ``_``.
    """
    return copy.deepcopy(_load(str(path or PROFILE_PATH)))


def save_profiles(profiles, path=None):
    """Write ``profiles`` as JSON (indent 2) to ``path`` (default: the package's profiles.json)."""
    p = Path(path or PROFILE_PATH)
    p.write_text(json.dumps(profiles, indent=2) + "\n", encoding="utf-8")
    _load.cache_clear()
    return p
