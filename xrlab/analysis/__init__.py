"""The analysis layer: datasets in, tidy pandas frames out.

Scoring whole datasets (:mod:`~xrlab.analysis.study`), the AVP-as-ground-truth case study
(:mod:`~xrlab.analysis.casestudy`), statistics with intervals (:mod:`~xrlab.analysis.stats`),
per-frame sensor features (:mod:`~xrlab.analysis.features`) and their correlation with the error
(:mod:`~xrlab.analysis.correlation`), extrinsics of a dataset
(:mod:`~xrlab.analysis.extrinsics`), the paper's published numbers
(:mod:`~xrlab.analysis.paper`), the one job runner (:mod:`~xrlab.analysis.jobs`) and the
data-only result cache (:mod:`~xrlab.analysis.cache`).

Imports :mod:`xrlab.core` and :mod:`xrlab.io`; never :mod:`xrlab.sim`, :mod:`xrlab.plots`,
:mod:`xrlab.report` or :mod:`xrlab.cli`.
"""
