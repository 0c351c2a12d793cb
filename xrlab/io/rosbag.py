"""ROS 1 bags (``.bag``) and ROS 2 bags (folder with ``metadata.yaml``, ``.db3`` or ``.mcap``)
read through `rosbags <https://gitlab.com/ternaris/rosbags>`_.

Message types: ``geometry_msgs/PoseStamped``, ``geometry_msgs/PoseWithCovarianceStamped``,
``geometry_msgs/TransformStamped`` and ``nav_msgs/Odometry``. The time is the message's
``header.stamp`` (sec + nanosec·1e-9, like evo), not the bag's receive time, unless
``stamp="bag"``. In the report a "line" is a message of the chosen topic; a zero header
stamp is refused as ``no_stamp``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..errors import FormatError, XrlabError
from ._common import make_trajectory
from .report import LoadReport

__all__ = ["read_bag", "bag_topics", "POSE_TYPES"]

#: message type -> attribute path of (position, orientation)
POSE_TYPES = {
    "geometry_msgs/msg/PoseStamped": (("pose", "position"), ("pose", "orientation")),
    "geometry_msgs/msg/PoseWithCovarianceStamped": (("pose", "pose", "position"), ("pose", "pose", "orientation")),
    "geometry_msgs/msg/TransformStamped": (("transform", "translation"), ("transform", "rotation")),
    "nav_msgs/msg/Odometry": (("pose", "pose", "position"), ("pose", "pose", "orientation")),
}


def _reader(path):
    try:
        from rosbags.highlevel import AnyReader
        from rosbags.typesys import Stores, get_typestore
    except ImportError as e:  # pragma: no cover - rosbags is a requirement
        raise XrlabError(f"reading bags needs the 'rosbags' package ({e})") from None
    p = Path(path)
    if not p.exists():
        raise FormatError(p, None, "no such file or folder")
    try:
        r = AnyReader([p], default_typestore=get_typestore(Stores.ROS2_HUMBLE))
        r.open()
    except Exception as e:  # rosbags raises several types for unreadable bags
        raise FormatError(p, None, f"not a readable ROS 1 / ROS 2 bag ({type(e).__name__}: {e})") from None
    return r


def bag_topics(path):
    """``{topic: (msgtype, message count)}`` of a bag."""
    r = _reader(path)
    try:
        out = {}
        for c in r.connections:
            t, n = out.get(c.topic, (c.msgtype, 0))
            out[c.topic] = (t, n + c.msgcount)
        return out
    finally:
        r.close()


def _get(obj, attrs):
    for a in attrs:
        obj = getattr(obj, a)
    return obj


def read_bag(path, *, topic=None, name=None, frame="unknown", stamp="header", on_bad_lines="raise"):
    """Read the poses of one topic of a ROS bag.

    Parameters
    ----------
    topic : str, optional
        The topic. Default: the only topic of a supported pose type (an error lists them when
        there are several or none).
    stamp : {"header", "bag"}
        Time source: the message header (default) or the bag's receive time.
    name : str, optional
        Default: the topic name.

    Returns
    -------
    (Trajectory, LoadReport)
        Seconds, metres, xyzw.
    """
    if stamp not in ("header", "bag"):
        raise XrlabError(f"stamp must be 'header' or 'bag', got {stamp!r}")
    fmt = "bag"
    p = Path(path)
    r = _reader(p)
    try:
        topics = {}
        for c in r.connections:
            topics.setdefault(c.topic, []).append(c)
        pose_topics = sorted(tp for tp, cs in topics.items() if cs[0].msgtype in POSE_TYPES)
        listing = ", ".join(f"{tp} ({cs[0].msgtype})" for tp, cs in sorted(topics.items())) or "none"
        if topic is None:
            if len(pose_topics) != 1:
                raise FormatError(p, None, f"{len(pose_topics)} pose topics, pass topic=...; topics: {listing}")
            topic = pose_topics[0]
        if topic not in topics:
            raise FormatError(p, None, f"no topic {topic!r}; topics: {listing}")
        conns = topics[topic]
        mtype = conns[0].msgtype
        if mtype not in POSE_TYPES:
            raise FormatError(p, None, f"topic {topic!r} is {mtype}; supported: {', '.join(sorted(POSE_TYPES))}")
        pos_attr, rot_attr = POSE_TYPES[mtype]
        rows, stamps_ok = [], []
        try:
            for c, t_bag, raw in r.messages(connections=conns):
                m = r.deserialize(raw, c.msgtype)
                if stamp == "header":
                    st = m.header.stamp
                    t = float(st.sec) + float(st.nanosec) * 1e-9
                    stamps_ok.append(not (st.sec == 0 and st.nanosec == 0))
                else:
                    t = t_bag * 1e-9
                    stamps_ok.append(True)
                pp, qq = _get(m, pos_attr), _get(m, rot_attr)
                rows.append((t, pp.x, pp.y, pp.z, qq.x, qq.y, qq.z, qq.w))
        except XrlabError:
            raise
        except Exception as e:
            raise FormatError(p, None, f"message {len(rows) + 1} of {topic!r} cannot be read "
                              f"({type(e).__name__}: {e})") from None
    finally:
        r.close()
    rep = LoadReport(path=str(p), format=fmt, lines_total=len(rows))
    src = "header.stamp" if stamp == "header" else "bag receive time"
    rep.notes.append(f"topic {topic} ({mtype}), time from {src}; "
                     "a 'line' is a message")
    a = np.array(rows, dtype=np.float64).reshape(-1, 8)
    msg_no = np.arange(1, len(a) + 1)
    ok = np.asarray(stamps_ok, bool).reshape(-1)
    rep.refuse("no_stamp", msg_no[~ok])
    fin = np.isfinite(a).all(axis=1)
    rep.refuse("nan", msg_no[ok & ~fin])
    keep = ok & fin
    a, msg_no = a[keep], msg_no[keep]
    return make_trajectory(p, fmt, a[:, 0], a[:, 1:4], a[:, 4:8], msg_no, rep,
                           name=topic if name is None else name, frame=frame, on_bad_lines=on_bad_lines,
                           meta={"topic": topic, "msgtype": mtype}, expect=f"pose messages on {topic}")
