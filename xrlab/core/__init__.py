"""The measuring core: numpy and scipy, no progress bars, no files. pandas is imported only
inside the functions that return tables (``to_frame``, ``to_dataframe``,
:func:`~xrlab.core.align.segment_tracking`).

Conventions everywhere: positions in metres, time in seconds, quaternions ``x y z w`` (scalar
last, as scipy; Hamilton, unit), poses ``T_world_body`` (4x4, body to world), clock offsets
``t_reference = t_device + offset_s`` (with latency and the sync residual:
:mod:`~xrlab.core.conventions`), and arguments in the order ``(ref, est, *, options)``
(options keyword-only).

Modules, from the bottom up (a module imports only those above it in this list):

- :mod:`~xrlab.core.conventions` -- the clock-offset, latency and sync-residual conventions (text, no code);
- :mod:`~xrlab.core.checks` -- argument validation (:class:`xrlab.errors.ArgumentError`);
- :mod:`~xrlab.core.rotations` -- quaternions, rotation matrices, slerp, nearest rotation;
- :mod:`~xrlab.core.frames` -- coordinate conventions (ARKit, Unity, ...), handedness;
- :mod:`~xrlab.core.trajectory` -- :class:`~xrlab.core.trajectory.Trajectory`, the frozen pose series;
- :mod:`~xrlab.core.associate` -- timestamp association (evo's rule) and its report;
- :mod:`~xrlab.core.align` -- Umeyama/Horn alignment, mirror checks, piecewise alignment;
- :mod:`~xrlab.core.offset` -- data-driven clock offsets (angular-speed cross-correlation);
- :mod:`~xrlab.core.metrics` -- APE and RPE (evo to 1e-9) and their statistics;
- :mod:`~xrlab.core.drift` -- KITTI segment drift and rpg sub-trajectory drift;
- :mod:`~xrlab.core.sdm` -- Monado's segment drift per metre / per second (re-anchored segments);
- :mod:`~xrlab.core.coverage` -- completion and LaMAR recall (a missing pose counts);
- :mod:`~xrlab.core.consistency` -- NEES of a stated covariance with chi-square bands;
- :mod:`~xrlab.core.xr_measures` -- jitter, tracking loss, latency, drift rate;
- :mod:`~xrlab.core.hygiene` -- motion-capture dropouts in a reference (zero rows, held values, jumps);
- :mod:`~xrlab.core.calib` -- hand-eye calibration (closed form, robust solve, the authors' grid).
"""
