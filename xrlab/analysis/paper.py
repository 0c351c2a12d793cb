"""The numbers "XR Reality Check" (Hu et al., ISMAR 2025) publishes, as data, in one place.

Every notebook that puts "paper" beside "this run" takes the paper's side from here. The module
computes no result of a run (the run's tables are :mod:`xrlab.analysis.study`'s; the two helpers
at the end, :func:`percent_of_avp` and :func:`compare_with_paper`, only put numbers side by
side); it records what the paper (``docs/paper/xr_reality_check.tex``)
and the authors' analysis notebook (``DataAnalysisAndVisualization.ipynb``, described in
``docs/reference-testbed.md`` sec. 3.4, 3.5 and 6) print, with the source of each number.

Sources
-------
======================================  ================================================================
constant / accessor                     source
======================================  ================================================================
:data:`OVERALL_CM`, :func:`overall_cm`  paper Table ``tab:OverallTrackingResult`` (sec. 5); the ORB3
                                        notebook variant 1.53 / 6.63 cm: reference-testbed sec. 6 and
                                        weakness 11
:data:`PER_SCENARIO_CM`,                reference-testbed sec. 6 "Per-scenario means" = notebook cell 30
:func:`per_scenario_table`              (the numbers behind paper Fig. ``fig:BarChartofAllDevice``)
:data:`QUOTED_CHANGES`,                 paper sec. 5 (opening paragraph, 5.1, 5.2, 5.3) and abstract
:func:`quoted_changes`
:data:`QUOTED_COUNTS`                   reference-testbed sec. 6 "Qualitative targets" (counted from
                                        the per-scenario table; the paper says "generally")
:data:`CORRELATION_FEATURES`,           paper sec. 5.4 / Fig. ``fig:CorrelationAnalysis`` (signs);
:data:`AVP_POOLED_R`                    reference-testbed sec. 3.5 and 6 (notebook's pooled AVP r)
:data:`CASE_STUDY`                      paper sec. 6.3 / Fig. ``fig:AVPGT`` and the abstract
:data:`AR_TOLERANCE_M`,                 paper sec. 7, citing Guan et al. 2023 (``guan2023perceptual``)
:data:`VR_TOLERANCE_M`
:data:`DEVICE_SPECS`, :func:`device_specs` paper Table ``tab:XRdeivceSpecs``, Table
                                        ``tab: XR-SDK-API-for-estimated-pose`` (SDK), sec. 3.1.3 and
                                        5.1 (RealSense D435i: 2 cameras, FoV 87 x 58 deg)
:data:`MOTIONS`, :data:`ENVIRONMENTS`,  paper Table ``tab:experimentSetting`` and sec. 4.1 - 4.2;
:func:`experiment_settings`             author folder names: reference-testbed sec. 1.8
:data:`DEVICE_NAMES`,                   paper sec. 4.4 (abbreviations); the authors' file names:
:data:`AUTHOR_NAMES`                    reference-testbed sec. 1.7, 1.8, 3.6
:data:`PROTOCOL`                        paper sec. 3 - 4 and reference-testbed sec. 4
:data:`SDK_API`, :func:`sdk_api`        paper Table ``tab: XR-SDK-API-for-estimated-pose`` (sec. 3.2)
======================================  ================================================================

Units
-----
The paper prints pose errors in **centimetres**, so the tables here are in cm and their value
column is called ``value_cm``. Constants meant for computation are in SI units and say so in
their name (``AR_TOLERANCE_M = 0.0032`` metres). Percentages "w.r.t. AVP" follow the paper:
``100 * device / AVP`` (AVP = 100 %); the authors' notebook prints ``that - 100`` instead.

What the numbers mean (reference-testbed sec. 3.4): each per-scenario value is the **mean**
(labelled "RMSE" in the notebook and the paper's figure) of the per-pose APE or RPE over one
trajectory; RPE is evo's ``point_distance`` over 0.1 m path segments; the AVP and ORB3 numbers
come from recording group S2 only; the overall table is the unweighted mean of the 16
per-scenario means.

Examples
--------
>>> overall_cm().query("device == 'AVP' and metric == 'RPE'").value_cm.item()
0.52
>>> per_scenario_table().shape
(192, 8)
>>> AR_TOLERANCE_M, VR_TOLERANCE_M
(0.0032, 0.0156)
"""

from __future__ import annotations

import re
from dataclasses import asdict, dataclass

import numpy as np
import pandas as pd

from xrlab.errors import XrlabError

__all__ = [
    "AUTHORS_LEVER_ARMS_M",
    "AUTHORS_AVP_TO_XR2U_M",
    # identities
    "DEVICES", "DEVICE_NAMES", "AUTHOR_NAMES", "GROUPS", "canonical_device",
    "MOTIONS", "MOTION_CODES", "ENVIRONMENTS", "ENVIRONMENT_CODES", "PACES_BPM", "METRICS",
    "canonical_motion", "canonical_environment", "scenario_id", "scenario_label", "parse_scenario",
    # numbers
    "OVERALL_CM", "OVERALL_NOTEBOOK_CM", "PER_SCENARIO_CM", "QuotedChange", "QUOTED_CHANGES",
    "QUOTED_COUNTS", "CORRELATION_FEATURES", "AVP_POOLED_R", "CASE_STUDY", "AR_TOLERANCE_M",
    "VR_TOLERANCE_M", "TOLERANCES", "DEVICE_SPECS", "PROTOCOL", "SDK_API", "sdk_api",
    # accessors
    "overall_cm", "per_scenario_table", "quoted_changes", "quoted_counts", "correlation_signs",
    "tolerances", "device_specs", "experiment_settings",
    # helpers
    "percent_of_avp", "compare_with_paper",
]

#: The authors' hard-coded calibration results (metres, in the marker frame; rotation identity),
#: ``software/calibration/utils.py:get_traj_from_gt`` (reference-testbed.md 3.6). ORB3 is the
#: RealSense on the AVP's markers. The one place these numbers are typed: the simulator's truth
#: (:mod:`xrlab.sim.rig`) and :data:`xrlab.sim.calibration.MQ3_LEVER_ARM_M` are taken from here.
AUTHORS_LEVER_ARMS_M = {
    "MQ3": (0.024, 0.074, -0.130),
    "AVP": (0.060, 0.070, -0.132),
    "XR2U": (0.054, 0.020, -0.120),
    "ML2": (0.065, 0.033, -0.084),
    "HL2": (0.056, 0.048, -0.045),
    "ORB3": (-0.064, 0.044, 0.056),
}
#: their AVP-as-ground-truth offset, AVP device -> XR2U device in the AVP's ARKit device axes, m
#: (``get_traj_from_avpgt``; the simulator's case-study rig)
AUTHORS_AVP_TO_XR2U_M = (0.010, 0.094, -0.060)

