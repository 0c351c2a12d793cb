"""The paper's correlation signs (Fig. ``fig:CorrelationAnalysis``) on a generated dataset.

A fresh dataset (seed 5, not one the device profiles were fitted on; all 16 scenarios x 2
groups, 30 s trials, the calibration runs for the extrinsics) is scored the authors' way and
run through :func:`xrlab.analysis.correlation.correlation_analysis` exactly as notebook 08 does. The
simulator's errors grow with the angular rate and, through the jitter, shrink with the texture
of the forward view (blur included), so per-timestamp RPE must correlate negatively with the
features that measure texture (Laplacian, keypoints) and positively with the angular
velocities, for most devices, averaged over scenarios the authors' way.

Not asserted: brightness, RMS contrast and histogram entropy. They measure exposure and the
large-scale mix of grey levels, not trackable texture, and in the simulated room the fastest
part of the rotate sweep and of the inspect arc faces the bright whiteboard and table, so they
rise with the rotation rate there and inherit its positive correlation with the error (the
last test shows the confound); ``make reproduce`` writes their signs on the default dataset to
reports/tables/08_signs.csv.
"""


import numpy as np
import pytest

from xrlab.analysis import correlation, extrinsics, study
from xrlab.sim import generate_dataset, motion

IMAGE = correlation.IMAGE_FEATURES
TEXTURE = ("Laplacian", "NumberKeyPoints")
ANGULAR = ("AngVelx", "AngVely", "AngVelz")


@pytest.fixture(scope="module")
def signs(tmp_path_factory):
    root = tmp_path_factory.mktemp("correlation_dataset")
    generate_dataset(root, seed=5, duration_s=30.0, frames="none", include_case_study=False, progress=False,
                     executor=2)
    result = study.score_dataset(root, ways=("authors",), keep_errors=("authors",), progress=False)
    analysis = correlation.correlation_analysis(result, root, n_boot=50)
    table = analysis["authors_average"].pivot(index="feature", columns="device", values="r_mean")
    print(table.round(3).to_string())
    return table, analysis, root


@pytest.mark.timeout(600)
def test_texture_features_correlate_negatively_for_most_devices(signs):
    signs, _, _ = signs
    assert signs.shape[1] == 6  # AVP, MQ3, ML2, XR2U, HL2, ORB3
    for f in TEXTURE:
        assert int((signs.loc[f] < 0).sum()) >= 4, signs.loc[f]
    assert int((signs.loc[list(TEXTURE)] < 0).to_numpy().sum()) >= 10


@pytest.mark.timeout(600)
def test_angular_velocity_correlates_positively_for_most_devices(signs):
    signs, _, _ = signs
    for f in ("AngVely", "AngVelz"):
        assert int((signs.loc[f] > 0).sum()) >= 5, signs.loc[f]
    pos = int((signs.loc[list(ANGULAR)] > 0).to_numpy().sum())
    assert pos >= 13, f"{pos} of 18 angular-velocity cells positive"
    # the paper: the AVP's correlations are the weakest (here: weaker than the XR2U's)
    assert np.abs(signs.loc[list(ANGULAR), "AVP"]).mean() < np.abs(signs.loc[list(ANGULAR), "XR2U"]).mean()


@pytest.mark.timeout(600)
def test_blur_and_view_direction_as_the_head_turns(signs):
    """Motion blur lowers the texture measures as the head turns; contrast and entropy instead
    rise with the rotation rate in the rotate and inspect recordings (the confound above)."""
    _, analysis, _ = signs
    c = correlation.feature_rotation_coupling(analysis["merged"])
    assert len(c) == 32 and set(c["group"]) == {"S1", "S2"}
    assert c[list(IMAGE)].notna().all().all()  # every stream's features vary
    assert (c["NumberKeyPoints"] < 0).mean() >= 0.75
    assert c["NumberKeyPoints"].mean() < -0.2 and c["Laplacian"].mean() < 0
    turning = c[c["motion"].isin(["R", "I"])]
    assert turning["Contrast"].mean() > 0.2 and turning["Entropy"].mean() > 0.2


def _rotate_mean_r(analysis, features):
    per = analysis["per_scenario"]
    per = per[per["scenario"].str.startswith("R-") & per["feature"].isin(features)]
    return per.groupby("feature")["r"].mean()


@pytest.mark.timeout(600)
def test_contrast_and_entropy_signs_follow_where_the_sweep_faces(signs, tmp_path, monkeypatch):
    """The counterfactual: the same rotate recordings with the sweep centred away from the
    whiteboard (yaw 180 deg). Contrast and entropy then correlate negatively with the RPE, as in
    the paper: their sign on the default rig is the view the head turns fastest through."""
    _, analysis, root = signs
    monkeypatch.setattr(motion, "ROTATE_FACING_DEG", 180.0)  # seen by the inline generation below
    away = tmp_path / "facing_away"
    generate_dataset(away, seed=5, duration_s=30.0, frames="none", include_case_study=False,
                     include_calibration=False, executor="serial", progress=False,
                     scenarios=[f"Rotation_{env}_{bpm}" for env in ("Featurerich", "Featureless") for bpm in (50, 75)])
    # same rig, same calibration runs: the first dataset's (derived, cached) calibration, written
    # into this test's own generated dataset
    extrinsics.write_calibration(away, *extrinsics.ensure_calibration(root))
    result = study.score_dataset(away, ways=("authors",), keep_errors=("authors",), executor="serial",
                                 progress=False)
    flipped = correlation.correlation_analysis(result, away, n_boot=50)
    feats = ["Contrast", "Entropy"]
    facing, turned = _rotate_mean_r(analysis, feats), _rotate_mean_r(flipped, feats)
    print("rotate scenarios, mean r(RPE, feature): facing the whiteboard", facing.round(3).to_dict(),
          "facing away", turned.round(3).to_dict())
    for f in feats:
        assert turned[f] < 0 and turned[f] < facing[f] - 0.05, (f, facing[f], turned[f])
