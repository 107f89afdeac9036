"""Every figure of the package is readable: each axis says its quantity and unit, and no
legend covers data.

The check measures with matplotlib's own boxes after a draw: ``legend.get_window_extent``
against the data of every axes in display coordinates (line vertices sampled every
2 pixels, scatter offsets, bars and heat maps), each clipped to its axes.  It is written
here on its own, not with the placement helper of ``plotting.style`` it checks.
"""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from helpers import copy_layout
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.collections import PathCollection, QuadMesh
from matplotlib.figure import Figure
from matplotlib.lines import AxLine

from hyst_vsc_ros.offline import Run
from hyst_vsc_ros.plotting import figures
from hyst_vsc_ros.plotting.certify import certificate_figure_object
from hyst_vsc_ros.plotting.design_map import design_map_figure_object
from hyst_vsc_ros.studies.certify import Certificate, Group, Plan
from hyst_vsc_ros.studies.design_map import DesignMap


# ---------------------------------------------------------------------- the checks
def _render(fig: Figure) -> None:
    FigureCanvasAgg(fig).draw()


def _is_inset(ax: Axes, fig: Figure) -> bool:
    return any(ax in other.child_axes for other in fig.get_axes())


def _is_colorbar(ax: Axes) -> bool:
    return hasattr(ax, "_colorbar")


def unlabelled_axes(fig: Figure) -> list[str]:
    """Main axes without an x or y label, colour bars without a label (insets repeat
    their parent's quantities and are exempt)."""
    bad = []
    for ax in fig.get_axes():
        if not ax.get_visible() or _is_inset(ax, fig):
            continue
        if _is_colorbar(ax):
            label = ax.get_ylabel() or ax.get_xlabel()
            if not label:
                bad.append(f"colour bar of {ax}")
            continue
        for which, text in (("x", ax.get_xlabel()), ("y", ax.get_ylabel())):
            if not text.strip():
                bad.append(f"{which} axis of '{ax.get_title()}'")
            elif which == "y" and "[" not in text:
                bad.append(f"y axis of '{ax.get_title()}' has no unit: {text!r}")
    return bad


def _sample(xy: np.ndarray) -> np.ndarray:
    xy = xy[np.all(np.isfinite(xy), axis=1)]
    if len(xy) < 2:
        return xy
    out = [xy[:1]]
    for a, b in itertools.pairwise(xy):
        n = int(max(1, math.ceil(np.hypot(*(b - a)) / 2.0)))
        out.append(a + (b - a) * (np.arange(1, n + 1) / n)[:, None])
    return np.vstack(out)


def _data_in(ax: Axes, box) -> int:
    """Data of ``ax`` (points and boxes, clipped to the axes) inside ``box``."""
    clip = ax.bbox
    pts = []
    for line in ax.get_lines():
        if isinstance(line, AxLine) or not line.get_visible():
            continue
        xy = line.get_transform().transform(np.asarray(line.get_xydata(), float))
        pts.append(_sample(xy) if line.get_linestyle() not in ("None", " ", "") else xy)
    rects = [p.get_window_extent() for p in ax.patches]
    for coll in ax.collections:
        if isinstance(coll, PathCollection) and len(coll.get_offsets()):
            pts.append(coll.get_offset_transform().transform(np.asarray(coll.get_offsets())))
        elif isinstance(coll, QuadMesh):
            rects.append(coll.get_window_extent())
    n = 0
    if pts:
        p = np.vstack(pts)
        inside_ax = ((p[:, 0] >= clip.x0) & (p[:, 0] <= clip.x1) & (p[:, 1] >= clip.y0)
                     & (p[:, 1] <= clip.y1))
        inside = ((p[:, 0] > box.x0 + 1) & (p[:, 0] < box.x1 - 1) & (p[:, 1] > box.y0 + 1)
                  & (p[:, 1] < box.y1 - 1))
        n += int(np.sum(inside_ax & inside))
    for r in rects:
        x0, x1 = max(r.x0, clip.x0, box.x0 + 1), min(r.x1, clip.x1, box.x1 - 1)
        y0, y1 = max(r.y0, clip.y0, box.y0 + 1), min(r.y1, clip.y1, box.y1 - 1)
        n += int(x1 > x0 and y1 > y0)
    return n