# --------------------------------------------------------------------------------------------
# Identities: devices, motions, environments, paces
# --------------------------------------------------------------------------------------------

#: canonical device ids, in plotting order (AVP first: it is the reference of every "% of AVP")
DEVICES = ("AVP", "MQ3", "HL2", "ML2", "XR2U", "ORB3")

#: canonical id -> the name the paper writes out (sec. 4.4)
DEVICE_NAMES = {
    "AVP": "Apple Vision Pro",
    "MQ3": "Meta Quest 3",
    "HL2": "HoloLens 2",
    "ML2": "Magic Leap 2",
    "XR2U": "XReal Air 2 Ultra",
    "ORB3": "ORB-SLAM3 on RealSense D435i",
}

#: canonical id -> the name in the authors' files (``gt/<name>_<ts>.csv``, ``<name>_RPE`` columns,
#: ``utils.get_traj_from_gt``). ORB3's merged columns are bare ``RPE``/``APE``; its error file is
#: ``ORBSLAM_error.csv`` and its calibration key ``ORBSLAM3``.
AUTHOR_NAMES = {
    "AVP": "AppleVisionPro",
    "MQ3": "MetaQuest3",
    "HL2": "Hololens2",
    "ML2": "MagicLeap2",
    "XR2U": "XReal2Ultra",
    "ORB3": "ORBSLAM3",
}

#: recording groups (paper sec. 4.4; reference-testbed sec. 1.8). The AVP is worn in both; the
#: RealSense (ORB3) rides on the AVP in both. The paper's AVP and ORB3 numbers use S2 only.
GROUPS = {"S1": ("MQ3", "XR2U", "AVP", "ORB3"), "S2": ("HL2", "ML2", "AVP", "ORB3")}

_EXTRA_ALIASES = {
    "AppleVisionPro1": "AVP", "VisionPro": "AVP",
    "Quest3": "MQ3", "MetaQuest": "MQ3",
    "HoloLens2": "HL2", "HoloLens": "HL2",
    "MagicLeap": "ML2",
    "XRealAir2Ultra": "XR2U", "XReal": "XR2U", "XR2": "XR2U",
    "ORB": "ORB3", "ORBSLAM": "ORB3", "ORBSLAM3RealSense": "ORB3", "RealSense": "ORB3",
}


def _key(name) -> str:
    return re.sub(r"[^0-9a-z]", "", str(name).lower())


_DEVICE_ALIASES = {}
for _d in DEVICES:
    for _alias in (_d, DEVICE_NAMES[_d], AUTHOR_NAMES[_d]):
        _DEVICE_ALIASES[_key(_alias)] = _d
for _alias, _d in _EXTRA_ALIASES.items():
    _DEVICE_ALIASES[_key(_alias)] = _d


def canonical_device(name) -> str:
    """The canonical id (``"AVP"``, ...) of a device named any way the paper or the authors do.

    Case, spaces, dashes and underscores are ignored: ``"AppleVisionPro"``, ``"Apple Vision
    Pro"``, ``"apple_vision_pro"`` and ``"avp"`` all give ``"AVP"``.

    Raises
    ------
    XrlabError
        For a name that is none of them (the authors' code silently fell back to the identity
        calibration for unknown names; here an unknown name is an error).

    Examples
    --------
    >>> canonical_device("Hololens2"), canonical_device("XReal Air 2 Ultra")
    ('HL2', 'XR2U')
    """
    try:
        return _DEVICE_ALIASES[_key(name)]
    except KeyError:
        raise XrlabError(
            f"unknown device {name!r}; known: {', '.join(DEVICES)} "
            f"(or {', '.join(AUTHOR_NAMES.values())})") from None


#: motions in the paper's table order; code = first letter of the experiment id
MOTIONS = ("Rotate", "Shift", "Inspect", "Patrol")
MOTION_CODES = {"Rotate": "R", "Shift": "S", "Inspect": "I", "Patrol": "P"}
#: visual conditions; code = second part of the experiment id
ENVIRONMENTS = ("Featureless", "Feature-rich")
ENVIRONMENT_CODES = {"Featureless": "FL", "Feature-rich": "FR"}
#: metronome paces in beats per minute
PACES_BPM = (50, 75)
#: the two trajectory metrics the paper reports (both position-only, cm)
METRICS = ("RPE", "APE")

# the authors' folder spellings (reference-testbed sec. 1.8: "Petrol" is their typo for Patrol)
_AUTHOR_MOTION = {"Rotate": "Rotation", "Shift": "Side", "Inspect": "Inspect", "Patrol": "Petrol"}
_AUTHOR_ENV = {"Featureless": "Featureless", "Feature-rich": "Featurerich"}

_MOTION_ALIASES = {_key(m): m for m in MOTIONS}
_MOTION_ALIASES.update({_key(c): m for m, c in MOTION_CODES.items()})
_MOTION_ALIASES.update({_key(a): m for m, a in _AUTHOR_MOTION.items()})
_MOTION_ALIASES.update({"rotation": "Rotate", "headrotation": "Rotate", "lateralshift": "Shift",
                        "side2side": "Shift", "inspection": "Inspect"})
_ENV_ALIASES = {_key(e): e for e in ENVIRONMENTS}
_ENV_ALIASES.update({_key(c): e for e, c in ENVIRONMENT_CODES.items()})
_ENV_ALIASES.update({"featurepoor": "Featureless", "textureless": "Featureless",
                     "featurerich": "Feature-rich", "textured": "Feature-rich"})


def canonical_motion(name) -> str:
    """``"Rotate"``, ``"Shift"``, ``"Inspect"`` or ``"Patrol"`` for any spelling of a motion.

    Accepts the codes (``"R"``), the authors' folder names (``"Rotation"``, ``"Side"``,
    ``"Petrol"``) and the paper's prose (``"lateral shift"``, ``"inspection"``); case-insensitive.
    """
    try:
        return _MOTION_ALIASES[_key(name)]
    except KeyError:
        raise XrlabError(f"unknown motion {name!r}; known: {', '.join(MOTIONS)}") from None


