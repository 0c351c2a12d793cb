"""ROS 1 bags (``.bag``) and ROS 2 bags (folder with ``metadata.yaml``, ``.db3`` or ``.mcap``)
read through `rosbags <https://gitlab.com/ternaris/rosbags>`_.

Message types: ``geometry_msgs/PoseStamped``, ``geometry_msgs/PoseWithCovarianceStamped``,
``geometry_msgs/TransformStamped``, ``nav_msgs/Odometry`` and ``geometry_msgs/PointStamped``
(positions only: identity orientations, ``meta["position_only"]``), and ``tf2_msgs/TFMessage``
on ``/tf`` with ``/tf_static`` (:func:`read_bag_tf`: the transform of a child frame in a parent
frame, chained through intermediate frames). :func:`write_bag` writes a trajectory as
``PoseStamped`` messages (ROS 1 ``.bag`` or a ROS 2 folder). The time is the message's
``header.stamp`` (sec + nanosec·1e-9, like evo), not the bag's receive time, unless
``stamp="bag"``. In the report a "line" is a message of the chosen topic; a zero header
stamp is refused as ``no_stamp``.

``PoseWithCovarianceStamped`` and ``Odometry`` carry a 6x6 pose covariance (row-major, order
``x y z`` then rotation about ``X Y Z``, m² and rad²): :func:`read_bag` keeps it as
``traj.columns["covariance"]`` ``(N, 6, 6)`` (:data:`~xrlab.core.trajectory.COVARIANCE_COLUMN`), as
OpenVINS' ov_eval recorder does. ROS documents the position block in the header frame and the
rotation about "fixed axes"; OpenVINS publishes its body-frame (local) orientation covariance
there, and ov_eval scores it so. ``meta["covariance_orientation_frame"]`` is therefore
``"unspecified"``: say which with :func:`xrlab.core.consistency.nees`'s ``orientation_error``.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np

from xrlab.core.rotations import quat_from_matrix
from xrlab.core.trajectory import Trajectory
from xrlab.errors import FormatError, XrlabError
from xrlab.io._common import make_trajectory
from xrlab.io._text import nanoseconds_from_seconds
from xrlab.io.report import LoadReport

__all__ = ["read_bag", "read_bag_tf", "write_bag", "bag_topics", "POSE_TYPES", "TF_TYPE"]

#: message type -> attribute path of (position, orientation)
POSE_TYPES = {
    "geometry_msgs/msg/PoseStamped": (("pose", "position"), ("pose", "orientation")),
    "geometry_msgs/msg/PoseWithCovarianceStamped": (("pose", "pose", "position"), ("pose", "pose", "orientation")),
    "geometry_msgs/msg/TransformStamped": (("transform", "translation"), ("transform", "rotation")),
    "nav_msgs/msg/Odometry": (("pose", "pose", "position"), ("pose", "pose", "orientation")),
    "geometry_msgs/msg/PointStamped": (("point",), None),  # no orientation: identity
}
#: message types whose ``pose.covariance`` (36 floats, row-major 6x6) is kept
COVARIANCE_TYPES = ("geometry_msgs/msg/PoseWithCovarianceStamped", "nav_msgs/msg/Odometry")
#: the transform-tree message type (``/tf``, ``/tf_static``)
TF_TYPE = "tf2_msgs/msg/TFMessage"
_IDENTITY_Q = type("_Q", (), {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0})()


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


def read_bag(path, *, topic=None, name=None, frame="unknown", stamp="header", on_bad_lines="raise",
             parent_frame=None, child_frame=None):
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
    parent_frame, child_frame : str, optional
        For a ``tf2_msgs/TFMessage`` topic (``/tf``): read with :func:`read_bag_tf` (default
        topic ``/tf``).

    Returns
    -------
    (Trajectory, LoadReport)
        Seconds, metres, xyzw.
    """
    if parent_frame is not None or child_frame is not None:
        return read_bag_tf(path, parent_frame=parent_frame, child_frame=child_frame, topic=topic or "/tf",
                           name=name, frame=frame, stamp=stamp, on_bad_lines=on_bad_lines)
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
        if mtype == TF_TYPE:
            raise FormatError(p, None, f"topic {topic!r} is a transform tree ({TF_TYPE}): choose the frames, "
                              f"parent_frame=... child_frame=...")
        if mtype not in POSE_TYPES:
            raise FormatError(p, None, f"topic {topic!r} is {mtype}; supported: {', '.join(sorted(POSE_TYPES))}")
        pos_attr, rot_attr = POSE_TYPES[mtype]
        with_cov = mtype in COVARIANCE_TYPES
        rows, stamps_ok, covs = [], [], []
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
                pp, qq = _get(m, pos_attr), (_get(m, rot_attr) if rot_attr else _IDENTITY_Q)
                rows.append((t, pp.x, pp.y, pp.z, qq.x, qq.y, qq.z, qq.w))
                if with_cov:
                    covs.append(np.asarray(m.pose.covariance, dtype=np.float64).reshape(6, 6))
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
    cov = np.array(covs, dtype=np.float64).reshape(-1, 6, 6) if with_cov else None
    if with_cov:
        fin &= np.isfinite(cov).all(axis=(1, 2))  # a NaN covariance is no covariance: the row is dropped, counted
        rep.notes.append("pose.covariance kept as columns['covariance'] (6x6, x y z rx ry rz)")
    rep.refuse("nan", msg_no[ok & ~fin])
    keep = ok & fin
    a, msg_no = a[keep], msg_no[keep]
    meta = {"topic": topic, "msgtype": mtype, **({} if rot_attr else {"position_only": True})}
    if with_cov:
        meta["covariance_orientation_frame"] = "unspecified"
    return make_trajectory(p, fmt, a[:, 0], a[:, 1:4], a[:, 4:8], msg_no, rep,
                           name=topic if name is None else name, frame=frame, on_bad_lines=on_bad_lines,
                           meta=meta, expect=f"pose messages on {topic}",
                           columns={"covariance": cov[keep]} if with_cov else None)


