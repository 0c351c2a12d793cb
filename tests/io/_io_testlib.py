"""Shared builders for the io tests: random trajectories and a ROS bag writer (rosbags)."""

from __future__ import annotations

import numpy as np

from xrlab import Trajectory
from xrlab.io import ImuSeries


def random_traj(n=50, seed=0, t0=1706706430.25, frame="unknown", rate=100.0, name="r"):
    rng = np.random.default_rng(seed)
    t = t0 + np.arange(n) / rate + rng.uniform(0, 1e-4, n)
    p = np.cumsum(rng.normal(scale=0.01, size=(n, 3)), axis=0) + [1.0, 1.5, -0.5]
    q = rng.normal(size=(n, 4))
    q /= np.linalg.norm(q, axis=1)[:, None]
    return Trajectory(t, p, q, name=name, frame=frame)


def random_imu(n=50, seed=0, t0=1706706430.0):
    rng = np.random.default_rng(seed)
    t = t0 + np.arange(n) * 0.005
    return ImuSeries(t, rng.normal(scale=0.1, size=(n, 3)), rng.normal(size=(n, 3)) + [0, -9.81, 0])


def write_bag(path, traj, *, topic="/pose", msgtype="geometry_msgs/msg/PoseStamped", ros2=False, extra_topics=(),
              covariance=None):
    """Write ``traj`` as a ROS 1 (.bag) or ROS 2 (folder) bag with header stamps = traj times
    (``covariance`` (N, 6, 6): the pose covariance of Odometry / PoseWithCovarianceStamped messages)."""
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS2_HUMBLE if ros2 else Stores.ROS1_NOETIC)
    T = ts.types
    Time = T["builtin_interfaces/msg/Time"]
    Header = T["std_msgs/msg/Header"]
    Point, Quat, Vec3 = T["geometry_msgs/msg/Point"], T["geometry_msgs/msg/Quaternion"], T["geometry_msgs/msg/Vector3"]

    def header(t):
        sec = int(np.floor(t))
        ns = int(round((t - sec) * 1e9))
        if ns >= 10 ** 9:
            sec, ns = sec + 1, ns - 10 ** 9
        kw = dict(stamp=Time(sec=sec, nanosec=ns), frame_id="world")
        if not ros2:
            kw["seq"] = 0
        return Header(**kw)

    def msg(i):
        t, p, q = traj.timestamps[i], traj.positions[i], traj.orientations[i]
        pt, qq = Point(x=p[0], y=p[1], z=p[2]), Quat(x=q[0], y=q[1], z=q[2], w=q[3])
        Pose = T["geometry_msgs/msg/Pose"]
        if msgtype == "geometry_msgs/msg/PoseStamped":
            return T[msgtype](header=header(t), pose=Pose(position=pt, orientation=qq))
        if msgtype == "geometry_msgs/msg/TransformStamped":
            return T[msgtype](header=header(t), child_frame_id="body",
                              transform=T["geometry_msgs/msg/Transform"](translation=Vec3(x=p[0], y=p[1], z=p[2]),
                                                                         rotation=qq))
        cov = np.zeros(36) if covariance is None else np.asarray(covariance[i], dtype=np.float64).reshape(36)
        if msgtype == "geometry_msgs/msg/PoseWithCovarianceStamped":
            pc = T["geometry_msgs/msg/PoseWithCovariance"](pose=Pose(position=pt, orientation=qq), covariance=cov)
            return T[msgtype](header=header(t), pose=pc)
        if msgtype == "nav_msgs/msg/Odometry":
            pc = T["geometry_msgs/msg/PoseWithCovariance"](pose=Pose(position=pt, orientation=qq),
                                                           covariance=cov)
            tw = T["geometry_msgs/msg/TwistWithCovariance"](
                twist=T["geometry_msgs/msg/Twist"](linear=Vec3(x=0.0, y=0.0, z=0.0), angular=Vec3(x=0.0, y=0.0, z=0.0)),
                covariance=np.zeros(36))
            return T[msgtype](header=header(t), child_frame_id="body", pose=pc, twist=tw)
        raise ValueError(msgtype)

    if ros2:
        from rosbags.rosbag2 import Writer

        w = Writer(path, version=8)
        ser = ts.serialize_cdr
    else:
        from rosbags.rosbag1 import Writer

        w = Writer(path)
        ser = ts.serialize_ros1
    with w:
        conns = [(w.add_connection(topic, msgtype, typestore=ts), topic)]
        for tp in extra_topics:
            conns.append((w.add_connection(tp, msgtype, typestore=ts), tp))
        for i in range(len(traj)):
            data = ser(msg(i), msgtype)
            for c, _ in conns:
                w.write(c, int(traj.timestamps[i] * 1e9), data)
    return path
