"""The report layer: what ``make reproduce`` writes, and the claims ledger.

- :mod:`xrlab.report.tables` -- :func:`save_figure` / :func:`save_table` from a notebook into
  ``<reports>/figures`` and ``<reports>/tables``, :func:`markdown_table`;
- :mod:`xrlab.report.claims` -- the paper's claims against this run (``reports/claims.csv``);
- :mod:`xrlab.report.notebooks` -- :func:`run_notebooks` (every ``NN_*.ipynb`` in a fresh kernel)
  and :func:`write_summary` (``reports/summary.md``).

The top layer of the package below :mod:`xrlab.cli`: it may import everything else.
"""

from xrlab.report.notebooks import NotebookResult, find_notebooks, run_notebooks, write_summary
from xrlab.report.tables import markdown_table, save_figure, save_table

__all__ = ["save_figure", "save_table", "markdown_table", "run_notebooks", "write_summary",
           "find_notebooks", "NotebookResult"]
