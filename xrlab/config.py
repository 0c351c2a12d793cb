"""Where things are: the one place every notebook and command reads its folders from.

Three folders matter to a notebook, and each can be moved with an environment variable, so the
same notebook runs unchanged in JupyterLab, under ``make reproduce`` and under ``make test``:

==================  ==================  ====================================================
function            variable            default
==================  ==================  ====================================================
:func:`data_root`   ``XRLAB_DATA``      ``<checkout>/data/default``, else ``./data/default``
:func:`reports_dir` ``XRLAB_REPORTS``   ``<checkout>/reports``, else ``./reports``
:func:`notebooks_dir`                   ``<checkout>/notebooks``, else ``./notebooks``
==================  ==================  ====================================================

Caches and derived files (the study cache, derived calibrations, image features) live outside
every dataset, in :func:`cache_dir`: ``$XRLAB_CACHE``, else ``$XDG_CACHE_HOME/xrlab``, else
``~/.cache/xrlab`` (a ``--work DIR`` option or a ``work=`` keyword overrides it per call).

``<checkout>`` is the folder holding xrlab's ``pyproject.toml`` when the package runs from a
source checkout (an editable install or the repository on ``sys.path``); for an installed wheel
there is no checkout and the defaults are relative to the current directory.

Examples
--------
>>> import os
>>> os.environ["XRLAB_DATA"] = "data/my-dataset"
>>> str(data_root())
'data/my-dataset'
>>> del os.environ["XRLAB_DATA"]
"""

from __future__ import annotations

import os
from pathlib import Path

__all__ = [
    "DATA_ENV",
    "REPORTS_ENV",
    "NOTEBOOK_ENV",
    "CACHE_ENV",
    "REAL_DATA_ENV",
    "checkout_root",
    "data_root",
    "reports_dir",
    "notebooks_dir",
    "cache_dir",
    "real_data_dir",
]

#: environment variable naming the dataset root the notebooks read
DATA_ENV = "XRLAB_DATA"
#: environment variable naming the folder reports, figures and tables are written to
REPORTS_ENV = "XRLAB_REPORTS"
#: set by :func:`xrlab.report.run_notebooks` inside each kernel: the notebook being executed
NOTEBOOK_ENV = "XRLAB_NOTEBOOK"
#: environment variable naming the folder xrlab keeps its caches and derived files in
CACHE_ENV = "XRLAB_CACHE"
#: environment variable naming the folder of the real recordings (:func:`real_data_dir`)
REAL_DATA_ENV = "XRLAB_REAL_DATA"


def checkout_root() -> Path | None:
    """The source checkout xrlab runs from (the folder with its ``pyproject.toml``), or None."""
    root = Path(__file__).resolve().parents[1]
    pyproject = root / "pyproject.toml"
    try:
        text = pyproject.read_text(encoding="utf-8")
    except OSError:
        return None
    return root if 'name = "xrlab"' in text else None


def _default(sub: str) -> Path:
    root = checkout_root()
    return (root if root is not None else Path.cwd()) / sub


def _from_env(var: str, sub: str) -> Path:
    value = os.environ.get(var, "").strip()
    return Path(value).expanduser() if value else _default(sub)


def data_root() -> Path:
    """The dataset root: ``$XRLAB_DATA``, or ``data/default`` in the checkout (else in the cwd).

    The folder may not exist yet; ``xrlab reproduce`` generates the default simulated dataset
    into it when it is empty.
    """
    return _from_env(DATA_ENV, "data/default")


def reports_dir() -> Path:
    """The report folder: ``$XRLAB_REPORTS``, or ``reports`` in the checkout (else in the cwd)."""
    return _from_env(REPORTS_ENV, "reports")


def notebooks_dir() -> Path:
    """The numbered notebooks: ``notebooks`` in the checkout (else in the cwd)."""
    return _default("notebooks")


def cache_dir(work=None) -> Path:
    """Where caches and derived files go (never inside a dataset).

    ``work`` when given (a ``--work DIR`` option, a ``work=`` keyword), else ``$XRLAB_CACHE``,
    else ``$XDG_CACHE_HOME/xrlab``, else ``~/.cache/xrlab``. The folder may not exist yet.
    """
    if work is not None and str(work).strip():
        return Path(work).expanduser()
    value = os.environ.get(CACHE_ENV, "").strip()
    if value:
        return Path(value).expanduser()
    xdg = os.environ.get("XDG_CACHE_HOME", "").strip()
    # XDG: a relative $XDG_CACHE_HOME is invalid and must be ignored
    if xdg and os.path.isabs(xdg):
        return Path(xdg) / "xrlab"
    return Path.home() / ".cache" / "xrlab"


def real_data_dir() -> Path | None:
    """The real recordings: ``$XRLAB_REAL_DATA``, else ``shared/data/real`` beside the checkout
    (``<checkout>/../shared/data/real``); None when that folder is absent (or there is no
    checkout and no variable), so a notebook or a test can say so and skip."""
    env = os.environ.get(REAL_DATA_ENV)
    if env:
        p = Path(env)
    else:
        root = checkout_root()
        if root is None:
            return None
        p = root.parent / "shared" / "data" / "real"
    return p if p.is_dir() else None