def canonical_environment(name) -> str:
    """``"Featureless"`` or ``"Feature-rich"`` for any spelling (``"FL"``, ``"featurerich"``, ...)."""
    try:
        return _ENV_ALIASES[_key(name)]
    except KeyError:
        raise XrlabError(f"unknown environment {name!r}; known: {', '.join(ENVIRONMENTS)}") from None


def scenario_id(motion, environment) -> str:
    """The paper's experiment id, e.g. ``scenario_id("Rotate", "Featureless") == "R-FL"``."""
    return f"{MOTION_CODES[canonical_motion(motion)]}-{ENVIRONMENT_CODES[canonical_environment(environment)]}"


def scenario_label(motion, environment, pace_bpm) -> str:
    """Experiment id with the pace, as the paper writes it in prose: ``"P-FR-75"``."""
    return f"{scenario_id(motion, environment)}-{int(pace_bpm)}"


def parse_scenario(label) -> dict:
    """``"P-FR-75"`` (or ``"P-FR"``) -> ``{"motion": "Patrol", "environment": "Feature-rich",
    "pace_bpm": 75}`` (``pace_bpm`` None without a pace).

    Raises
    ------
    XrlabError
        If the label is not ``<R|S|I|P>-<FL|FR>[-<pace>]``.
    """
    m = re.fullmatch(r"\s*([RSIP])-(FL|FR)(?:-(\d+))?\s*", str(label).upper())
    if not m:
        raise XrlabError(f"not a scenario label: {label!r}; expected e.g. 'R-FL' or 'P-FR-75'")
    return {"motion": canonical_motion(m.group(1)), "environment": canonical_environment(m.group(2)),
            "pace_bpm": int(m.group(3)) if m.group(3) else None}


# --------------------------------------------------------------------------------------------
# Table tab:OverallTrackingResult (cm)
# --------------------------------------------------------------------------------------------

#: paper Table ``tab:OverallTrackingResult``: mean over the 16 scenarios of each per-scenario
#: mean, cm, and "+ w.r.t. AVP" as printed (100 * device / AVP, from unrounded means).
OVERALL_CM = {
    "ORB3": {"RPE": 1.57, "RPE_pct_of_avp": 304.8, "APE": 6.71, "APE_pct_of_avp": 185.4},
    "XR2U": {"RPE": 1.29, "RPE_pct_of_avp": 250.9, "APE": 8.44, "APE_pct_of_avp": 233.1},
    "HL2": {"RPE": 1.43, "RPE_pct_of_avp": 278.1, "APE": 9.11, "APE_pct_of_avp": 251.5},
    "ML2": {"RPE": 0.93, "RPE_pct_of_avp": 179.6, "APE": 6.11, "APE_pct_of_avp": 168.8},
    "MQ3": {"RPE": 0.77, "RPE_pct_of_avp": 148.7, "APE": 4.52, "APE_pct_of_avp": 124.8},
    "AVP": {"RPE": 0.52, "RPE_pct_of_avp": 100.0, "APE": 3.62, "APE_pct_of_avp": 100.0},
}

#: the same table as the authors' notebook prints it (reference-testbed sec. 6): identical except
#: ORB3, 1.53 / 6.63 cm, printed as +195.8 % / +83.0 % (= 295.8 % / 183.0 % of AVP). The
#: per-scenario table below averages to these values, not to the paper's ORB3 row.
OVERALL_NOTEBOOK_CM = {**OVERALL_CM,
                       "ORB3": {"RPE": 1.53, "RPE_pct_of_avp": 295.8, "APE": 6.63, "APE_pct_of_avp": 183.0}}

# --------------------------------------------------------------------------------------------
# Per-scenario means (cm): notebook cell 30, the numbers behind fig:BarChartofAllDevice
# --------------------------------------------------------------------------------------------

#: ``PER_SCENARIO_CM[scenario_id][metric][device] = (mean at 50 BPM, mean at 75 BPM)`` in cm
#: (reference-testbed sec. 6; AVP and ORB3 from group S2, MQ3/XR2U from S1, HL2/ML2 from S2).
PER_SCENARIO_CM = {
    "R-FL": {
        "RPE": {"AVP": (0.29, 0.39), "MQ3": (0.92, 0.84), "ML2": (0.73, 0.80), "HL2": (1.01, 1.35), "XR2U": (1.50, 1.43), "ORB3": (1.47, 1.50)},
        "APE": {"AVP": (0.43, 0.48), "MQ3": (1.24, 1.21), "ML2": (0.65, 0.73), "HL2": (0.95, 1.25), "XR2U": (2.19, 2.49), "ORB3": (1.26, 3.30)},
    },
    "R-FR": {
        "RPE": {"AVP": (0.22, 0.35), "MQ3": (0.87, 0.77), "ML2": (0.60, 0.79), "HL2": (1.01, 1.12), "XR2U": (1.67, 1.73), "ORB3": (1.57, 1.20)},
        "APE": {"AVP": (0.49, 0.93), "MQ3": (1.05, 1.15), "ML2": (0.78, 0.94), "HL2": (1.03, 0.94), "XR2U": (2.67, 2.60), "ORB3": (3.78, 3.23)},
    },
    "S-FL": {
        "RPE": {"AVP": (0.51, 0.78), "MQ3": (0.82, 0.84), "ML2": (1.22, 1.53), "HL2": (1.46, 1.94), "XR2U": (1.05, 1.28), "ORB3": (2.10, 1.63)},
        "APE": {"AVP": (4.02, 4.73), "MQ3": (5.55, 6.14), "ML2": (8.95, 11.24), "HL2": (10.88, 15.49), "XR2U": (6.13, 10.02), "ORB3": (8.16, 2.99)},
    },
    "S-FR": {
        "RPE": {"AVP": (0.53, 0.70), "MQ3": (0.65, 0.86), "ML2": (0.78, 1.21), "HL2": (1.51, 2.05), "XR2U": (1.10, 1.25), "ORB3": (0.98, 2.21)},
        "APE": {"AVP": (3.71, 4.50), "MQ3": (4.29, 5.27), "ML2": (4.98, 8.38), "HL2": (9.80, 16.06), "XR2U": (6.97, 8.61), "ORB3": (2.70, 14.31)},
    },
    "I-FL": {
        "RPE": {"AVP": (0.47, 0.59), "MQ3": (0.50, 0.82), "ML2": (0.78, 0.99), "HL2": (0.87, 1.34), "XR2U": (1.30, 1.69), "ORB3": (1.19, 2.18)},
        "APE": {"AVP": (4.68, 5.15), "MQ3": (4.76, 7.36), "ML2": (7.06, 9.21), "HL2": (6.66, 12.07), "XR2U": (12.46, 18.19), "ORB3": (5.64, 11.25)},
    },
    "I-FR": {
        "RPE": {"AVP": (0.59, 0.61), "MQ3": (0.51, 0.76), "ML2": (0.84, 1.11), "HL2": (1.32, 1.40), "XR2U": (0.87, 1.20), "ORB3": (1.52, 1.08)},
        "APE": {"AVP": (4.74, 4.98), "MQ3": (4.18, 5.67), "ML2": (6.16, 9.51), "HL2": (8.70, 11.20), "XR2U": (6.74, 9.06), "ORB3": (6.88, 2.98)},
    },
    "P-FL": {
        "RPE": {"AVP": (0.51, 0.65), "MQ3": (0.77, 0.98), "ML2": (0.84, 0.89), "HL2": (1.71, 1.66), "XR2U": (1.12, 1.45), "ORB3": (1.39, 1.64)},
        "APE": {"AVP": (4.68, 5.19), "MQ3": (5.57, 7.93), "ML2": (6.51, 7.93), "HL2": (11.82, 15.50), "XR2U": (10.38, 15.33), "ORB3": (9.03, 7.27)},
    },
    "P-FR": {
        "RPE": {"AVP": (0.46, 0.61), "MQ3": (0.73, 0.63), "ML2": (0.72, 0.99), "HL2": (1.36, 1.83), "XR2U": (0.96, 1.11), "ORB3": (1.21, 1.56)},
        "APE": {"AVP": (4.05, 5.16), "MQ3": (5.52, 5.43), "ML2": (5.92, 8.84), "HL2": (8.93, 14.44), "XR2U": (9.05, 12.18), "ORB3": (8.21, 15.03)},
    },
}