def legends_over_data(fig: Figure) -> list[str]:
    """Each legend (of an axes or of the figure) that covers data of any axes."""
    _render(fig)
    legends = [ax.get_legend() for ax in fig.get_axes() if ax.get_legend()] + fig.legends
    bad = []
    for leg in legends:
        box = leg.get_window_extent()
        hits = sum(_data_in(ax, box) for ax in fig.get_axes() if ax.get_visible())
        if hits:
            bad.append(f"legend {[t.get_text() for t in leg.get_texts()][:2]} covers "
                       f"{hits} data points")
    return bad


def assert_readable(fig: Figure) -> None:
    _render(fig)
    assert unlabelled_axes(fig) == []
    assert legends_over_data(fig) == []
    assert [ax for ax in fig.get_axes() if ax.get_legend() or fig.legends], "no legend at all"


# ---------------------------------------------------------------------- the checks work
def test_the_checks_see_a_legend_over_data_and_a_missing_label():
    fig = Figure(figsize=(4, 3))
    ax = fig.subplots()
    t = np.linspace(0, 1, 200)
    ax.plot(t, np.ones_like(t), label="flat")  # a line across the whole axes
    ax.legend(loc="center")
    ax.set_xlabel("t [s]")
    assert legends_over_data(fig)
    assert unlabelled_axes(fig) == ["y axis of ''"]
    ax.set_ylabel("x1 [rad]")
    ax.get_legend().set_loc("upper right")
    ax.set_ylim(0, 3)  # the line now runs in the lower third
    assert legends_over_data(fig) == [] and unlabelled_axes(fig) == []


# ---------------------------------------------------------------------- the figures
@pytest.fixture(scope="module")
def fig3_runs():
    run = Run.from_file("config/fig3.yaml", {})
    with_bl = run.simulate(1.5)
    without = Run.from_file("config/fig3.yaml", {"epsilon": 0.0}).simulate(1.5)
    return run, with_bl, without


def test_four_panel_is_readable_and_marks_reference_settling_and_layer(fig3_runs):
    run, res, _ = fig3_runs
    marks = figures.Marks(x_ref=0.0, epsilon=0.05, lam=7.0)
    fig = figures.four_panel_figure(res, run.true_hysteresis(), "Fig. 3", marks=marks)
    assert_readable(fig)
    texts = [t.get_text() for leg in [*fig.legends, *(a.get_legend() for a in fig.axes
                                                      if a.get_legend())]
             for t in leg.get_texts()]
    assert any(t.startswith("x_ref = 0") for t in texts)
    assert any(t.startswith("settled at") for t in texts)
    assert any("boundary layer |s| ≤ ε = 0.05" in t for t in texts)
    assert any(t.startswith("blend: inside |s| < ε") for t in texts)  # the code explained
    # (b): the steady state fills the axis, the -160 spike is in the inset
    ax_b = next(a for a in fig.axes if a.get_title().startswith("(b)"))
    lo, hi = ax_b.get_ylim()
    late = res.v[res.t > 1.0]
    assert lo <= late.min() and late.max() <= hi and hi - lo < 0.1 * np.ptp(res.v)
    (inset,) = ax_b.child_axes
    assert inset.get_ylim()[0] <= res.v.min()


def test_fig4_draws_the_boundary_layer_run_over_the_switching_run(fig3_runs):
    run, with_bl, without = fig3_runs
    fig = figures.compare_boundary_layer_figure(
        with_bl, without, run.true_hysteresis(), labels=("ε = 0.05", "ε = 0"))
    assert_readable(fig)
    ax_b = next(a for a in fig.axes if a.get_title().startswith("(b)"))
    lines = {ln.get_label(): ln for ln in ax_b.get_lines()}
    assert lines["ε = 0.05"].get_zorder() > lines["ε = 0"].get_zorder()
    assert lines["ε = 0.05"].get_linewidth() > lines["ε = 0"].get_linewidth()