# ----------------------------------------------------------------------------------- /tf
def _stamp_s(st):
    return float(st.sec) + float(st.nanosec) * 1e-9


def _tf_edges(r, p, topics, stamp):
    """``{(parent, child): [rows t x y z qx qy qz qw], ...}`` and the set of static edges."""
    edges, static, n_msgs = {}, set(), 0
    for tp in topics:
        conns = [c for c in r.connections if c.topic == tp]
        bad = [c.msgtype for c in conns if c.msgtype != TF_TYPE]
        if bad:
            raise FormatError(p, None, f"topic {tp!r} is {bad[0]}, not {TF_TYPE}")
        for c, t_bag, raw in r.messages(connections=conns):
            n_msgs += 1
            try:
                m = r.deserialize(raw, c.msgtype)
            except Exception as e:
                raise FormatError(p, None, f"message {n_msgs} of {tp!r} cannot be read ({type(e).__name__}: {e})") from None
            for ts in m.transforms:
                key = (ts.header.frame_id.lstrip("/"), ts.child_frame_id.lstrip("/"))
                tr, q = ts.transform.translation, ts.transform.rotation
                t = _stamp_s(ts.header.stamp) if stamp == "header" else t_bag * 1e-9
                edges.setdefault(key, []).append((t, tr.x, tr.y, tr.z, q.x, q.y, q.z, q.w))
                if tp.endswith("_static"):
                    static.add(key)
    return edges, static


def _chain(parents, frame):
    out = [frame]
    while out[-1] in parents:
        out.append(parents[out[-1]])
        if len(out) > len(parents) + 1:
            raise XrlabError(f"the transform tree has a cycle through {frame!r}")
    return out