# --------------------------------------------------------------------------------------------
# Changes and ratios the paper quotes in prose (sec. 5 and the abstract)
# --------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class QuotedChange:
    """One change or ratio the paper quotes, with the two numbers it compares.

    Attributes
    ----------
    section : str
        Where it is quoted (``"5.3"``, ``"abstract"``, ...).
    device : str
        Canonical id of the device the claim is about.
    metric : str
        ``"RPE"`` or ``"APE"`` (the metric the numbers really are; see ``note``).
    varied : str
        What changes from ``from_`` to ``to``: ``"pace"``, ``"environment"`` or ``"device"``.
    motion, environment : str or None
        The scenario held fixed (None when the claim is about the overall table).
    pace_bpm : int or None
        The pace held fixed (None when the pace is what varies, or for the overall table).
    from_label, to_label : str
        What the two numbers are (``"50 BPM"`` -> ``"75 BPM"``; ``"AVP"`` -> ``"HL2"``).
    from_cm, to_cm : float
        The two values as quoted, cm.
    quoted : float
        The quoted change: percent increase for ``kind == "percent"``, ratio for ``"ratio"``.
    kind : str
        ``"percent"`` (``100 * (to - from) / from``) or ``"ratio"`` (``to / from``).
    note : str
        Anything a reader must know (a mislabel, a rounding).
    """

    section: str
    device: str
    metric: str
    varied: str
    motion: str | None
    environment: str | None
    pace_bpm: int | None
    from_label: str
    to_label: str
    from_cm: float
    to_cm: float
    quoted: float
    kind: str
    note: str = ""

    @property
    def computed(self) -> float:
        """The change recomputed from the two quoted values (same kind as ``quoted``)."""
        if self.kind == "percent":
            return 100.0 * (self.to_cm - self.from_cm) / self.from_cm
        return self.to_cm / self.from_cm


_FL, _FR = "Featureless", "Feature-rich"

#: every change the paper quotes in sec. 5 with both of its numbers
QUOTED_CHANGES = (
    # sec. 5 opening paragraph and abstract: the overall table
    QuotedChange("5", "MQ3", "RPE", "device", None, None, None, "AVP", "MQ3", 0.52, 0.77, 48.7, "percent",
                 "'48.7% higher than AVP' = 148.7 % of AVP in the overall table (from unrounded means)"),
    QuotedChange("5", "MQ3", "APE", "device", None, None, None, "AVP", "MQ3", 3.62, 4.52, 24.8, "percent",
                 "'24.8% higher than AVP' = 124.8 % of AVP in the overall table"),
    QuotedChange("5", "HL2", "RPE", "device", None, None, None, "AVP", "HL2", 0.52, 1.43, 2.8, "ratio",
                 "'approximately 2.8 times those of AVP' (abstract: 'up to 2.8x'); holds for RPE (2.75x)"),
    QuotedChange("5", "HL2", "APE", "device", None, None, None, "AVP", "HL2", 3.62, 9.11, 2.8, "ratio",
                 "the paper says both RPE and APE are ~2.8x AVP, but 9.11 / 3.62 = 2.52x"),
    QuotedChange("5", "ORB3", "RPE", "device", None, None, None, "AVP", "ORB3", 0.52, 1.57, 3.0, "ratio",
                 "'a RPE three time that of the AVP'"),
    # sec. 5.1 device specifications
    QuotedChange("5.1", "XR2U", "RPE", "environment", "Inspect", None, 75, _FR, _FL, 1.20, 1.69, 41.0, "percent",
                 "fast inspect; fewer cameras -> sensitive to featureless rooms"),
    QuotedChange("5.1", "HL2", "RPE", "device", "Patrol", _FR, 75, "AVP", "HL2", 0.61, 1.83, 3.0, "ratio",
                 "HL2 processing lag during patrol"),
    # sec. 5.2 motion speed
    QuotedChange("5.2", "AVP", "APE", "pace", "Shift", _FR, None, "50 BPM", "75 BPM", 3.71, 4.50, 22.0, "percent",
                 "4.50 / 3.71 = +21.3 %; the paper rounds up"),
    QuotedChange("5.2", "HL2", "APE", "pace", "Shift", _FR, None, "50 BPM", "75 BPM", 9.80, 16.06, 64.0, "percent"),
    # sec. 5.3 environment
    QuotedChange("5.3", "XR2U", "APE", "environment", "Inspect", None, 75, _FR, _FL, 9.06, 18.19, 101.0, "percent",
                 "the abstract's 'up to 101% increases in error when operating in featureless environments'"),
    QuotedChange("5.3", "AVP", "APE", "environment", "Inspect", None, 75, _FR, _FL, 4.98, 5.15, 3.0, "percent"),
    QuotedChange("5.3", "HL2", "RPE", "pace", "Rotate", _FL, None, "50 BPM", "75 BPM", 1.01, 1.35, 34.0, "percent"),
    QuotedChange("5.3", "HL2", "RPE", "pace", "Rotate", _FR, None, "50 BPM", "75 BPM", 1.01, 1.12, 11.0, "percent",
                 "the paper calls this 'the APE' but 1.01 -> 1.12 are the RPE values (HL2 R-FR APE is "
                 "1.03 -> 0.94 cm)"),
)

