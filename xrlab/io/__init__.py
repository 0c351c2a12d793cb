"""Reading and writing trajectories, IMU streams and camera lists in the formats of the
testbed and of common tools, with a :class:`LoadReport` of what was kept and refused."""

from .imu import FrameList, ImuSeries  # noqa: F401
from .orb import ORB_LOG_COLUMNS, write_orb_log  # noqa: F401
from .realsense import camera_file_names, write_camera_list, write_realsense_imu  # noqa: F401
from .report import LoadReport  # noqa: F401
from .tum import write_kitti, write_tum, write_vicon_csv  # noqa: F401
from .xr_logs import write_arkit_csv, write_unity_csv, write_unity_ticks  # noqa: F401

__all__ = [
    "LoadReport", "ImuSeries", "FrameList", "ORB_LOG_COLUMNS",
    "write_tum", "write_vicon_csv", "write_kitti", "write_arkit_csv", "write_unity_csv",
    "write_unity_ticks", "write_realsense_imu", "write_camera_list", "camera_file_names",
    "write_orb_log",
]
