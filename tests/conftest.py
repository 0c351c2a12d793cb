import pytest

from xrlab.testing import real_data_dir


@pytest.fixture(scope="session")
def real_dir():
    """The real recordings folder; skips the test when ``../shared/data/real`` is absent."""
    d = real_data_dir()
    if d is None:
        pytest.skip("real recordings not found: set XRLAB_REAL_DATA or place shared/data/real beside the checkout")
    return d
