"""Features for the correlation analysis: image statistics and ORB counts per camera frame,
IMU rates, and their merge with per-pose errors on time.

- :mod:`.image`   definitions of the per-frame features (single-frame functions)
- :mod:`.extract` many frames: chunked, cached, on any executor (:func:`image_features`)
- :mod:`.imu`     the authors' absolute IMU channels, magnitudes, windows, resampling
- :mod:`.merge`   :func:`merge_on_time` (merge_asof + NaN policies), :func:`smooth_trailing`
"""

from xrlab.analysis.features.extract import PARALLEL_MIN_FRAMES, frame_features_from_list, image_features
from xrlab.analysis.features.image import (
    INTENSITY_COLUMNS,
    ImageFeatureSettings,
    compute_frame_features,
    intensity_features,
    orb_keypoint_count,
    read_grey,
    stereo_inliers,
)
from xrlab.analysis.features.imu import (
    AUTHORS_IMU_COLUMNS,
    imu_features,
    imu_features_from_series,
    resample_to,
)
from xrlab.analysis.features.merge import (
    MergeReport,
    leading_nan_count,
    merge_on_time,
    nan_runs,
    smooth_trailing,
)

#: the per-frame image and SLAM features of the paper's correlation figure
AUTHORS_IMAGE_FEATURES = tuple(INTENSITY_COLUMNS) + ("NumberKeyPoints",)
#: the feature list of the paper's correlation figure (reference-testbed §3.5)
AUTHORS_FEATURES = AUTHORS_IMAGE_FEATURES + AUTHORS_IMU_COLUMNS

__all__ = [
    "AUTHORS_FEATURES", "AUTHORS_IMAGE_FEATURES", "AUTHORS_IMU_COLUMNS", "INTENSITY_COLUMNS", "PARALLEL_MIN_FRAMES",
    "ImageFeatureSettings", "MergeReport",
    "image_features", "frame_features_from_list", "intensity_features", "orb_keypoint_count",
    "stereo_inliers", "compute_frame_features", "read_grey",
    "imu_features", "imu_features_from_series", "resample_to",
    "merge_on_time", "smooth_trailing", "leading_nan_count", "nan_runs",
]
