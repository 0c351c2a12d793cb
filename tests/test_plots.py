"""Every figure function runs on small synthetic frames and gives a labelled Figure with a legend."""

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402
import pytest  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402

from xrlab.analysis import paper
from xrlab import plots  # noqa: E402
from xrlab.errors import XrlabError  # noqa: E402


@pytest.fixture(autouse=True)
def _close_figures():
    yield
    plt.close("all")


def _check(fig):
    assert isinstance(fig, Figure)
    axes = [ax for ax in fig.axes if ax.get_label() != "<colorbar>"]
    assert axes
    for ax in axes:
        if ax.has_data():  # its own label, or a y-axis shared with a labelled one (a panel row)
            shared = [a for a in ax.get_shared_y_axes().get_siblings(ax) if a.get_ylabel()]
            assert ax.get_ylabel() or ax.get_xlabel() or shared or fig._supylabel is not None, \
                f"unlabelled axes {ax.get_title()!r}"
    assert any(ax.get_xlabel() for ax in axes) and any(ax.get_ylabel() for ax in axes)
    legends = list(fig.legends) + [ax.get_legend() for ax in axes if ax.get_legend() is not None]
    assert legends, "no legend"
    assert any(len(lg.get_texts()) > 0 for lg in legends)
    assert fig._suptitle is not None or any(ax.get_title() for ax in axes)
    return fig


def _run_frame(scale=1.1, value="value_cm"):
    df = paper.per_scenario_table()
    df = df.assign(value_cm=df.value_cm * scale)
    if value == "value_m":
        df = df.assign(value_m=df.value_cm / 100).drop(columns="value_cm")
    return df


def test_scenario_bars_with_paper_markers_and_errors():
    df = _run_frame().assign(std_cm=0.1)
    fig = _check(plots.scenario_bars(df, "APE", error="std_cm", paper=True))
    assert len(fig.axes) == 8
    assert "paper" in [t.get_text() for t in fig.legends[0].get_texts()]
    assert all(ax.get_ylabel() == "mean APE (cm)" for ax in fig.axes[::4])


def test_scenario_bars_reads_metres_and_a_subset():
    df = _run_frame(value="value_m")
    df = df[df.device.isin(["AVP", "MQ3"]) & df.motion.isin(["Rotate"]) & (df.pace_bpm == 50)]
    fig = _check(plots.scenario_bars(df, "RPE"))
    ax = fig.axes[0]
    heights = sorted(p.get_height() for p in ax.patches)
    want = sorted(v * 1.1 for v in paper.per_scenario_table().query(
        "device in ['AVP', 'MQ3'] and motion == 'Rotate' and pace_bpm == 50 and metric == 'RPE'").value_cm)
    assert heights == pytest.approx(want, rel=1e-12)   # value_m was converted back to cm


def test_scenario_bars_refuses_bad_input():
    with pytest.raises(XrlabError, match="missing column"):
        plots.scenario_bars(pd.DataFrame({"device": ["AVP"]}))
    with pytest.raises(XrlabError, match="no rows with metric"):
        plots.scenario_bars(_run_frame(), "ATE")


def test_overall_comparison_from_per_scenario_rows():
    fig = _check(plots.overall_comparison(_run_frame(scale=1.0)))
    assert len(fig.axes) == 2
    ratios = [t.get_text() for t in fig.axes[0].texts]
    assert len(ratios) == 6 and all(r.startswith("×") for r in ratios)


def test_correlation_bars_with_ci():
    rng = np.random.default_rng(0)
    rows = []
    for dev in ["AVP", "MQ3", "XR2U"]:
        for feat, _, _, sign in paper.CORRELATION_FEATURES:
            r = sign * rng.uniform(0, 0.4)
            rows.append({"device": dev, "feature": feat, "r": r, "ci_low": r - 0.05, "ci_high": r + 0.05})
    fig = _check(plots.correlation_bars(pd.DataFrame(rows)))
    ax = fig.axes[0]
    assert [t.get_text() for t in ax.get_xticklabels()][:2] == ["Brightness", "Contrast"]
    assert len(ax.texts) == 11   # paper signs


