"""``xrlab traj`` (facts against evo, conversion round trips), ROS bag /tf and PointStamped reading,
bag writing, the --save-plot figures, and the bad options of the new commands."""

import glob
import json
import os

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402
from scipy.spatial.transform import Rotation  # noqa: E402

from xrlab import io
from xrlab.plots import trajectory as trajplots  # noqa: E402
from xrlab.cli import main  # noqa: E402
from xrlab.core.facts import trajectory_facts  # noqa: E402
from xrlab.errors import FormatError, XrlabError  # noqa: E402
from xrlab.core.trajectory import Trajectory  # noqa: E402

FACT_KEYS = ["name", "n", "duration_s", "path_length_m", "rate_hz", "t_start", "t_end", "gaps"]


@pytest.fixture(autouse=True)
def _close_figures():
    yield
    plt.close("all")


def _traj(n=300, name="demo", t0=1700000000.0, rate=50.0, seed=0):
    rng = np.random.default_rng(seed)
    t = t0 + np.arange(n) / rate
    s = np.arange(n) / rate
    p = np.column_stack([np.cos(s), np.sin(1.3 * s), 0.1 * s]) + rng.normal(0, 1e-3, (n, 3))
    q = Rotation.from_rotvec(np.column_stack([0.1 * np.sin(s), 0.2 * s, 0.05 * s])).as_quat()
    return Trajectory(t, p, q, name=name)


# --------------------------------------------------------------------------- facts
def test_facts_and_gap_rule():
    tr = _traj(100, rate=10.0)
    keep = np.r_[0:40, 45:100]  # five poses missing: one 0.6 s step, 6 x the median 0.1 s
    f = trajectory_facts(tr[keep])
    assert list(f) == FACT_KEYS
    assert f["n"] == 95 and f["duration_s"] == pytest.approx(9.9)
    assert f["gaps"] == [[tr.timestamps[39], tr.timestamps[45]]]
    assert trajectory_facts(tr[keep], gap_factor=7)["gaps"] == []
    assert f["rate_hz"] == pytest.approx(94 / 9.9)
    assert f["path_length_m"] == pytest.approx(np.linalg.norm(np.diff(tr[keep].positions, axis=0), axis=1).sum())


def _real_tum_files(real_dir):
    pats = ["euroc_vio/**/*.txt", "quest_head_trajectory/data/experiments/linked_tum_paper_manual/**/*.txt"]
    return sorted(f for p in pats for f in glob.glob(os.path.join(real_dir, p), recursive=True))


def test_traj_json_equals_evo_on_real_files(real_dir, capsys):
    from evo.tools import file_interface
    from rosbags.rosbag1 import Reader

    files = _real_tum_files(real_dir)
    bags = sorted(glob.glob(os.path.join(real_dir, "quest_head_trajectory/data/experiments/*/tcp_bags/*.bag")))
    if not files:
        pytest.skip(f"no TUM files under {real_dir}")
    assert main(["traj", *files, *bags, "--json"]) == 0
    out = [json.loads(line) for line in capsys.readouterr().out.splitlines()]
    assert len(out) == len(files) + len(bags)
    evo = [file_interface.read_tum_trajectory_file(f) for f in files]
    for b in bags:
        with Reader(b) as r:
            evo.append(file_interface.read_bag_trajectory(r, "/my_ur5e/endeffpos"))
    for f, e, path in zip(out, evo, files + bags):
        assert list(f) == FACT_KEYS, path
        assert f["n"] == e.num_poses, path
        assert f["duration_s"] == pytest.approx(e.timestamps[-1] - e.timestamps[0], rel=0, abs=1e-9), path
        assert f["path_length_m"] == pytest.approx(e.path_length, rel=1e-12), path
        assert f["t_start"] == e.timestamps[0] and f["t_end"] == e.timestamps[-1], path


