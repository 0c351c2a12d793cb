"""Which recordings the virtual testbed makes, their folder names, epochs and random streams.

Folder names follow the authors' dataset exactly (reference-testbed §1.8), spellings included:
``S{1,2}_{Rotation,Side,Inspect,Petrol}_{Featurerich,Featureless}_{50,75}`` (group, motion,
visual condition, BPM), ``AVPGT_<Motion>_Featurerich_50`` (case study, paper §6) and
``Calib_<DeviceName>`` (one slow calibration run per device, paper §3.1.2); every recording
is in a trial folder ``data0``.

Determinism. Every random stream is ``numpy.random.default_rng(SeedSequence(seed,
spawn_key=(crc32(recording), crc32(component))))``: it depends on the master seed, the
recording's name and the component ("motion", "mocap:AVP", "track:HL2"...), never on which
other recordings are generated or in what order, so parallel generation is deterministic and
changing one device's profile leaves every other stream untouched. Each recording's mocap
epoch is fixed by its index in the canonical list of all recordings.
"""

from __future__ import annotations

import zlib
from dataclasses import dataclass

import numpy as np

from xrlab.io.dataset import ENVIRONMENTS, MOTIONS
from xrlab.sim.rig import DEVICES, FILE_NAMES, GROUPS

__all__ = ["MOTION_NAMES", "ENV_NAMES", "BPMS", "RecordingSpec", "all_specs", "select_specs", "rng_for",
           "BASE_EPOCH", "scenario_key"]

#: internal motion name -> the authors' folder spelling
MOTION_NAMES = {"rotate": "Rotation", "shift": "Side", "inspect": "Inspect", "patrol": "Petrol"}
ENV_NAMES = {"featurerich": "Featurerich", "featureless": "Featureless"}
BPMS = (50, 75)
#: mocap epoch of the first recording: 2025-02-20 14:00:00 UTC; one recording every 5 minutes
BASE_EPOCH = 1740060000.0
EPOCH_STEP = 300.0

#: accepted motion spelling (lower case) -> internal name: the dataset reader's, plus the codes
_MOTION_ALIASES = {**MOTIONS, "r": "rotate", "s": "shift", "i": "inspect", "p": "patrol"}


@dataclass(frozen=True)
class RecordingSpec:
    """One recording of the virtual testbed.

    ``kind``: ``"scenario"``, ``"avpgt"`` or ``"calib"``; ``group``: ``"S1"``/``"S2"`` for scenarios;
    ``motion``: internal motion name; ``env``; ``bpm``; ``devices``: device ids with markers and logs;
    ``sensors``: whether the RealSense (IMU, cameras, ORB3) is recorded.
    """

    name: str
    kind: str
    motion: str
    env: str
    bpm: int
    devices: tuple
    group: str | None = None
    sensors: bool = False
    index: int = 0

    @property
    def folder(self):
        return f"{self.name}/data0"

    @property
    def epoch(self):
        """Mocap epoch (s) of trial time 0."""
        return BASE_EPOCH + EPOCH_STEP * self.index

    @property
    def rig_kind(self):
        if self.kind == "scenario":
            return self.group
        if self.kind == "avpgt":
            return "AVPGT"
        return f"calib:{self.devices[0]}"


def all_specs():
    """The canonical list of every recording the testbed can make (32 + 4 + 5)."""
    out = []
    for group in ("S1", "S2"):
        for motion in ("rotate", "shift", "inspect", "patrol"):
            for env in ("featurerich", "featureless"):
                for bpm in BPMS:
                    name = f"{group}_{MOTION_NAMES[motion]}_{ENV_NAMES[env]}_{bpm}"
                    out.append(RecordingSpec(name, "scenario", motion, env, bpm, GROUPS[group], group, True))
    for motion in ("rotate", "shift", "inspect", "patrol"):
        out.append(RecordingSpec(f"AVPGT_{MOTION_NAMES[motion]}_Featurerich_50", "avpgt", motion,
                                 "featurerich", 50, ("AVP", "XR2U")))
    for dev in DEVICES:
        out.append(RecordingSpec(f"Calib_{FILE_NAMES[dev]}", "calib", "calibrate", "featurerich", 50, (dev,)))
    return [RecordingSpec(**{**s.__dict__, "index": i}) for i, s in enumerate(out)]


def scenario_key(key):
    """``"Rotation_Featurerich_50"`` / ``"rotate_fr_50"`` / ``("rotate", "featurerich", 50)`` ->
    ``(motion, env, bpm)`` in internal names."""
    orig = key
    if isinstance(key, str):
        parts = key.split("_")
        if len(parts) == 4 and parts[0] in GROUPS:
            parts = parts[1:]
        if len(parts) != 3:
            raise ValueError(f"scenario {key!r}: expected Motion_Environment_BPM, e.g. 'Rotation_Featurerich_50'")
        key = parts
    motion, env, bpm = key
    try:
        return _MOTION_ALIASES[str(motion).lower()], ENVIRONMENTS[str(env).lower()], int(bpm)
    except KeyError as exc:
        raise ValueError(f"scenario {orig!r}: unknown name {exc}; motions Rotation/Side/Inspect/Petrol "
                         "(or rotate/shift/inspect/patrol), environments Featurerich/Featureless (FR/FL), "
                         "BPM 50/75") from None


def select_specs(*, scenarios=None, groups=None, include_case_study=True, include_calibration=True):
    """The recordings to generate.

    ``scenarios``: None (all 16) or keys for :func:`scenario_key` (or full folder names such as
    ``"S1_Rotation_Featurerich_50"``, which also pin the group); ``groups``: None (both) or a subset
    of ``("S1", "S2")``.
    """
    groups = tuple(groups) if groups is not None else tuple(GROUPS)
    for g in groups:
        if g not in GROUPS:
            raise ValueError(f"unknown group {g!r}; known: {tuple(GROUPS)}")
    wanted = None
    pinned = set()
    if scenarios is not None:
        wanted = set()
        for s in scenarios:
            if isinstance(s, str) and s.split("_")[0] in GROUPS:
                pinned.add(s)
            else:
                wanted.add(scenario_key(s))
    out = []
    for s in all_specs():
        if s.kind == "scenario":
            if s.name in pinned:
                out.append(s)
                continue
            if s.group not in groups:
                continue
            if wanted is not None and (s.motion, s.env, s.bpm) not in wanted:
                continue
            out.append(s)
        elif s.kind == "avpgt" and include_case_study:
            out.append(s)
        elif s.kind == "calib" and include_calibration:
            out.append(s)
    return out


def rng_for(seed, recording, component):
    """The random generator of one component of one recording (see the module docstring)."""
    ss = np.random.SeedSequence(int(seed), spawn_key=(zlib.crc32(recording.encode()), zlib.crc32(component.encode())))
    return np.random.default_rng(ss)
