"""The virtual testbed: a simulation of the paper's whole testbed with known truth.

It writes the authors' folder layout and file formats (reference-testbed §1.8) -- Vicon
ground truth, the five headsets' own logs, the RealSense IMU and stereo frames, the ORB-SLAM3
baseline -- for the 32 scenario recordings, the four case-study recordings and one calibration
run per device, plus a ``truth.json`` per recording (clock offsets, sync residuals, lever arms,
latencies, the seeds) that only tests and "did we recover it" cells read.

>>> from xrlab.sim import generate_dataset, REDUCED          # doctest: +SKIP
>>> generate_dataset("data/sim", seed=0)                      # the default dataset  # doctest: +SKIP
>>> generate_dataset("build/small", **REDUCED)                 # the notebook-test one  # doctest: +SKIP

Modules: :mod:`~xrlab.sim.motion` (the four motions and the calibration run),
:mod:`~xrlab.sim.rig` (helmet, lever arms, RealSense), :mod:`~xrlab.sim.scene` (the room),
:mod:`~xrlab.sim.features` (what headset cameras see), :mod:`~xrlab.sim.tracking` (the VIO
error model), :mod:`~xrlab.sim.clocks` (clocks and the UDP sync protocol),
:mod:`~xrlab.sim.mocap`, :mod:`~xrlab.sim.devices`, :mod:`~xrlab.sim.imu`,
:mod:`~xrlab.sim.render`, :mod:`~xrlab.sim.orb`, :mod:`~xrlab.sim.sensors`,
:mod:`~xrlab.sim.specs` (recordings, names, seeds), :mod:`~xrlab.sim.testbed` (one recording in
memory), :mod:`~xrlab.sim.writer` (files, via :mod:`xrlab.io`), :mod:`~xrlab.sim.generate`,
:mod:`~xrlab.sim.fit` (scoring through :mod:`xrlab.analysis.study`, paper comparison, profile
fit). Device error
profiles are data: ``profiles.json``.

Default trial length: 60 s. The paper does not give its trial length; 60 s is 12.5 bars of
4/4 at 50 BPM and 12.5 of 6/4 at 75 BPM (8.3 / 12.5 traverses: enough for the per-scenario
means to settle, the random part of a per-scenario APE is about +-15 %). The default dataset is
41 recordings (32 scenarios, 4 case-study, 5 calibration runs) of 60 s with a stereo pair every
5 s; ``benchmarks/bench_sim.py`` measures the time and disk space it takes to generate. The
profiles are fitted at 60 s (:mod:`xrlab.sim.fit`): the APE of a drifting tracker grows with the
trial length, so other durations give other numbers (by design; the paper's numbers hold for the
default).
"""

from xrlab.sim.generate import REDUCED, generate_dataset, generate_recording  # noqa: F401
from xrlab.sim.profiles import load_profiles  # noqa: F401
from xrlab.sim.specs import all_specs, select_specs  # noqa: F401
from xrlab.sim.testbed import DEFAULT_DURATION_S, simulate_recording  # noqa: F401

__all__ = [
    "generate_dataset", "generate_recording", "REDUCED", "DEFAULT_DURATION_S", "simulate_recording",
    "all_specs", "select_specs", "load_profiles",
]