# --------------------------------------------------------------------------- conversion
def _same_poses(a, b, *, times=True, time_tol=0.0):
    assert len(a) == len(b)
    np.testing.assert_allclose(a.poses(), b.poses(), rtol=0, atol=1e-12)
    if times:
        np.testing.assert_allclose(a.timestamps, b.timestamps, rtol=0, atol=time_tol)


def _convert(capsys, src, fmt, out):
    assert main(["traj", str(src), "--convert", fmt, "--out", str(out)]) == 0
    capsys.readouterr()
    return next(p for p in out.iterdir() if p.stem == os.path.splitext(os.path.basename(src))[0])


def test_convert_round_trips(tmp_path, capsys):
    tr = _traj(200)
    src = io.write_tum(tmp_path / "run.tum", tr)
    orig = io.read(src)
    chain = {}
    prev = src
    for k, fmt in enumerate(["euroc", "bag", "tum", "kitti", "tum"]):
        prev = _convert(capsys, prev, fmt, tmp_path / f"step{k}_{fmt}")
        chain[f"{k}{fmt}"] = io.read(prev)
    # TUM -> EuRoC -> bag -> TUM: poses bit-exact (repr floats, float64 messages); times are
    # rounded to integer ns, then back to float64 s (whose spacing at 1.7e9 s is 2.4e-7 s)
    tol = 0.5e-9 + np.spacing(np.abs(orig.timestamps).max())
    for key in ("0euroc", "1bag", "2tum"):
        _same_poses(orig, chain[key], time_tol=tol)
        np.testing.assert_array_equal(chain[key].positions, orig.positions)
    # -> KITTI -> TUM: the poses survive (rotation matrix <-> quaternion, 1e-12), time becomes the index
    _same_poses(orig, chain["4tum"], times=False)
    np.testing.assert_array_equal(chain["4tum"].timestamps, np.arange(len(orig)))


def test_convert_times_to_the_nanosecond(tmp_path, capsys):
    t = 1700000000 + np.array([0, 123456789, 223456790, 999999999]) * 1e-9
    tr = _traj(4).replace(timestamps=t)
    src = io.write_euroc_gt(tmp_path / "e.csv", tr)
    ns = [ln.split(",")[0] for ln in open(src).read().splitlines()[1:]]
    back = io.read(_convert(capsys, _convert(capsys, src, "bag", tmp_path / "b"), "euroc", tmp_path / "c"))
    assert [ln.split(",")[0] for ln in open(tmp_path / "c" / "e.csv").read().splitlines()[1:]] == ns
    np.testing.assert_array_equal(back.positions, tr.positions)


def test_write_bag_ros2_and_refuses_overwrite(tmp_path):
    tr = _traj(50, name="head set")
    p = io.write_bag(tmp_path / "ros2bag", tr)
    back = io.read(p)
    assert back.meta["topic"] == "/head_set"
    np.testing.assert_array_equal(back.positions, tr.positions)
    with pytest.raises(XrlabError, match=r"ros2bag exists; a bag is not overwritten, remove it or choose another name"):
        io.write_bag(p, tr)


# --------------------------------------------------------------------------- /tf and PointStamped
def _tf_msg(ts, stamp_ns, parent, child, T):
    M = ts.types
    q = Rotation.from_matrix(T[:3, :3]).as_quat()
    return M["geometry_msgs/msg/TransformStamped"](
        header=M["std_msgs/msg/Header"](stamp=M["builtin_interfaces/msg/Time"](sec=stamp_ns // 10**9,
                                                                                nanosec=stamp_ns % 10**9),
                                        frame_id=parent),
        child_frame_id=child,
        transform=M["geometry_msgs/msg/Transform"](
            translation=M["geometry_msgs/msg/Vector3"](x=T[0, 3], y=T[1, 3], z=T[2, 3]),
            rotation=M["geometry_msgs/msg/Quaternion"](x=q[0], y=q[1], z=q[2], w=q[3])))


