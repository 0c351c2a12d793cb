"""xrlab.core.frames: handedness, conversion matrices and the Unity -> ARKit mirror."""

import itertools

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from xrlab.errors import FrameError
from xrlab.core.frames import FRAMES, conversion_matrix, convert_pq, describe_conversion, handedness

KNOWN = sorted(FRAMES)


def test_handedness():
    assert handedness("unity") == "left"
    for f in ("arkit", "openxr", "vicon", "realsense"):
        assert handedness(f) == "right"
    assert handedness("unknown") == "unknown"
    with pytest.raises(FrameError, match="unknown frame convention 'ros'"):
        handedness("ros")


@pytest.mark.parametrize("a,b", list(itertools.product(KNOWN, KNOWN)))
def test_conversion_matrices_are_signed_permutations_that_compose(a, b):
    W = conversion_matrix(a, b)
    assert set(np.abs(W).sum(axis=0)) == {1.0} and set(np.abs(W).sum(axis=1)) == {1.0}
    np.testing.assert_array_equal(W @ W.T, np.eye(3))
    expected = 1.0 if handedness(a) == handedness(b) else -1.0
    assert np.linalg.det(W) == pytest.approx(expected)
    np.testing.assert_array_equal(conversion_matrix(b, a), W.T)
    for c in KNOWN:
        np.testing.assert_array_equal(conversion_matrix(a, c), conversion_matrix(b, c) @ W)


def test_unknown_converts_only_to_itself():
    np.testing.assert_array_equal(conversion_matrix("unknown", "unknown"), np.eye(3))
    with pytest.raises(FrameError, match="unknown"):
        conversion_matrix("unknown", "arkit")
    with pytest.raises(FrameError, match="unknown"):
        conversion_matrix("vicon", "unknown")


def test_physical_directions():
    # 1 m forward: Unity +z, ARKit -z, Vicon +x, RealSense +z; 1 m up: Unity/ARKit +y, Vicon +z, RealSense -y
    fwd = {"unity": [0, 0, 1], "arkit": [0, 0, -1], "openxr": [0, 0, -1], "vicon": [1, 0, 0], "realsense": [0, 0, 1]}
    up = {"unity": [0, 1, 0], "arkit": [0, 1, 0], "openxr": [0, 1, 0], "vicon": [0, 0, 1], "realsense": [0, -1, 0]}
    for a, b in itertools.product(KNOWN, KNOWN):
        W = conversion_matrix(a, b)
        np.testing.assert_array_equal(W @ fwd[a], fwd[b])
        np.testing.assert_array_equal(W @ up[a], up[b])


def test_unity_to_arkit_mirror_formula():
    rng = np.random.default_rng(0)
    p = rng.normal(size=(50, 3))
    q = Rotation.random(50, random_state=1).as_quat()
    p2, R2 = convert_pq(p, Rotation.from_quat(q).as_matrix(), "unity", "arkit")
    np.testing.assert_array_equal(p2, p * [1, 1, -1])
    q_formula = q * [-1, -1, 1, 1]
    np.testing.assert_allclose(R2, Rotation.from_quat(q_formula).as_matrix(), atol=1e-15)
    np.testing.assert_allclose(np.linalg.det(R2), 1.0, atol=1e-14)  # still proper rotations


def test_describe_conversion():
    assert describe_conversion("unity", "arkit") == "unity -> arkit: (x, y, z) -> (x, y, -z) (a mirror: handedness changes)"
    assert describe_conversion("vicon", "arkit") == "vicon -> arkit: (x, y, z) -> (-y, z, -x)"
    assert describe_conversion("arkit", "openxr") == "arkit -> openxr: (x, y, z) -> (x, y, z)"