#: counts over the 48 device x condition cells of the per-scenario table (6 devices x 8 cells).
#: The paper says "generally"; the counts are from reference-testbed sec. 6 and are reproduced
#: by :func:`xrlab.analysis.study.effect_counts` on :func:`per_scenario_table`.
QUOTED_COUNTS = (
    {"factor": "pace", "comparison": "75 BPM > 50 BPM", "metric": "RPE", "n_higher": 40, "n_cells": 48},
    {"factor": "pace", "comparison": "75 BPM > 50 BPM", "metric": "APE", "n_higher": 40, "n_cells": 48},
    {"factor": "environment", "comparison": "Featureless > Feature-rich", "metric": "RPE", "n_higher": 28,
     "n_cells": 48},
    {"factor": "environment", "comparison": "Featureless > Feature-rich", "metric": "APE", "n_higher": 31,
     "n_cells": 48},
)

# --------------------------------------------------------------------------------------------
# Correlation analysis (sec. 5.4, fig:CorrelationAnalysis)
# --------------------------------------------------------------------------------------------

#: ``(authors' column, display label, group, sign the paper reports for "most devices")``.
#: Pearson r between each device's per-pose RPE and the feature (IMU channels as magnitudes,
#: every feature smoothed by a trailing 5-sample mean; reference-testbed sec. 3.5). Axes of the
#: RealSense IMU: x = right, y = up, z = front; AngVelx/y/z = pitch/yaw/roll.
CORRELATION_FEATURES = (
    ("Brightness", "Brightness", "image", -1),
    ("Contrast", "Contrast", "image", -1),
    ("Entropy", "Entropy", "image", -1),
    ("Laplacian", "Laplacian", "image", -1),
    ("NumberKeyPoints", "Keypoints", "slam", -1),
    ("ACCx", "|Acc-Right|", "imu", +1),
    ("ACCy", "|Acc-Up|", "imu", -1),
    ("ACCz", "|Acc-Front|", "imu", +1),
    ("AngVelx", "|AngVel-Pitch|", "imu", +1),
    ("AngVely", "|AngVel-Yaw|", "imu", +1),
    ("AngVelz", "|AngVel-Roll|", "imu", +1),
)

#: the notebook's pooled AVP correlations (all 16 scenarios concatenated; reference-testbed
#: sec. 6). All |r| < 0.15: the paper's "AVP is weakest". Several signs differ from the
#: "most devices" signs above (e.g. Keypoints +0.057), which the paper's wording allows.
AVP_POOLED_R = {
    "Brightness": 0.002, "Contrast": 0.027, "Entropy": -0.042, "Laplacian": 0.036,
    "NumberKeyPoints": 0.057, "ACCx": 0.080, "ACCy": -0.033, "ACCz": 0.103,
    "AngVelx": 0.141, "AngVely": -0.031, "AngVelz": 0.097,
}

# --------------------------------------------------------------------------------------------
# Case study (sec. 6), tolerances (sec. 7), protocol constants
# --------------------------------------------------------------------------------------------

#: AVP as ground truth for XR2U (paper sec. 6.3, abstract): R^2 between the target's error w.r.t.
#: mocap and w.r.t. the AVP-derived truth. The R^2 granularity (per pose or per trajectory) and
#: formula are not given (reference-testbed sec. 6: NOT IN REPO).
CASE_STUDY = {
    "target": "XR2U",
    "reference": "AVP",
    "motions": MOTIONS,
    "environment": "Feature-rich",
    "pace_bpm": 50,
    "r2": {"RPE": 0.830, "APE": 0.387},
    "finding": "AVP underestimates APE in Inspect and Patrol; agrees better in Rotate and Shift",
}

#: AR tolerance for tracking drift, metres (Guan et al. 2023 via paper sec. 7: 3.2 mm)
AR_TOLERANCE_M = 0.0032
#: VR tolerance for tracking drift, metres (Guan et al. 2023 via paper sec. 7: 15.6 mm)
VR_TOLERANCE_M = 0.0156
#: both tolerances with the area figures they come from (mean +- sd of the tolerated area).
#: Sec. 7: "all five XR devices ... achieve average RPE within VR tolerance thresholds but exceed
#: stricter requirements for AR"; the ORB3 baseline (1.57 cm, not an XR device) is just above
#: the VR line (1.56 cm).
TOLERANCES = {
    "AR": {"drift_m": AR_TOLERANCE_M, "area_mean": 31.4, "area_sd": 36.5, "area_unit": "mm^2"},
    "VR": {"drift_m": VR_TOLERANCE_M, "area_mean": 7.6, "area_sd": 7.0, "area_unit": "cm^2"},
}