def read_bag_tf(path, *, parent_frame, child_frame, topic="/tf", static_topic="/tf_static", name=None,
                frame="unknown", stamp="header", on_bad_lines="raise"):
    """The pose of ``child_frame`` in ``parent_frame`` from a bag's transform tree (``/tf``).

    Every ``geometry_msgs/TransformStamped`` of ``topic`` and (if the bag has it) ``static_topic``
    is an edge ``header.frame_id -> child_frame_id`` (leading ``/`` dropped). The chain from
    ``parent_frame`` to ``child_frame`` goes through their common ancestor, so intermediate
    frames (``world -> a -> b``) and inverted edges are composed:
    ``T_parent_child = inv(T_ancestor_parent) @ T_ancestor_child``.

    Times: the stamps of the chain's dynamic (``/tf``) edges, merged, inside the span they all
    cover; each dynamic edge is interpolated there (lerp + slerp, as tf2's buffer does, never
    extrapolated), static edges are constant. A chain of static edges only gives one pose at
    the latest static stamp. evo's ``/tf`` reader (``tf_cache``) instead samples a fixed grid
    (``tf_cache_lookup_frequency``, 10 Hz) between the bag start and the last common time;
    here no pose is invented between messages and none is dropped. Duplicate stamps on an
    edge keep the first (counted as ``duplicate_timestamp``).

    Returns
    -------
    (Trajectory, LoadReport)
        Seconds, metres, xyzw; a "line" of the report is a pose of the output (a chain time) or
        a refused duplicate transform.
    """
    if stamp not in ("header", "bag"):
        raise XrlabError(f"stamp must be 'header' or 'bag', got {stamp!r}")
    if not parent_frame or not child_frame:
        raise XrlabError("read_bag_tf needs both parent_frame and child_frame (the frame ids of the /tf tree)")
    parent_frame, child_frame = parent_frame.lstrip("/"), child_frame.lstrip("/")
    p = Path(path)
    r = _reader(p)
    try:
        have = {c.topic for c in r.connections}
        if topic not in have:
            listing = ", ".join(sorted(have)) or "none"
            raise FormatError(p, None, f"no topic {topic!r}; topics: {listing}")
        edges, static = _tf_edges(r, p, [topic] + ([static_topic] if static_topic in have else []), stamp)
    finally:
        r.close()
    parents = {}
    for par, ch in edges:
        if ch in parents and parents[ch] != par:
            raise FormatError(p, None, f"frame {ch!r} has two parents ({parents[ch]!r} and {par!r}); "
                                       "a tf tree gives each frame one parent")
        parents[ch] = par
    known = sorted(set(parents) | set(parents.values()))
    for f in (parent_frame, child_frame):
        if f not in known:
            raise FormatError(p, None, f"no frame {f!r} in {topic}; frames: {', '.join(known) or 'none'}")
    up_c, up_p = _chain(parents, child_frame), _chain(parents, parent_frame)
    common = next((f for f in up_c if f in up_p), None)
    if common is None:
        raise FormatError(p, None, f"frames {parent_frame!r} and {child_frame!r} are in separate trees "
                                   f"(roots {up_p[-1]!r} and {up_c[-1]!r}): no transform connects them")
    path_c = [(parents[f], f) for f in up_c[:up_c.index(common)]]  # child side, child first
    path_p = [(parents[f], f) for f in up_p[:up_p.index(common)]]
    rep = LoadReport(path=str(p), format="bag", lines_total=0)
    tracks, n_dup = {}, 0
    for e in path_c + path_p:
        a = np.array(edges[e], dtype=np.float64).reshape(-1, 8)
        a = a[np.argsort(a[:, 0], kind="stable")]
        dup = np.concatenate([[False], np.diff(a[:, 0]) == 0])
        if dup.any():
            n_dup += int(dup.sum())
            rep.refuse("duplicate_timestamp", count=int(dup.sum()))
        a = a[~dup]
        if not np.isfinite(a).all():
            raise FormatError(p, None, f"edge {e[0]} -> {e[1]} has non-finite values")
        tracks[e] = Trajectory(a[:, 0], a[:, 1:4], a[:, 4:8], name=f"{e[0]}->{e[1]}")
    dynamic = [e for e in tracks if e not in static]
    if dynamic:
        lo = max(tracks[e].timestamps[0] for e in dynamic)
        hi = min(tracks[e].timestamps[-1] for e in dynamic)
        times = np.unique(np.concatenate([tracks[e].timestamps for e in dynamic]))
        times = times[(times >= lo) & (times <= hi)]
    else:
        times = np.array([max(tracks[e].timestamps[-1] for e in tracks)] if tracks else [0.0])
    n = len(times)

    def pose(e):
        tr = tracks[e]
        if e in static:  # the latest static transform holds at every time
            return np.repeat(tr[-1:].poses(), n, axis=0)
        return tr.interpolate(times).poses()

    def down(path_edges):  # T_common_frame along the edges (given child first)
        T = np.repeat(np.eye(4)[None], n, axis=0)
        for e in reversed(path_edges):
            T = T @ pose(e)
        return T

    T = np.linalg.inv(down(path_p)) @ down(path_c)
    rep.lines_total = n + n_dup  # the output poses and the duplicate transforms refused
    rep.notes.append(f"{topic}{' + ' + static_topic if any(e in static for e in tracks) else ''}: "
                     f"{parent_frame} -> {child_frame} through {common!r}, {len(tracks)} edge(s) "
                     f"({len(dynamic)} dynamic); a 'line' is a pose at a stamp of a dynamic edge "
                     "or a refused duplicate transform")
    q = quat_from_matrix(T[:, :3, :3]) if n else np.zeros((0, 4))
    return make_trajectory(p, "bag", times, T[:, :3, 3], q, np.arange(1, n + 1), rep,
                           name=name or f"{parent_frame}->{child_frame}", frame=frame, on_bad_lines=on_bad_lines,
                           meta={"topic": topic, "msgtype": TF_TYPE, "parent_frame": parent_frame,
                                 "child_frame": child_frame}, expect=f"{parent_frame} -> {child_frame} on {topic}")


