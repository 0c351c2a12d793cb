"""Per-frame image features: intensity statistics, ORB keypoint counts, stereo inliers.

The authors' customised ORB-SLAM3 logged ``Brightness, Contrast, Entropy, Laplacian,
NumberKeyPoints, MatchedInlier`` per frame, but their definitions are not in the published
code (reference-testbed §1.6). This module defines them precisely and computes them with
OpenCV on 8-bit grey frames:

``Brightness``
    mean grey level, 0–255: ``mean(I)``.
``Contrast``
    RMS contrast = population standard deviation of the grey levels, 0–127.5:
    ``sqrt(mean((I - mean(I))**2))``.
``Entropy``
    Shannon entropy, in bits (0–8), of the normalised 256-bin grey-level histogram:
    ``-sum(p_k log2 p_k)`` over bins with ``p_k > 0``.
``Laplacian``
    population variance of ``cv2.Laplacian(I, CV_16S, ksize=1)``, the 4-neighbour kernel
    ``[[0, 1, 0], [1, -4, 1], [0, 1, 0]]`` with OpenCV's default border
    (``BORDER_REFLECT_101``: ``... I[2] I[1] | I[0] I[1] I[2] ...``), over every pixel including
    the border. ``ksize=1`` is OpenCV's default and the usual "variance of the Laplacian"
    focus/edge measure (Pech-Pacheco et al. 2000); ``ksize=3`` (kernel
    ``[[2, 0, 2], [0, -8, 0], [2, 0, 2]]``) is available through
    :class:`ImageFeatureSettings`. ``CV_16S`` is exact for uint8 input.
``NumberKeyPoints``
    number of keypoints ``cv2.ORB`` detects with the authors' extractor settings
    (RealSense_D435i_Customized.yaml: nFeatures 1250, scaleFactor 1.2, nLevels 8, iniThFAST 20,
    minThFAST 7). OpenCV's ORB has one FAST threshold, set to iniThFAST = 20. ORB-SLAM3 runs FAST
    per ~35 px cell and retries a cell with minThFAST = 7 only when it found no corner at 20,
    then spreads the corners with an octree; OpenCV keeps the best-Harris-scored corners per
    level over the whole image. The counts are therefore a proxy for ORB-SLAM3's, equal in
    saturation (textured frames give ≈ 1250 in both) and lower than ORB-SLAM3's in weakly
    textured frames, where ORB-SLAM3's retry adds low-contrast corners. Setting
    ``orb_min_fast_threshold=7`` adds the column ``NumberKeyPoints_th7``, the count with the
    FAST threshold at minThFAST everywhere: ORB-SLAM3's per-cell retry lies between the two.
``StereoInliers`` (only with ``stereo_pairs``)
    ORB matches between the left and right rectified images (``BFMatcher`` Hamming with cross
    check) that satisfy the rectified-stereo constraints ORB-SLAM3 uses in
    ``ComputeStereoMatches``: row difference ≤ 2·1.2^octave px, disparity ``x_left - x_right``
    in [0, fx] px (fx = 390.419, i.e. depth ≥ baseline) and Hamming distance ≤ 75. This is
    *not* the authors' ``MatchedInlier`` (most likely ORB-SLAM3's tracked map-point inliers,
    which need the SLAM map); the authors dropped that column from the final analysis.

Frames are read with ``cv2.imread(..., IMREAD_UNCHANGED)``; 3/4-channel images are converted
with ``cv2.cvtColor(BGR2GRAY)``; 16-bit or float images are refused.

Performance notes: one ``cv2.calcHist`` gives brightness, contrast and entropy exactly (the
moments are computed from the integer histogram, centred, in float64); the Laplacian stays in
int16 and its variance comes from ``cv2.meanStdDev``. On one core that is ≈ 0.4 ms per
640×480 frame, so PNG decoding (≈ 2 ms) dominates when reading from disk.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import threading
from dataclasses import asdict, dataclass, replace

import cv2
import numpy as np

from xrlab.errors import FeatureError, FormatError, XrlabError

__all__ = [
    "ImageFeatureSettings",
    "INTENSITY_COLUMNS",
    "intensity_features",
    "orb_keypoint_count",
    "stereo_inliers",
    "read_grey",
    "compute_frame_features",
]

#: version of the feature definitions; part of the cache key (bump when a definition changes)
FEATURE_VERSION = 1

INTENSITY_COLUMNS = ("Brightness", "Contrast", "Entropy", "Laplacian")

_LEVELS = np.arange(256, dtype=np.float64)


@dataclass(frozen=True)
class ImageFeatureSettings:
    """Everything that changes the value of an image feature (and therefore the cache key).

    Parameters
    ----------
    laplacian_ksize : {1, 3}
        Aperture of ``cv2.Laplacian`` (1: 4-neighbour kernel, OpenCV's default).
    orb : bool
        Count ORB keypoints (column ``NumberKeyPoints``).
    orb_nfeatures, orb_scale_factor, orb_nlevels, orb_fast_threshold
        ``cv2.ORB_create`` arguments; defaults are the authors' nFeatures 1250, scaleFactor 1.2,
        nLevels 8, iniThFAST 20.
    orb_min_fast_threshold : int or None
        When set (the authors' minThFAST is 7), also count keypoints at this FAST threshold
        (column ``NumberKeyPoints_th<value>``).
    orb_edge_threshold, orb_patch_size : int
        OpenCV's defaults (31); ORB-SLAM3 uses a 19 px border and a 31 px patch.
    stereo : bool
        Compute ``StereoInliers`` (set automatically when right images are given).
    stereo_max_row_diff : float
        Row tolerance at pyramid level 0, px; scaled by ``orb_scale_factor ** octave``.
    stereo_max_disparity : float
        Largest accepted disparity, px (default fx of the D435i IR pair: depth ≥ baseline).
    stereo_max_hamming : int
        Largest accepted descriptor distance (ORB-SLAM3's (TH_HIGH + TH_LOW) / 2 = 75).
    """

    laplacian_ksize: int = 1
    orb: bool = True
    orb_nfeatures: int = 1250
    orb_scale_factor: float = 1.2
    orb_nlevels: int = 8
    orb_fast_threshold: int = 20
    orb_min_fast_threshold: int | None = None
    orb_edge_threshold: int = 31
    orb_patch_size: int = 31
    stereo: bool = False
    stereo_max_row_diff: float = 2.0
    stereo_max_disparity: float = 390.419
    stereo_max_hamming: int = 75

    def __post_init__(self):
        if self.laplacian_ksize not in (1, 3):
            raise FeatureError(f"laplacian_ksize must be 1 or 3 (int16 output is exact only for these), "
                               f"got {self.laplacian_ksize!r}")

    @property
    def columns(self):
        """Feature column names, in output order."""
        cols = list(INTENSITY_COLUMNS)
        if self.orb:
            cols.append("NumberKeyPoints")
            if self.orb_min_fast_threshold is not None:
                cols.append(f"NumberKeyPoints_th{self.orb_min_fast_threshold}")
        if self.stereo:
            cols.append("StereoInliers")
        return tuple(cols)

    def key(self):
        """A short hash of the settings and :data:`FEATURE_VERSION` (used to name cache files)."""
        blob = json.dumps({"version": FEATURE_VERSION, "opencv": cv2.__version__, **asdict(self)},
                          sort_keys=True)
        return hashlib.blake2b(blob.encode(), digest_size=8).hexdigest()

    def with_(self, **changes):
        """A copy with some fields changed."""
        return replace(self, **changes)


# --------------------------------------------------------------------------------------------
# single-frame primitives


def _as_grey(img, source="array"):
    """Validate an in-memory frame: 2-D (or H×W×1) uint8; colour converted to grey."""
    a = np.asarray(img)
    if a.ndim == 3 and a.shape[2] == 1:
        a = a[:, :, 0]
    if a.dtype != np.uint8:
        raise FeatureError(f"{source}: image dtype {a.dtype}, expected uint8 grey levels "
                           "(convert 16-bit/float images to 8-bit first)")
    if a.ndim == 3 and a.shape[2] in (3, 4):
        a = cv2.cvtColor(a, cv2.COLOR_BGR2GRAY if a.shape[2] == 3 else cv2.COLOR_BGRA2GRAY)
    if a.ndim != 2 or a.size == 0:
        raise FeatureError(f"{source}: image shape {a.shape}, expected a non-empty (H, W) grey image")
    return a


def read_grey(path):
    """Read an image file as an 8-bit grey array.

    Parameters
    ----------
    path : str or os.PathLike

    Returns
    -------
    numpy.ndarray (H, W) uint8

    Raises
    ------
    FormatError
        The file is missing, cannot be decoded, or is not 8-bit.
    """
    p = os.fspath(path)
    img = cv2.imread(p, cv2.IMREAD_UNCHANGED)
    if img is None:
        why = "file not found" if not os.path.exists(p) else "OpenCV cannot decode it"
        raise FormatError(p, None, f"cannot read image ({why}); check the camera list's paths")
    try:
        return _as_grey(img, p)
    except FeatureError as exc:
        raise FormatError(p, None, str(exc).split(": ", 1)[-1]) from None


def intensity_features(img, *, laplacian_ksize=1):
    """Brightness, contrast, entropy and Laplacian variance of one grey frame.

    Parameters
    ----------
    img : array_like (H, W) uint8
    laplacian_ksize : {1, 3}

    Returns
    -------
    tuple of 4 float
        ``(brightness, contrast, entropy_bits, laplacian_variance)``, defined in the module
        docstring.

    Examples
    --------
    >>> import numpy as np
    >>> img = np.zeros((4, 4), np.uint8); img[:, 2:] = 255
    >>> [round(v, 6) for v in intensity_features(img)]
    [127.5, 127.5, 1.0, 32512.5]
    """
    img = _as_grey(img)
    return _intensity(img, laplacian_ksize)


def _intensity(img, ksize):
    h = cv2.calcHist([img], [0], None, [256], [0, 256]).reshape(-1).astype(np.float64)
    p = h / h.sum()
    mean = float(p @ _LEVELS)
    d = _LEVELS - mean
    var = float(p @ (d * d))
    nz = p[p > 0.0]
    entropy = float(-(nz * np.log2(nz)).sum()) + 0.0  # +0.0: no "-0.0" for constant frames
    lap = cv2.Laplacian(img, cv2.CV_16S, ksize=ksize)
    _, sd = cv2.meanStdDev(lap)
    return mean, math.sqrt(var), entropy, float(sd[0, 0]) ** 2


# OpenCV objects are not picklable and are created lazily, once per process and thread.
_CV_OBJECTS = {}


def _orb(settings, fast_threshold):
    key = ("orb", threading.get_ident(), settings.orb_nfeatures, settings.orb_scale_factor,
           settings.orb_nlevels, fast_threshold, settings.orb_edge_threshold, settings.orb_patch_size)
    o = _CV_OBJECTS.get(key)
    if o is None:
        o = cv2.ORB_create(nfeatures=settings.orb_nfeatures, scaleFactor=settings.orb_scale_factor,
                           nlevels=settings.orb_nlevels, edgeThreshold=settings.orb_edge_threshold,
                           patchSize=settings.orb_patch_size, fastThreshold=int(fast_threshold))
        _CV_OBJECTS[key] = o
    return o


def _matcher():
    key = ("bf", threading.get_ident())
    m = _CV_OBJECTS.get(key)
    if m is None:
        m = _CV_OBJECTS[key] = cv2.BFMatcher(cv2.NORM_HAMMING, crossCheck=True)
    return m


def orb_keypoint_count(img, settings=None, *, fast_threshold=None):
    """Number of ORB keypoints OpenCV detects in one grey frame.

    Parameters
    ----------
    img : array_like (H, W) uint8
    settings : ImageFeatureSettings, optional
        ORB parameters (default: the authors' extractor settings).
    fast_threshold : int, optional
        Overrides ``settings.orb_fast_threshold``.

    Returns
    -------
    int
    """
    settings = settings or ImageFeatureSettings()
    th = settings.orb_fast_threshold if fast_threshold is None else fast_threshold
    return len(_orb(settings, th).detect(_as_grey(img), None))


def stereo_inliers(left, right, settings=None):
    """Rectified-stereo ORB matches that pass the row, disparity and distance checks.

    Parameters
    ----------
    left, right : array_like (H, W) uint8
        The left (cam0) and right (cam1) rectified images of one stereo frame.
    settings : ImageFeatureSettings, optional

    Returns
    -------
    (n_inliers, n_left_keypoints) : tuple of int
    """
    settings = settings or ImageFeatureSettings()
    return _stereo(_as_grey(left), _as_grey(right, "right image"), settings)


def _stereo(left, right, s):
    orb = _orb(s, s.orb_fast_threshold)
    k0, d0 = orb.detectAndCompute(left, None)
    k1, d1 = orb.detectAndCompute(right, None)
    if d0 is None or d1 is None or len(k0) == 0 or len(k1) == 0:
        return 0, len(k0)
    matches = _matcher().match(d0, d1)
    if not matches:
        return 0, len(k0)
    q = np.fromiter((m.queryIdx for m in matches), np.intp, len(matches))
    t = np.fromiter((m.trainIdx for m in matches), np.intp, len(matches))
    dist = np.fromiter((m.distance for m in matches), np.float64, len(matches))
    p0 = np.array([kp.pt for kp in k0], np.float64)
    p1 = np.array([kp.pt for kp in k1], np.float64)
    octave = np.fromiter((kp.octave for kp in k0), np.float64, len(k0))
    dy = np.abs(p0[q, 1] - p1[t, 1])
    disp = p0[q, 0] - p1[t, 0]
    ok = ((dy <= s.stereo_max_row_diff * s.orb_scale_factor ** octave[q])
          & (disp >= 0.0) & (disp <= s.stereo_max_disparity) & (dist <= s.stereo_max_hamming))
    return int(ok.sum()), len(k0)


def compute_frame_features(img, right=None, settings=None):
    """All features of one frame, in ``settings.columns`` order.

    Parameters
    ----------
    img : array_like (H, W) uint8
    right : array_like (H, W) uint8, optional
        The right image of the stereo pair (needed when ``settings.stereo``).
    settings : ImageFeatureSettings, optional

    Returns
    -------
    numpy.ndarray (K,) float64
    """
    settings = settings or ImageFeatureSettings()
    img = _as_grey(img)
    if right is not None:
        right = _as_grey(right, "right image")
    return _features(img, right, settings)


def _features(img, right, s):
    out = list(_intensity(img, s.laplacian_ksize))
    if s.orb:
        if s.stereo and right is not None:
            inl, nkp = _stereo(img, right, s)
        else:
            inl, nkp = None, len(_orb(s, s.orb_fast_threshold).detect(img, None))
        out.append(float(nkp))
        if s.orb_min_fast_threshold is not None:
            out.append(float(len(_orb(s, s.orb_min_fast_threshold).detect(img, None))))
    else:
        inl = _stereo(img, right, s)[0] if (s.stereo and right is not None) else None
    if s.stereo:
        out.append(float("nan") if inl is None else float(inl))
    return np.asarray(out, dtype=np.float64)


def _load(item, what="frame"):
    if isinstance(item, (str, os.PathLike)):
        return read_grey(item)
    return _as_grey(item, what)


def _compute_chunk(lefts, rights, settings):
    """Worker task: features of a list of frames.

    Returns ``(values (m, K) float64, failures [(j, source, message)])``; errors are returned as
    data, not raised, so that the caller can report the first failure in input order whichever
    chunk finishes first.
    """
    k = len(settings.columns)
    values = np.full((len(lefts), k), np.nan)
    failures = []
    for j, item in enumerate(lefts):
        try:
            img = _load(item)
            right = None
            if rights is not None and rights[j] is not None:
                right = _load(rights[j], "right image")
            values[j] = _features(img, right, settings)
        except XrlabError as exc:
            failures.append((j, _describe(item), str(exc)))
    return values, failures


def _describe(item):
    if isinstance(item, (str, os.PathLike)):
        return os.fspath(item)
    a = np.asarray(item)
    return f"array{a.shape}"


def _is_path(item):
    return isinstance(item, (str, os.PathLike))