#: protocol constants in SI units (paper sec. 3 - 4; reference-testbed sec. 4)
PROTOCOL = {
    "rpe_delta_m": 0.10,            # RPE sub-trajectory length (paper sec. 3.3: 10 cm)
    "mocap_rate_hz": 100.0,         # Vicon sampling rate
    "mocap_error_m": 0.0004,        # Vicon calibration: mean positional error < 0.4 mm
    "room_size_m": (6.0, 6.0),      # mocap room
    "udp_rtt_s": 0.01042,           # mean UDP round trip (one-way 5.21 ms)
    "camera_rate_hz": 30.0,         # RealSense IR stereo, 640 x 480 Y8
    "camera_resolution_px": (640, 480),
    "imu_rate_hz": 200.0,           # RealSense gyro + accelerometer
    "association_max_diff_s": 0.05,  # authors' nearest-neighbour association tolerance
    "helmet_mass_kg": 1.4,          # helmet + 3D-printed heads (paper sec. 8)
    "head_load_kg": 3.1,            # with three devices, markers and the sensor module
}

# --------------------------------------------------------------------------------------------
# Devices (tab:XRdeivceSpecs) and experiment design (tab:experimentSetting)
# --------------------------------------------------------------------------------------------

#: paper Table ``tab:XRdeivceSpecs`` + the SDK table; ORB3 = the RealSense D435i (sec. 3.1.3,
#: 5.1), whose year and weight the paper does not give (None). ``weight_g`` excludes
#: controllers and compute units; MQ3's is with the BOBOVR M3 Pro strap.
DEVICE_SPECS = {
    "HL2": {"year": 2019, "processor": "Qualcomm Snapdragon 850", "coprocessor": "Holographic processing unit (Gen2)",
            "cameras": 4, "camera_layout": "2 stereo + 2 periphery", "imus": 1, "camera_fov_deg": None,
            "os": "Windows Holographic OS 22621.1424", "weight_g": 566.0, "sdk": "Win10 SDK on Unity"},
    "ML2": {"year": 2022, "processor": "AMD quad-core Zen 2", "coprocessor": "CVIP engine",
            "cameras": 3, "camera_layout": "1 front + 2 periphery", "imus": 2, "camera_fov_deg": None,
            "os": "ML2 OS v1.12.0 B3E.241219.01", "weight_g": 260.0, "sdk": "OpenXR on Unity"},
    "MQ3": {"year": 2023, "processor": "Qualcomm Snapdragon XR2", "coprocessor": None,
            "cameras": 4, "camera_layout": "2 stereo + 2 periphery", "imus": 1, "camera_fov_deg": None,
            "os": "Meta Horizon OS v76.1021", "weight_g": 797.0, "sdk": "Oculus XR Plugin on Unity"},
    "AVP": {"year": 2024, "processor": "Apple silicon M2", "coprocessor": "Apple R1",
            "cameras": 6, "camera_layout": "2 stereo + 2 periphery + 2 downward", "imus": 4, "camera_fov_deg": None,
            "os": "VisionOS 2.2 22N5800a", "weight_g": 671.0, "sdk": "visionOS on Xcode"},
    "XR2U": {"year": 2024, "processor": "Snapdragon 6 Gen 1 (Beam Pro)", "coprocessor": None,
             "cameras": 2, "camera_layout": "2 stereo", "imus": 1, "camera_fov_deg": None,
             "os": "Nebula OS X4000_X273_2241129_ROW", "weight_g": 83.0, "sdk": "NRSDK on Unity"},
    "ORB3": {"year": None, "processor": "ODROID H2+ single-board computer (collection)", "coprocessor": None,
             "cameras": 2, "camera_layout": "2 stereo IR global shutter (RealSense D435i)", "imus": 1,
             "camera_fov_deg": (87.0, 58.0), "os": "Ubuntu", "weight_g": None,
             "sdk": "librealsense + ORB-SLAM3 stereo-inertial (loop closure and relocalization off)"},
}

#: the four motions of Table ``tab:experimentSetting`` and sec. 4.1: time signature (beats per
#: bar) and the table's note. Rotate is "180 deg" in the table and "complete 360 deg turns" in
#: the text; the table is kept.
_MOTION_SETTINGS = {
    "Rotate": {"meter": "4/4", "beats_per_bar": 4, "note": "180 deg yaw in 4/4 time",
               "description": "head rotation side to side about yaw, body stationary"},
    "Shift": {"meter": "4/4", "beats_per_bar": 4, "note": "side2side in 4/4 time",
              "description": "lateral side-to-side translation, fixed forward gaze"},
    "Inspect": {"meter": "6/4", "beats_per_bar": 6, "note": "semi-circle in 6/4 time",
                "description": "semi-circular walk, gaze fixed on a central target"},
    "Patrol": {"meter": "6/4", "beats_per_bar": 6, "note": "side2side in 6/4 time",
               "description": "walk back and forth with abrupt U-turns, gaze along the motion"},
}

# --------------------------------------------------------------------------------------------
# Accessors: tidy DataFrames
# --------------------------------------------------------------------------------------------

_METRIC_CAT = pd.CategoricalDtype(list(METRICS), ordered=True)


def overall_cm(*, variant="paper", wide=False) -> pd.DataFrame:
    """Table ``tab:OverallTrackingResult`` as a tidy frame.

    Parameters
    ----------
    variant : {"paper", "notebook"}
        ``"paper"`` is the printed table; ``"notebook"`` the authors' notebook output (ORB3
        1.53 / 6.63 cm instead of 1.57 / 6.71 cm).
    wide : bool
        If True, the paper's layout: one row per device, columns ``RPE_cm, RPE_pct_of_avp,
        APE_cm, APE_pct_of_avp``.

    Returns
    -------
    pandas.DataFrame
        Columns ``device, device_name, metric, value_cm, pct_of_avp, source`` (12 rows), devices
        in :data:`DEVICES` order; ``pct_of_avp`` as printed (AVP = 100).
    """
    table = {"paper": OVERALL_CM, "notebook": OVERALL_NOTEBOOK_CM}.get(variant)
    if table is None:
        raise XrlabError(f"variant must be 'paper' or 'notebook', not {variant!r}")
    rows = [{"device": d, "device_name": DEVICE_NAMES[d], "metric": m, "value_cm": table[d][m],
             "pct_of_avp": table[d][f"{m}_pct_of_avp"], "source": variant}
            for d in DEVICES for m in METRICS]
    df = pd.DataFrame(rows)
    if wide:
        out = df.pivot(index="device", columns="metric", values=["value_cm", "pct_of_avp"])
        out.columns = [f"{m}_{'cm' if v == 'value_cm' else 'pct_of_avp'}" for v, m in out.columns]
        out = out.reindex(index=list(DEVICES))[["RPE_cm", "RPE_pct_of_avp", "APE_cm", "APE_pct_of_avp"]]
        return out.reset_index()
    return df