# ----------------------------------------------------------------------------------- writing
def write_bag(path, traj, *, topic=None, frame_id="map"):
    """Write a trajectory as ``geometry_msgs/PoseStamped`` messages on one topic.

    Parameters
    ----------
    path : str or os.PathLike
        ``*.bag``: a ROS 1 bag (noetic message definitions); any other name: a ROS 2 bag folder
        (sqlite3, humble definitions). It must not exist yet (rosbags refuses to overwrite).
    traj : Trajectory
        Seconds, metres, xyzw.
    topic : str, optional
        Default ``/`` + the trajectory's name made a valid topic (``/pose`` when unnamed).
    frame_id : str
        ``header.frame_id`` of every message.

    Returns
    -------
    pathlib.Path

    Notes
    -----
    Header stamp and bag time are the timestamp in integer nanoseconds (as EuRoC files), so
    times round-trip to 1 ns; positions and quaternions are float64, exact.
    """
    from rosbags.typesys import Stores, get_typestore

    p = Path(path)
    if p.exists():
        raise XrlabError(f"{p} exists; a bag is not overwritten, remove it or choose another name")
    ros1 = p.suffix.lower() == ".bag"
    if topic is None:
        topic = "/" + (re.sub(r"[^A-Za-z0-9_/]+", "_", traj.name).strip("_/") or "pose")
    ts = get_typestore(Stores.ROS1_NOETIC if ros1 else Stores.ROS2_HUMBLE)
    T = ts.types
    Header, Time = T["std_msgs/msg/Header"], T["builtin_interfaces/msg/Time"]
    Pose, Point, Quat = T["geometry_msgs/msg/Pose"], T["geometry_msgs/msg/Point"], T["geometry_msgs/msg/Quaternion"]
    PoseStamped = T["geometry_msgs/msg/PoseStamped"]
    mtype = "geometry_msgs/msg/PoseStamped"
    ns = nanoseconds_from_seconds(traj.timestamps).tolist()
    p.parent.mkdir(parents=True, exist_ok=True)
    if ros1:
        from rosbags.rosbag1 import Writer

        writer, serialize = Writer(p), ts.serialize_ros1
    else:
        from rosbags.rosbag2 import Writer

        writer, serialize = Writer(p, version=8), ts.serialize_cdr
    with writer as w:
        conn = w.add_connection(topic, mtype, typestore=ts)
        for k, (t_ns, pos, q) in enumerate(zip(ns, traj.positions.tolist(), traj.orientations.tolist())):
            hdr = dict(stamp=Time(sec=t_ns // 1_000_000_000, nanosec=t_ns % 1_000_000_000), frame_id=frame_id)
            if ros1:
                hdr["seq"] = k
            msg = PoseStamped(header=Header(**hdr),
                              pose=Pose(position=Point(x=pos[0], y=pos[1], z=pos[2]),
                                        orientation=Quat(x=q[0], y=q[1], z=q[2], w=q[3])))
            w.write(conn, t_ns, serialize(msg, mtype))
    return p
