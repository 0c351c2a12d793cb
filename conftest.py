"""Root pytest configuration, shared by the unit tests and the nbmake notebook runs.

Notebooks read their data root from ``XRLAB_DATA``. When it is not set, ``make test`` runs them
on a reduced simulated dataset generated once into ``build/test-data`` (see
:func:`xrlab.testing.ensure_test_dataset`).
"""

import os


def pytest_configure(config):
    os.environ.setdefault("MPLBACKEND", "Agg")
    # caches and derived calibrations of test runs stay in build/, not in the user's ~/.cache/xrlab
    from xrlab.config import checkout_root

    os.environ.setdefault("XRLAB_CACHE", str(checkout_root() / "build" / "test-cache"))
    if config.getoption("--nbmake", default=False):
        # notebooks run under nbmake save their figures and tables here, not into reports/
        os.environ.setdefault("XRLAB_REPORTS", str(checkout_root() / "build" / "test-reports"))
    if config.getoption("--nbmake", default=False) and not os.environ.get("XRLAB_DATA"):
        from xrlab.testing import ensure_test_dataset

        os.environ["XRLAB_DATA"] = str(ensure_test_dataset())
