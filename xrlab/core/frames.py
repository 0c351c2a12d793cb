"""Named coordinate conventions and conversions between them.

A convention fixes which axis points right, up and forward, and so the handedness. Each is
given by the matrix ``E`` whose columns are its x, y, z axes written in a common
(right, up, forward) basis. Converting from convention A to B is conjugation by
``W = E_B^T E_A``: positions ``p_B = W p_A``, rotations ``R_B = W R_A W^T`` (the device's body
axes follow the same convention as its world). ``W`` has det -1 between conventions of
opposite handedness; ``W R W^T`` is still a proper rotation.

==============  ==========  ======  =========  ==========================================
name            handedness  right   up         forward
==============  ==========  ======  =========  ==========================================
``unity``       left        +x      +y         +z   (Unity world, MQ3 / HL2 / ML2 / XR2U apps)
``arkit``       right       +x      +y         -z   (ARKit / visionOS, AVP app)
``openxr``      right       +x      +y         -z   (OpenXR reference spaces)
``vicon``       right       -y      +z         +x   (Vicon world, z up; x, y are lab axes)
``realsense``   right       +x      -y         +z   (camera / IMU optical frame)
``unknown``     unknown                             (TUM/KITTI files from other tools)
==============  ==========  ======  =========  ==========================================

The standard Unity -> right-handed conversion, ``(x, y, z) -> (x, y, -z)`` and
``(qx, qy, qz, qw) -> (-qx, -qy, qz, qw)``, is ``traj.in_frame("arkit")`` of a trajectory whose
frame is ``"unity"`` (:func:`convert_pq` on arrays).
"""

from __future__ import annotations

import numpy as np

from xrlab.errors import FrameError

__all__ = ["FRAMES", "handedness", "conversion_matrix", "convert_pq", "describe_conversion", "up_permutation"]

#: columns = the convention's x, y, z axes in the (right, up, forward) basis
FRAMES = {
    "unity": np.array([[1, 0, 0], [0, 1, 0], [0, 0, 1]], dtype=float),
    "arkit": np.array([[1, 0, 0], [0, 1, 0], [0, 0, -1]], dtype=float),
    "openxr": np.array([[1, 0, 0], [0, 1, 0], [0, 0, -1]], dtype=float),
    "vicon": np.array([[0, -1, 0], [0, 0, 1], [1, 0, 0]], dtype=float),
    "realsense": np.array([[1, 0, 0], [0, -1, 0], [0, 0, 1]], dtype=float),
}
UNKNOWN = "unknown"


def _check(name):
    if name == UNKNOWN:
        return
    if name not in FRAMES:
        raise FrameError(f"unknown frame convention {name!r}; known: {', '.join(sorted(FRAMES))}, {UNKNOWN!r}")


def handedness(name):
    """``"right"``, ``"left"`` or ``"unknown"`` for a convention name."""
    _check(name)
    if name == UNKNOWN:
        return UNKNOWN
    # the common (right, up, forward) basis is itself left-handed (right x up = forward), so a
    # convention whose axes have det +1 in it is left-handed, det -1 right-handed
    return "left" if np.linalg.det(FRAMES[name]) > 0 else "right"


def conversion_matrix(src, dst):
    """The 3x3 matrix ``W`` taking coordinates in convention ``src`` to ``dst`` (det +-1)."""
    _check(src)
    _check(dst)
    if UNKNOWN in (src, dst):
        if src == dst:
            return np.eye(3)
        raise FrameError(f"cannot convert between {src!r} and {dst!r}: the convention of one side is unknown; "
                         "set it when reading (frame=...) ")
    return FRAMES[dst].T @ FRAMES[src]


def convert_pq(p, R, src, dst):
    """Convert positions ``(N, 3)`` and rotation matrices ``(N, 3, 3)`` from ``src`` to ``dst``."""
    W = conversion_matrix(src, dst)
    p2 = np.asarray(p, dtype=float) @ W.T
    R2 = np.einsum("ij,njk,lk->nil", W, np.asarray(R, dtype=float), W)
    return p2, R2


def describe_conversion(src, dst):
    """A one-line human description of the conversion from ``src`` to ``dst``."""
    W = conversion_matrix(src, dst)
    axes = "xyz"
    parts = []
    for i in range(3):
        j = int(np.argmax(np.abs(W[i])))
        parts.append(("-" if W[i, j] < 0 else "") + axes[j])
    mirror = " (a mirror: handedness changes)" if np.linalg.det(W) < 0 else ""
    return f"{src} -> {dst}: (x, y, z) -> ({', '.join(parts)}){mirror}"


def up_permutation(axis):
    """Axis order ``[i, j, k]`` that puts the gravity axis (``'x'``, ``'y'`` or ``'z'``) last:
    ``v[perm]`` and ``R[perm][:, perm]`` re-express vectors and rotations with that axis as z.
    The permutation is cyclic, so handedness is kept."""
    return {"x": [1, 2, 0], "y": [2, 0, 1], "z": [0, 1, 2]}[axis]