def per_scenario_table() -> pd.DataFrame:
    """The per-scenario means (cm) behind Fig. ``fig:BarChartofAllDevice``, long format.

    Returns
    -------
    pandas.DataFrame
        192 rows (8 scenarios x 2 paces x 6 devices x 2 metrics), columns ``device, motion,
        environment, pace_bpm, scenario_id, scenario, metric, value_cm`` where ``scenario_id``
        is the paper's experiment id (``"R-FL"``) and ``scenario`` adds the pace
        (``"R-FL-50"``).
    """
    rows = []
    for sid, by_metric in PER_SCENARIO_CM.items():
        sc = parse_scenario(sid)
        for metric in METRICS:
            for device in DEVICES:
                for pace, value in zip(PACES_BPM, by_metric[metric][device]):
                    rows.append({"device": device, "motion": sc["motion"], "environment": sc["environment"],
                                 "pace_bpm": pace, "scenario_id": sid, "scenario": f"{sid}-{pace}",
                                 "metric": metric, "value_cm": value})
    return pd.DataFrame(rows)


def quoted_changes() -> pd.DataFrame:
    """:data:`QUOTED_CHANGES` as a frame.

    Returns
    -------
    pandas.DataFrame
        One row per quote: the :class:`QuotedChange` fields, ``computed`` (the change recomputed
        from the two quoted values, to set beside ``quoted``) and ``scenario``, the scenario
        held fixed with ``*`` for the varied part (``"S-FR-*"`` when the pace varies,
        ``"I-*-75"`` when the environment varies; None for overall-table quotes).
    """
    rows = []
    for q in QUOTED_CHANGES:
        r = asdict(q)
        r["computed"] = q.computed
        if q.motion is None:
            r["scenario"] = None
        else:
            m = MOTION_CODES[q.motion]
            e = ENVIRONMENT_CODES[q.environment] if q.environment else "*"
            p = str(q.pace_bpm) if q.pace_bpm else "*"
            r["scenario"] = f"{m}-{e}-{p}"
        rows.append(r)
    df = pd.DataFrame(rows)
    df["pace_bpm"] = df["pace_bpm"].astype("Int64")
    return df


def quoted_counts() -> pd.DataFrame:
    """:data:`QUOTED_COUNTS` as a frame: ``factor, comparison, metric, n_higher, n_cells``."""
    return pd.DataFrame(list(QUOTED_COUNTS))


def correlation_signs() -> pd.DataFrame:
    """The correlation features with the paper's sign and the notebook's pooled AVP r.

    Returns
    -------
    pandas.DataFrame
        Columns ``feature`` (authors' column name), ``label`` (the paper's axis label),
        ``group`` (``image``, ``slam``, ``imu``), ``paper_sign`` (+1 / -1), ``avp_pooled_r``.
    """
    return pd.DataFrame([{"feature": f, "label": lab, "group": g, "paper_sign": s, "avp_pooled_r": AVP_POOLED_R[f]}
                         for f, lab, g, s in CORRELATION_FEATURES])


def tolerances() -> pd.DataFrame:
    """The AR / VR drift tolerances of sec. 7: ``application, drift_m, drift_cm, drift_mm,
    area_mean, area_sd, area_unit``."""
    return pd.DataFrame([{"application": k, "drift_m": v["drift_m"], "drift_cm": v["drift_m"] * 100,
                          "drift_mm": v["drift_m"] * 1000, "area_mean": v["area_mean"], "area_sd": v["area_sd"],
                          "area_unit": v["area_unit"]} for k, v in TOLERANCES.items()])


def device_specs() -> pd.DataFrame:
    """Table ``tab:XRdeivceSpecs`` (+ SDK, + ORB3's RealSense), one row per device.

    Returns
    -------
    pandas.DataFrame
        Columns ``device, device_name, author_name, year, processor, coprocessor, cameras,
        camera_layout, imus, camera_fov_deg, os, weight_g, sdk, groups``; ``year`` and
        ``weight_g`` are missing (NA) where the paper gives none; ``camera_fov_deg`` is a
        ``(horizontal, vertical)`` tuple for the RealSense only.
    """
    rows = []
    for d in DEVICES:
        spec = DEVICE_SPECS[d]
        rows.append({"device": d, "device_name": DEVICE_NAMES[d], "author_name": AUTHOR_NAMES[d], **spec,
                     "groups": ",".join(g for g, members in GROUPS.items() if d in members)})
    df = pd.DataFrame(rows)
    df["year"] = df["year"].astype("Int64")
    df["weight_g"] = df["weight_g"].astype(float)
    return df


def experiment_settings() -> pd.DataFrame:
    """Table ``tab:experimentSetting`` expanded to the 16 recorded scenarios.

    Returns
    -------
    pandas.DataFrame
        Columns ``motion, motion_code, environment, environment_code, pace_bpm, scenario_id,
        scenario, meter, beats_per_bar, bar_duration_s, note, description, author_folder``.
        ``bar_duration_s = beats_per_bar * 60 / pace_bpm`` (4.8 / 3.2 s for 4/4, 7.2 / 4.8 s
        for 6/4); ``author_folder`` is the authors' folder name without the group prefix
        (``"Rotation_Featureless_50"``; prefix ``S1_`` or ``S2_``).
    """
    rows = []
    for motion in MOTIONS:
        ms = _MOTION_SETTINGS[motion]
        for env in ENVIRONMENTS:
            for pace in PACES_BPM:
                sid = scenario_id(motion, env)
                rows.append({"motion": motion, "motion_code": MOTION_CODES[motion], "environment": env,
                             "environment_code": ENVIRONMENT_CODES[env], "pace_bpm": pace, "scenario_id": sid,
                             "scenario": f"{sid}-{pace}", "meter": ms["meter"],
                             "beats_per_bar": ms["beats_per_bar"],
                             "bar_duration_s": ms["beats_per_bar"] * 60.0 / pace, "note": ms["note"],
                             "description": ms["description"],
                             "author_folder": f"{_AUTHOR_MOTION[motion]}_{_AUTHOR_ENV[env]}_{pace}"})
    return pd.DataFrame(rows)


# --------------------------------------------------------------------------------------------
# Helpers that put a run beside the paper
# --------------------------------------------------------------------------------------------