def _pose(rotvec, t):
    T = np.eye(4)
    T[:3, :3] = Rotation.from_rotvec(rotvec).as_matrix()
    T[:3, 3] = t
    return T


@pytest.fixture
def tf_bag(tmp_path):
    """A ROS 2 bag: /tf world->a and a->b at 20 Hz (one message holds both), /tf_static b->cam,
    and /marker (PointStamped)."""
    from rosbags.rosbag2 import Writer
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS2_HUMBLE)
    TF = ts.types["tf2_msgs/msg/TFMessage"]
    stamps = 1_700_000_000 * 10**9 + np.arange(40) * 50_000_000
    Twa = [_pose([0, 0, 0.05 * k], [0.1 * k, 0.02 * k, 1.0]) for k in range(40)]
    Tab = [_pose([0.02 * k, -0.01 * k, 0], [0.3, -0.1 * np.sin(k / 5), 0.05]) for k in range(40)]
    Tbc = _pose([0.1, 0.2, 0.3], [0.01, 0.02, 0.03])
    path = tmp_path / "tf_bag"
    with Writer(path, version=8) as w:
        c = w.add_connection("/tf", "tf2_msgs/msg/TFMessage", typestore=ts)
        cs = w.add_connection("/tf_static", "tf2_msgs/msg/TFMessage", typestore=ts)
        w.write(cs, int(stamps[0]), ts.serialize_cdr(TF(transforms=[_tf_msg(ts, int(stamps[0]), "b", "cam", Tbc)]),
                                                     "tf2_msgs/msg/TFMessage"))
        for k, s in enumerate(stamps):
            msg = TF(transforms=[_tf_msg(ts, int(s), "/world", "a", Twa[k]), _tf_msg(ts, int(s), "a", "b", Tab[k])])
            w.write(c, int(s), ts.serialize_cdr(msg, "tf2_msgs/msg/TFMessage"))
        # a late duplicate of stamp 5 with other values: refused, the first one is kept
        late = TF(transforms=[_tf_msg(ts, int(stamps[5]), "world", "a", _pose([0, 0, 1], [9, 9, 9]))])
        w.write(c, int(stamps[-1]) + 1, ts.serialize_cdr(late, "tf2_msgs/msg/TFMessage"))
        p = w.add_connection("/marker", "geometry_msgs/msg/PointStamped", typestore=ts)
        M = ts.types
        for k, s in enumerate(stamps[:5]):
            pt = M["geometry_msgs/msg/PointStamped"](
                header=M["std_msgs/msg/Header"](stamp=M["builtin_interfaces/msg/Time"](sec=int(s) // 10**9,
                                                                                        nanosec=int(s) % 10**9),
                                                frame_id="world"),
                point=M["geometry_msgs/msg/Point"](x=float(k), y=2.0, z=3.0))
            w.write(p, int(s), ts.serialize_cdr(pt, "geometry_msgs/msg/PointStamped"))
    t = (stamps // 10**9).astype(float) + (stamps % 10**9) * 1e-9  # sec + nanosec * 1e-9, as evo
    return path, t, np.array(Twa), np.array(Tab), Tbc


def test_tf_chain_equals_the_poses_written(tf_bag):
    path, t, Twa, Tab, Tbc = tf_bag
    wb, rep = io.read_with_report(path, parent_frame="world", child_frame="b")
    assert len(wb) == 40 and rep.refused == {"duplicate_timestamp": 1}
    rep.check()  # every pose and refused transform counted once
    np.testing.assert_allclose(wb.timestamps, t, rtol=0, atol=1e-9)
    np.testing.assert_allclose(wb.poses(), Twa @ Tab, rtol=0, atol=1e-12)
    # one edge, the static one chained on, and an inverted chain (b seen from world's child a)
    np.testing.assert_allclose(io.read(path, parent_frame="world", child_frame="a").poses(), Twa, atol=1e-12)
    np.testing.assert_allclose(io.read(path, parent_frame="world", child_frame="cam").poses(), Twa @ Tab @ Tbc,
                               atol=1e-12)
    np.testing.assert_allclose(io.read(path, parent_frame="b", child_frame="world").poses(),
                               np.linalg.inv(Twa @ Tab), atol=1e-12)
    assert wb.name == "world->b" and wb.meta["parent_frame"] == "world"


def test_tf_errors_name_the_fix(tf_bag):
    path = tf_bag[0]
    with pytest.raises(FormatError, match="no frame 'map'.*frames: a, b, cam, world"):
        io.read(path, parent_frame="map", child_frame="b")
    with pytest.raises(FormatError, match="transform tree"):
        io.read(path, topic="/tf")


def test_point_stamped(tf_bag):
    tr = io.read(tf_bag[0], topic="/marker")
    np.testing.assert_array_equal(tr.positions[:, 0], np.arange(5.0))
    np.testing.assert_array_equal(tr.orientations, np.tile([0, 0, 0, 1.0], (5, 1)))
    assert tr.meta["position_only"] is True


def test_traj_reads_tf_from_the_cli(tf_bag, capsys):
    assert main(["traj", str(tf_bag[0]), "--tf", "world,b", "--json"]) == 0
    f = json.loads(capsys.readouterr().out)
    assert f["n"] == 40 and f["name"] == "world->b"
    assert main(["traj", str(tf_bag[0]), "--topic", "/marker", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["n"] == 5


# --------------------------------------------------------------------------- figures
def _check(fig, colorbar):
    assert isinstance(fig, Figure)
    axes = [ax for ax in fig.axes if ax.get_label() != "<colorbar>"]
    for ax in axes:
        if ax.has_data():
            assert ax.get_ylabel(), f"unlabelled y axis in {ax.get_title()!r}"
            assert "(" in ax.get_ylabel(), f"no unit on {ax.get_ylabel()!r}"
    assert any("(s)" in ax.get_xlabel() or "(m)" in ax.get_xlabel() or ax.get_xlabel() == "run" for ax in axes)
    legends = [ax.get_legend() for ax in axes if ax.get_legend() is not None]
    assert legends and all(len(lg.get_texts()) > 0 for lg in legends)
    cbars = [ax for ax in fig.axes if ax.get_label() == "<colorbar>"]
    if colorbar:
        assert cbars and all(cb.get_ylabel() for cb in cbars), "no labelled colour bar"
    assert fig._suptitle is not None or any(ax.get_title() for ax in axes)
    return fig


@pytest.mark.parametrize("kind", ["ape", "rpe"])
def test_error_figure(kind):
    from xrlab.core.metrics import ape, rpe

    ref = _traj(200)
    est = ref.replace(positions=ref.positions + np.linspace(0, 0.05, 200)[:, None], name="est")
    res = ape(ref, est) if kind == "ape" else rpe(ref, est, delta=0.2, delta_unit="m")
    fig = _check(trajplots.error_figure(ref, est, res, bounds=(0, 0.1)), colorbar=True)
    cb = next(ax for ax in fig.axes if ax.get_label() == "<colorbar>")
    assert cb.get_ylim() == (0.0, 0.1) and cb.get_ylabel() == f"{kind.upper()} (m)"


def test_trajectories_and_results_figures():
    ref = _traj(100, name="ref")
    _check(trajplots.trajectories_figure([_traj(100, name="a", seed=1), _traj(90, name="b", seed=2)], ref=ref),
           colorbar=False)
    for kind in ("box", "violin"):
        fig = _check(trajplots.results_figure([("a", np.random.default_rng(0).random(50)), ("b", np.ones(5))],
                                              kind=kind, bounds=(0, 2), ylabel="APE (m)"), colorbar=False)
        assert fig.axes[0].get_ylim() == (0.0, 2.0)


def test_save_plot_options_write_pngs(tmp_path, capsys):
    ref, est = _traj(300, name="gt"), _traj(300, name="est", seed=5)
    a, b = io.write_tum(tmp_path / "gt.tum", ref), io.write_tum(tmp_path / "est.tum", est)
    assert main(["ape", str(a), str(b), "--align", "se3", "--save-plot", str(tmp_path / "ape.png"),
                 "--plot-bounds", "0,0.01", "--save-results", str(tmp_path / "ape.zip")]) == 0
    assert main(["rpe", str(a), str(b), "--save-plot", str(tmp_path / "rpe.png")]) == 0
    assert main(["traj", str(b), "--ref", str(a), "--align", "sim3", "--save-plot", str(tmp_path / "traj.png")]) == 0
    assert main(["res", str(tmp_path / "ape.zip"), "--save-plot", str(tmp_path / "res.png")]) == 0
    capsys.readouterr()
    for name in ("ape", "rpe", "traj", "res"):
        png = tmp_path / f"{name}.png"
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 20_000, name


# --------------------------------------------------------------------------- bad options
def _files(tmp_path):
    tr = _traj(50)
    return str(io.write_tum(tmp_path / "a.tum", tr)), str(io.write_tum(tmp_path / "b.tum", tr))


BAD = [
    (["ape", "{a}", "{b}", "--save-results", "{tmp}/r.json"], "must end in .zip"),
    (["ape", "{a}", "{b}", "--save-plot", "{tmp}/p.jpg"], "must end in .png"),
    (["rpe", "{a}", "{b}", "--save-plot", "{tmp}/p.png", "--plot-bounds", "1"], "MIN,MAX"),
    (["rpe", "{a}", "{b}", "--save-plot", "{tmp}/p.png", "--plot-bounds", "2,1"], "MIN < MAX"),
    (["ape", "{a}", "{b}", "--plot-bounds", "0,1"], "give --save-plot"),
    (["res", "{a}"], "not a zip"),
    (["res", "{tmp}/none.zip"], "no such file"),
    (["res", "{zip}", "--plot-bounds", "0,1"], "give --save-plot"),
    (["res", "{zip}", "--plot", "bar"], "invalid choice"),
    (["traj", "{a}", "--convert", "tum"], "needs --out"),
    (["traj", "{a}", "--out", "{tmp}/o"], "give --convert"),
    (["traj", "{a}", "--convert", "ply", "--out", "{tmp}/o"], "invalid choice"),
    (["traj", "{a}", "--align", "se3"], "give --ref"),
    (["traj", "{a}", "--gap-factor", "-1"], "positive"),
    (["traj", "{a}", "--tf", "world"], "PARENT,CHILD"),
    (["traj", "{a}", "--tf", "world,b"], "is for bags"),
    (["traj", "{a}", "--topic", "/pose"], "is for bags"),
    (["traj", "{tmp}/missing.tum"], "not found"),
    (["traj", "{a}", "--convert", "tum", "--out", "{a}"], "is a file"),
]


@pytest.mark.parametrize("argv,message", BAD, ids=[" ".join(a[:1] + a[3:] if len(a) > 3 else a) for a, _ in BAD])
def test_bad_options_exit_2_with_one_message(tmp_path, capsys, argv, message):
    from xrlab.io.evo_results import save_results
    from xrlab.core.metrics import ape

    a, b = _files(tmp_path)
    ta = io.read(a)
    z = save_results(tmp_path / "ok.zip", ape(ta, ta.replace(positions=ta.positions + 0.01)), ref=ta, est=ta)
    argv = [s.format(a=a, b=b, tmp=tmp_path, zip=z) for s in argv]
    try:
        code = main(argv)
    except SystemExit as e:  # argparse's own errors
        code = e.code
    err = capsys.readouterr().err
    assert code == 2, err
    assert message in err
    assert "Traceback" not in err
    assert err.count("error:") == 1, err