def test_agreement_scatter_reports_r2_and_drops_nan_visibly():
    rng = np.random.default_rng(1)
    x = rng.uniform(0.5, 2.0, 60)
    y = 0.9 * x + rng.normal(0, 0.05, 60)
    x[3] = np.nan
    labels = np.repeat(["Rotate", "Shift", "Inspect", "Patrol"], 15)
    fig = _check(plots.agreement_scatter(x, y, labels, metric="RPE", paper_r2=0.830))
    texts = [t.get_text() for t in fig.axes[0].get_legend().get_texts()]
    assert any("R² = " in t and "fit" in t for t in texts)
    assert any("identity" in t for t in texts)
    assert "1 non-finite" in fig.axes[0].get_title()
    assert "paper R² = 0.830" in fig.axes[0].get_title()
    with pytest.raises(XrlabError):
        plots.agreement_scatter([1.0], [1.0])


def test_agreement_r2_definitions():
    x = np.array([1.0, 2.0, 3.0, 4.0])
    st = plots._agreement(x, 2 * x)
    assert st["r2_fit"] == pytest.approx(1.0)
    assert st["slope"] == pytest.approx(2.0)
    assert st["r2_identity"] < 0       # y = 2x is a perfect line but a bad estimate of x
    assert plots._agreement(x, x)["r2_identity"] == pytest.approx(1.0)


def test_bland_altman():
    rng = np.random.default_rng(2)
    a = rng.uniform(1, 3, 40)
    b = a + 0.2 + rng.normal(0, 0.1, 40)
    fig = _check(plots.bland_altman_plot(a, b))
    texts = " ".join(t.get_text() for t in fig.axes[0].get_legend().get_texts())
    assert "bias +0.2" in texts and "95 % limits" in texts


def test_trajectory_error_plot_top_view():
    t = np.linspace(0, 2 * np.pi, 200)
    pos = np.c_[np.cos(t), np.sin(t), 1.6 + 0.01 * np.sin(5 * t)]   # walking in x-y, z up
    err = 0.01 + 0.005 * np.sin(t)
    err[::7] = np.nan
    fig = _check(plots.trajectory_error_plot(pos, err, reference=pos + 0.01, metric="APE"))
    ax = fig.axes[0]
    assert (ax.get_xlabel(), ax.get_ylabel()) == ("x (m)", "y (m)")
    cbar = [a for a in fig.axes if a is not ax][0]
    assert cbar.get_ylabel() == "APE (cm)"
    # frame-driven plane: a y-up convention is drawn in x-z
    fig2 = plots.trajectory_error_plot(pos[:, [0, 2, 1]], err, frame="unity")
    assert (fig2.axes[0].get_xlabel(), fig2.axes[0].get_ylabel()) == ("x (m)", "z (m)")
    with pytest.raises(XrlabError, match="errors for"):
        plots.trajectory_error_plot(pos, err[:-1])


def test_trajectory_error_plot_accepts_a_trajectory():
    from xrlab.core.trajectory import Trajectory

    n = 50
    t = np.arange(n) * 0.01
    pos = np.c_[np.linspace(0, 1, n), np.zeros(n), np.linspace(0, 0.5, n)]
    q = np.tile([0.0, 0.0, 0.0, 1.0], (n, 1))
    traj = Trajectory(t, pos, q, name="MQ3", frame="arkit")
    fig = _check(plots.trajectory_error_plot(traj, np.full(n, 0.02)))
    assert fig.axes[0].get_ylabel() == "z (m)"
    assert "MQ3" in fig.axes[0].get_title()


def test_tolerance_plot_uses_the_paper_thresholds():
    fig = _check(plots.tolerance_plot(paper.overall_cm()))
    ax = fig.axes[0]
    ys = sorted(line.get_ydata()[0] for line in ax.get_lines())
    assert ys == pytest.approx([0.32, 1.56])
    texts = [t.get_text() for t in fig.legends[0].get_texts()]
    assert "AR tolerance 3.2 mm" in texts and "VR tolerance 15.6 mm" in texts


def test_savefig(tmp_path):
    fig = plots.tolerance_plot(paper.overall_cm())
    out = plots.savefig(fig, tmp_path / "sub" / "tol")
    assert out == tmp_path / "sub" / "tol.png"
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    with pytest.raises(XrlabError):
        plots.savefig(fig, tmp_path / "x.pdf")
