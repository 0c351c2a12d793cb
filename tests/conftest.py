import pytest

from xrlab.testing import real_data_dir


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
    generate_dataset(root, seed=7, duration_s=15.0, frames="none", progress=False, workers=1,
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
    generate_dataset(root, seed=3, duration_s=10.0, frames="none", progress=False, workers=1,
                     scenarios=("Rotation_Featurerich_50",), groups=("S1",), include_case_study=False)
    return root