_KEY_COLUMNS = ("source", "metric", "statistic", "motion", "environment", "pace_bpm", "scenario_id", "scenario")


def _require(df, columns, what):
    missing = [c for c in columns if c not in df.columns]
    if missing:
        raise XrlabError(f"{what}: missing column(s) {', '.join(missing)}; have {', '.join(map(str, df.columns))}")


def percent_of_avp(df, *, value="value_cm", by=None, reference="AVP", column="pct_of_avp") -> pd.DataFrame:
    """Add ``100 * value / value_of_reference`` within each group, as the paper's "w.r.t. AVP".

    Parameters
    ----------
    df : pandas.DataFrame
        Tidy frame with a ``device`` column and the ``value`` column.
    value : str
        The value column (any unit; the ratio is unit-free).
    by : list of str, optional
        Columns that identify one comparison group; default: whichever of ``source, metric,
        statistic, motion, environment, pace_bpm, scenario_id, scenario`` are present.
    reference : str
        The device that is 100 %.
    column : str
        Name of the new column.

    Returns
    -------
    pandas.DataFrame
        A copy of ``df`` with ``column`` added. Subtract 100 for the notebook's "+ %" form.

    Raises
    ------
    XrlabError
        If a group has no row, or several rows, for the reference device.

    Examples
    --------
    >>> t = overall_cm().drop(columns="pct_of_avp")
    >>> round(percent_of_avp(t).query("device == 'MQ3' and metric == 'APE'").pct_of_avp.item(), 1)
    124.9
    """
    _require(df, ["device", value], "percent_of_avp")
    keys = list(by) if by is not None else [c for c in _KEY_COLUMNS if c in df.columns]
    _require(df, keys, "percent_of_avp")
    is_ref = df["device"].map(lambda d: d == reference)
    ref = df.loc[is_ref, keys + [value]]
    if keys:
        dup = ref.duplicated(keys)
        if dup.any():
            raise XrlabError(f"percent_of_avp: several {reference} rows for group(s) "
                             f"{ref.loc[dup, keys].drop_duplicates().to_dict('records')}; pass by=[...]")
        merged = df.merge(ref.rename(columns={value: "__ref"}), on=keys, how="left")
        merged.index = df.index
    else:
        if len(ref) != 1:
            raise XrlabError(f"percent_of_avp: expected one {reference} row, found {len(ref)}; pass by=[...]")
        merged = df.assign(__ref=ref[value].iloc[0])
    if merged["__ref"].isna().any():
        lost = merged.loc[merged["__ref"].isna(), keys].drop_duplicates().to_dict("records")
        raise XrlabError(f"percent_of_avp: no {reference} value for group(s) {lost}")
    out = df.copy()
    out[column] = 100.0 * (merged[value].to_numpy(float) / merged["__ref"].to_numpy(float))
    return out


def compare_with_paper(run, paper=None, *, on=None, value="value_cm") -> pd.DataFrame:
    """Put a run's numbers beside the paper's: ``<keys>, paper_cm, run_cm, diff_cm, ratio``.

    Parameters
    ----------
    run : pandas.DataFrame
        The run, tidy, in cm (``value`` column); one row per key combination.
    paper : pandas.DataFrame, optional
        Default :func:`overall_cm` (then ``run`` should hold per-device overall means).
    on : list of str, optional
        Key columns; default ``device`` plus whichever of ``metric, motion, environment,
        pace_bpm, scenario_id`` both frames have.

    Returns
    -------
    pandas.DataFrame
        Outer join on the keys (a key missing on one side gives NaN there, so nothing is hidden);
        ``ratio = run_cm / paper_cm``.
    """
    paper = overall_cm() if paper is None else paper
    if on is None:
        on = ["device"] + [c for c in ("metric", "motion", "environment", "pace_bpm", "scenario_id")
                           if c in run.columns and c in paper.columns]
    _require(run, list(on) + [value], "compare_with_paper (run)")
    _require(paper, list(on) + [value], "compare_with_paper (paper)")
    for name, frame in (("run", run), ("paper", paper)):
        dup = frame.duplicated(list(on))
        if dup.any():
            raise XrlabError(f"compare_with_paper: {name} has several rows per {list(on)}, e.g. "
                             f"{frame.loc[dup, list(on)].iloc[0].to_dict()}; aggregate first")
    merged = paper[list(on) + [value]].rename(columns={value: "paper_cm"}).merge(
        run[list(on) + [value]].rename(columns={value: "run_cm"}), on=list(on), how="outer", sort=False)
    merged["diff_cm"] = merged["run_cm"] - merged["paper_cm"]
    with np.errstate(divide="ignore", invalid="ignore"):
        merged["ratio"] = merged["run_cm"] / merged["paper_cm"]
    return merged


#: paper Table ``tab: XR-SDK-API-for-estimated-pose``: per headset, the SDK and the pose-anchor
#: call its logging app makes at the display rate (sec. 3.2), and the log convention that follows
#: (visionOS/ARKit: right-handed, y up; Unity: left-handed, y up). MQ3: the centre eye anchor,
#: between the left and right eye anchors (the table's footnote).
SDK_API = {
    "AVP": {"sdk": "visionOS on Xcode",
            "api": "worldTracking.queryDeviceAnchor(atTimestamp: CACurrentMediaTime()).originFromAnchorTransform",
            "log_frame": "arkit"},
    "HL2": {"sdk": "Win10 SDK on Unity", "api": "Camera.main.transform.position / .rotation", "log_frame": "unity"},
    "ML2": {"sdk": "OpenXR on Unity", "api": "InputAction(binding: \"/devicePosition\"), (\"/deviceRotation\")",
            "log_frame": "unity"},
    "MQ3": {"sdk": "Oculus XR Plugin on Unity", "api": "OVRCameraRig.centerEyeAnchor.position / .rotation",
            "log_frame": "unity"},
    "XR2U": {"sdk": "NRSDK on Unity", "api": "NRFrame.HeadPose.position / .rotation", "log_frame": "unity"},
}


def sdk_api() -> pd.DataFrame:
    """Table ``tab: XR-SDK-API-for-estimated-pose``: ``device, device_name, sdk, api, log_frame``."""
    return pd.DataFrame([{"device": d, "device_name": DEVICE_NAMES[d], **v} for d, v in SDK_API.items()])