def test_comparison_labels_runs_and_shows_a_zero_difference_as_zero(fig3_runs):
    _, res, _ = fig3_runs
    d = res.to_dict()
    fig = figures.compare_runs_figure(d, d, labels=("runs/a/log (offline, fig3.yaml)",
                                                    "runs/b/log (ros, --set law=lemma)"))
    assert_readable(fig)
    (leg,) = fig.legends
    assert [t.get_text() for t in leg.get_texts()] == [
        "A: runs/a/log (offline, fig3.yaml)", "B: runs/b/log (ros, --set law=lemma)"]
    diff = [a for a in fig.axes if "B - A" in a.get_title()]
    assert len(diff) == 2
    for ax in diff:
        assert ax.get_ylim() == (-1.0, 1.0)
        assert any("= 0 at every" in t.get_text() for t in ax.texts)


def test_sweep_summary_has_units_and_a_count_axis():
    rng = np.random.default_rng(1)
    runs = [{"settling_time": 0.6 + 0.01 * rng.standard_normal(),
             "final_error": 0.004 + 1e-3 * rng.random(), "interior_fraction": rng.random(),
             "total_variation": 390 + 20 * rng.standard_normal()} for _ in range(60)]
    runs.append({"settling_time": math.inf, "final_error": 0.1, "interior_fraction": 0.5,
                 "total_variation": 400.0})
    fig = figures.montecarlo_summary_figure(runs, "sweep")
    assert_readable(fig)
    for ax in fig.axes:
        assert ax.get_ylabel() == "runs [count]"
        labels = [t for t in ax.get_xticklabels() if t.get_text()]
        boxes = [t.get_window_extent() for t in labels]
        assert not any(a.overlaps(b) for a, b in itertools.pairwise(boxes))
    assert "1 not finite" in fig.axes[0].get_title()
    assert fig.axes[1].get_xlabel() == "final error |x1(T) - x_ref| [rad]"
    msd = figures.montecarlo_summary_figure(runs, plant="mass_spring_damper")
    assert msd.axes[1].get_xlabel() == "final error |x1(T) - x_ref| [m]"
    assert msd.axes[3].get_xlabel().endswith("[N]")


def _design_map(diverged: bool) -> DesignMap:
    lam, eps = np.array([2.0, 6.0, 10.0]), np.array([0.0, 0.1])
    shape = (len(eps), len(lam))
    settle = np.full(shape, 0.6)
    settle[1, 0] = math.inf  # bounded, not settled
    values = {"final_error": np.full(shape, 1e-3) * (1 + np.arange(3)),
              "settling_time": settle,
              "chattering": np.full(shape, 300.0) * (1 + np.arange(3))[::-1],
              "control_effort": np.full(shape, 10.0)}
    div = np.zeros(shape, dtype=bool)
    if diverged:
        div[0, 2] = True
        for k in values:
            values[k] = values[k].copy()
            values[k][0, 2] = math.inf
    return DesignMap("theorem", lam, eps, values, 1, 3.0, 0.02, 1.0, div)


def test_design_map_tells_slow_from_diverged():
    fig = design_map_figure_object(_design_map(diverged=True))
    assert_readable(fig)
    texts = [t.get_text() for t in fig.legends[0].get_texts()]
    assert "inf: bounded but not settled within the run" in texts
    assert "inf: diverged" in texts
    quiet = design_map_figure_object(_design_map(diverged=False))
    assert "inf: diverged" not in [t.get_text() for t in quiet.legends[0].get_texts()]
    width, _height = fig.get_size_inches()
    assert width <= 10.5  # printed at A4 width, 10 pt text stays >= 8 pt


def test_certificate_is_a_grid_readable_at_a4_width():
    t = np.linspace(0, 3, 301)
    e = np.exp(-3 * t)
    worst = [{"t": t, "e": e * (1 + 0.1 * k), "v": 20 + e, "u": 18 + e, "source": "vertex",
              "x0": (1.0, 0.0), "x_ref": 0.5, "score": 1.0} for k in range(3)]
    groups = {}
    for law, method in (("theorem", "bound"), ("theorem", "bank"), ("lemma", "bound"),
                        ("lemma", "bank"), ("smc", ""), ("pd", "")):
        g = Group(law, method, n=70, n_success=70 if law != "pd" else 30,
                  worst_runs=worst, t=t, envelope=e * 1.5)
        groups[g.label] = g
    cert = Certificate(Plan([], "oa3", ["a"] * 13, 32, 0, 2), groups, [], 3.0, 0.02, 1.0,
                       "batch")
    fig = certificate_figure_object(cert)
    assert_readable(fig)
    assert fig.get_size_inches()[0] <= 10.5
    assert sum(ax.get_visible() for ax in fig.axes) == 12  # 2 rows of 3 groups, 2 panels


