import re

import pytest
from hypothesis import HealthCheck, settings

from xrlab.config import checkout_root, real_data_dir

# Every Hypothesis test derandomised (the same examples on every run, so a failure reproduces and
# a pass is not luck); per-test @settings add to this profile, they do not replace it.
settings.register_profile("xrlab", derandomize=True, deadline=None, print_blob=True,
                          suppress_health_check=[HealthCheck.too_slow])
settings.load_profile("xrlab")


def _pinned_evo_version():
    """The evo version requirements.txt pins (the one the evo-equality tests are proven against)."""
    text = (checkout_root() / "requirements.txt").read_text()
    m = re.search(r"^evo==(\S+)", text, flags=re.M)
    assert m, "requirements.txt pins no evo version"
    return m.group(1)


def evo_problem():
    """Why the pinned evo cannot be used (missing, or another version), or None when it can."""
    from importlib import metadata

    want = _pinned_evo_version()
    try:
        have = metadata.version("evo")
    except metadata.PackageNotFoundError:
        return f"evo is not installed (requirements.txt pins evo=={want}: pip install -r requirements.txt)"
    if have != want:
        return f"evo {have} is installed, but the evo-equality tests are pinned to evo=={want}"
    return None


def pytest_runtest_setup(item):
    # the evo-equality tests fail (never skip) when the pinned evo is missing or another version:
    # a silent skip would hide ~80 tests, and another version could define the metrics differently
    if item.get_closest_marker("evo") is not None:
        problem = evo_problem()
        if problem:
            pytest.fail(problem, pytrace=False)


@pytest.fixture(scope="session")
def real_dir():
    """The real recordings folder; skips the test when ``../shared/data/real`` is absent."""
    d = real_data_dir()
    if d is None:
        pytest.skip("real recordings not found: set XRLAB_REAL_DATA or place shared/data/real beside the checkout")
    return d


@pytest.fixture(scope="session")
def tiny_dataset(tmp_path_factory):
    """A small simulated testbed dataset (4 scenarios x 2 groups, case study, calibration runs, 15 s each)."""
    from xrlab.sim import generate_dataset

    root = tmp_path_factory.mktemp("tiny_dataset")
    generate_dataset(root, seed=7, duration_s=15.0, frames="none", progress=False, executor="serial",
                     scenarios=("Rotation_Featurerich_50", "Rotation_Featurerich_75",
                                "Side_Featurerich_50", "Side_Featureless_50"))
    return root


@pytest.fixture(scope="session")
def small_dataset(tmp_path_factory):
    """The smallest dataset ``xrlab study`` scores: one simulated scenario recording (S1 rotate,
    10 s: AVP, MQ3, XR2U, ORB3) and the five calibration runs, no frames, no calibration.json.
    Shared: copy it before changing anything."""
    from xrlab.sim import generate_dataset

    root = tmp_path_factory.mktemp("small_dataset")
    generate_dataset(root, seed=3, duration_s=10.0, frames="none", progress=False, executor="serial",
                     scenarios=("Rotation_Featurerich_50",), groups=("S1",), include_case_study=False)
    return root