def test_resim_plot_is_labelled(tmp_path):
    from hyst_vsc_ros.commands.resim_output import plot
    from hyst_vsc_ros.studies.resim import Comparison

    t = np.linspace(0, 1, 101)
    comp = Comparison("v", t, np.sin(t), np.sin(t))
    captured = {}
    import hyst_vsc_ros.plotting.style as style

    original = style.save
    style.save = lambda fig, out: captured.setdefault("fig", fig) and original(fig, out)
    try:
        plot({"mode": "controller", "log": "runs/x/log", "series": {"v": comp}},
             tmp_path / "r.png")
    finally:
        style.save = original
    fig = captured["fig"]
    assert_readable(fig)
    assert "state used" in fig.axes[0].get_xlabel()
    assert any("= 0 at every step" in t.get_text() for t in fig.axes[1].texts)
    assert (tmp_path / "r.png").stat().st_size > 10_000


def test_resim_controller_runs_on_the_states_clock_not_the_log_clock(tmp_path):
    """A sim-mode ROS run is logged on the wall clock, slower than simulated time: the
    re-simulation is drawn against the stamps of the states (the transient where the
    offline run has it), not against when the recorder wrote the rows."""
    from hyst_vsc_ros.cli import main as cli
    from hyst_vsc_ros.io.bag import BagWriter, open_bag
    from hyst_vsc_ros.studies.resim import resim_controller

    assert cli(["simulate", "config/fig3.yaml", "--duration", "0.1", "--out",
                str(tmp_path / "run"), "--no-report"]) == 0
    src = open_bag(tmp_path / "run" / "log")
    slow = tmp_path / "slow"
    with BagWriter(slow) as bag:  # every row logged 5 times later than its sim stamp
        copy_layout(src, bag)
        for item in src.messages(raw=True):
            bag.write(item.topic, bytes(item.message), 5 * item.log_time_ns,
                      5 * item.log_time_ns)
    (t_state,) = [np.array([m.message.data[0] for m in src.messages(
        ["/controller/diagnostics"])])]
    t = resim_controller(slow)["series"]["v"].t
    np.testing.assert_allclose(t, t_state - t_state[0], atol=1e-12)
    assert t[-1] == pytest.approx(0.1, abs=2e-3)  # not 0.5 s of log time


def test_report_names_runs_and_overrides_in_labels_and_titles(tmp_path, monkeypatch):
    """A --set override is in the run's label and in the titles; ROS/offline is said."""
    from hyst_vsc_ros.cli import main as cli
    from hyst_vsc_ros.commands import report as report_cmd

    for name, sets in (("a", []), ("b", ["--set", "law=lemma"])):
        assert cli(["simulate", "config/fig3.yaml", "--duration", "0.2", "--out",
                    str(tmp_path / name), "--no-report", *sets]) == 0
    seen = {}
    monkeypatch.setattr(figures, "compare_runs",
                        lambda a, b, png, **kw: seen.setdefault("compare", kw))
    monkeypatch.setattr(figures, "four_panel",
                        lambda run, params, png, **kw: seen.setdefault("report", kw))
    report_cmd.compare(tmp_path / "a" / "log", tmp_path / "b" / "log", tmp_path / "c")
    report_cmd.report(tmp_path / "b" / "log", tmp_path / "r")
    kw = seen["compare"]
    # simulate --duration is an override of experiment.duration, and is named as one
    dur = "--set experiment.duration=0.2"
    assert kw["labels"] == (f"{tmp_path / 'a' / 'log'} (offline, fig3.yaml, {dur})",
                            f"{tmp_path / 'b' / 'log'} (offline, fig3.yaml, "
                            f"--set law=lemma {dur})")
    assert kw["title"] == f"comparison of two runs (A: {dur}; B: --set law=lemma {dur})"
    assert seen["report"]["title"].endswith(f"--set law=lemma {dur}")
    assert seen["report"]["marks"].epsilon == 0.05 and seen["report"]["marks"].lam == 7.0
