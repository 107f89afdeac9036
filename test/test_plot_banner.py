"""A warning banner covers nothing: it takes a band of its own above the title and the
panels, which keep their size below it.

Measured with matplotlib's own boxes after a draw (window extents in pixels), for the
figures that carry banners in use: the four panels of ``report``, the comparison, the
certificate, the design map and a fixed layout (the identification figures').
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.transforms import Bbox

from hyst_vsc_ros.offline import Run
from hyst_vsc_ros.plotting import figures
from hyst_vsc_ros.plotting.certify import certificate_figure_object
from hyst_vsc_ros.plotting.design_map import design_map_figure_object
from hyst_vsc_ros.studies.certify import Certificate, Group, Plan
from hyst_vsc_ros.studies.design_map import MAP_METRICS, DesignMap

LONG = ("INCOMPLETE run: the log spans 2 s of the 5 s planned (plant experiment.duration): "
        "3 s (60 %) missing; the run ended: interrupted (Ctrl-C at t = 2.0 s); metrics "
        "cover only the part that exists\nDEGRADED run: wall mode: 2.3 % missed periods "
        "(23 of 1000; > 1 %)")


@pytest.fixture(scope="module")
def run_and_result():
    run = Run.from_file("config/fig3.yaml", {})
    return run, run.simulate(0.5)


def _builders(run, res):
    d = res.to_dict()
    return {
        "four_panel": lambda banner: figures.four_panel_figure(
            res, run.true_hysteresis(), "ros run: runs/x/log", banner=banner),
        "compare": lambda banner: figures.compare_runs_figure(
            d, d, labels=("A", "B"), title="comparison of two runs", banner=banner),
    }


def _drawn(fig: Figure) -> Figure:
    FigureCanvasAgg(fig).draw()
    return fig


def _red_texts(fig: Figure) -> list:
    return [t for t in fig.texts if t.get_color() == "red"]


def _overlap(a: Bbox, b: Bbox) -> bool:
    return a.x0 < b.x1 and b.x0 < a.x1 and a.y0 < b.y1 and b.y0 < a.y1


@pytest.mark.parametrize("name", ["four_panel", "compare"])
def test_the_banner_has_a_band_of_its_own_above_title_and_panels(run_and_result, name):
    build = _builders(*run_and_result)[name]
    plain, warned = _drawn(build("")), _drawn(build(LONG))
    assert _red_texts(plain) == []
    (banner,) = _red_texts(warned)
    renderer = warned.canvas.get_renderer()
    box = banner.get_bbox_patch().get_window_extent(renderer)
    page = warned.bbox
    assert page.x0 <= box.x0 and box.x1 <= page.x1 and box.y1 <= page.y1  # all of it shown
    title = warned._suptitle.get_window_extent(renderer)
    assert not _overlap(box, title) and title.y1 <= box.y0  # the title under the band
    for ax in warned.get_axes():
        if ax.get_visible():
            panel = ax.get_tightbbox(renderer)  # with its title, labels and ticks
            assert not _overlap(box, panel), ax.get_title()
            assert not _overlap(title, panel), ax.get_title()
    # the long sentence is wrapped to the page, not cut: every word is in the box
    assert banner.get_text().split() == LONG.split()
    # the panels keep their height (the figure grew by the band)
    assert warned.get_figheight() > plain.get_figheight()
    for a, b in zip(plain.get_axes(), warned.get_axes(), strict=True):
        ha = a.get_position().height * plain.get_figheight()
        hb = b.get_position().height * warned.get_figheight()
        assert hb == pytest.approx(ha, rel=0.08), a.get_title()


def test_a_figure_without_a_title_gets_the_band_too():
    fig = figures.style.new_figure(3.0)
    ax = fig.subplots()
    ax.plot([0, 1], [0, 1])
    figures.add_banner(fig, "u NOT SHOWN: commands and actuator states cannot be paired")
    _drawn(fig)
    (banner,) = _red_texts(fig)
    renderer = fig.canvas.get_renderer()
    assert not _overlap(banner.get_bbox_patch().get_window_extent(renderer),
                        ax.get_tightbbox(renderer))


def test_a_fixed_layout_moves_its_panels_under_the_band():
    fig = Figure(figsize=(8.0, 4.0))
    grid = fig.add_gridspec(1, 2, top=0.88, bottom=0.12)
    axes = [fig.add_subplot(grid[0, k]) for k in range(2)]
    for ax in axes:
        ax.plot([0, 1], [0, 1])
        ax.set_title("a panel")
    fig.suptitle("the identified actuator")
    heights = [ax.get_position().height * 4.0 for ax in axes]
    figures.add_banner(fig, "the residuals exceed 2 delta at 14 samples")
    _drawn(fig)
    (banner,) = _red_texts(fig)
    renderer = fig.canvas.get_renderer()
    box = banner.get_bbox_patch().get_window_extent(renderer)
    title = fig._suptitle.get_window_extent(renderer)
    assert title.y1 <= box.y0
    for ax, h in zip(axes, heights, strict=True):
        assert not _overlap(box, ax.get_tightbbox(renderer))
        assert not _overlap(title, ax.get_tightbbox(renderer))
        assert ax.get_position().height * fig.get_figheight() == pytest.approx(h)


def test_a_design_map_with_diverged_points_says_how_many_above_the_map():
    lam, eps = np.array([2.0, 6.0, 10.0]), np.array([0.0, 0.1])
    shape = (len(eps), len(lam))
    values = {k: np.full(shape, 1.0) for k in MAP_METRICS}
    div = np.zeros(shape, dtype=bool)
    div[0, 2] = div[1, 2] = True
    for k in values:
        values[k][div] = math.inf
    fig = _drawn(design_map_figure_object(DesignMap("theorem", lam, eps, values, 1, 3.0,
                                                    0.02, 1.0, div)))
    (banner,) = _red_texts(fig)
    assert banner.get_text() == "DIVERGED at 2 of 6 grid points"
    renderer = fig.canvas.get_renderer()
    box = banner.get_bbox_patch().get_window_extent(renderer)
    assert all(not _overlap(box, ax.get_tightbbox(renderer)) for ax in fig.axes
               if ax.get_visible())
    div[:] = False
    quiet = _drawn(design_map_figure_object(DesignMap("theorem", lam, eps, values, 1, 3.0,
                                                      0.02, 1.0, div)))
    assert _red_texts(quiet) == []


def test_a_certificate_with_a_failed_sliding_law_names_it_above_the_grid():
    t = np.linspace(0, 3, 301)
    e = np.exp(-3 * t)
    worst = [{"t": t, "e": e, "v": 20 + e, "u": 18 + e, "source": "vertex",
              "x0": (1.0, 0.0), "x_ref": 0.5, "score": 1.0}]

    def cert(theorem_ok: int) -> Certificate:
        groups = {}
        for law, ok in (("theorem", theorem_ok), ("pd", 30)):  # a PD failure is no alarm
            g = Group(law, "bound" if law == "theorem" else "", n=70, n_success=ok,
                      worst_runs=worst, t=t, envelope=e * 1.5)
            groups[g.label] = g
        return Certificate(Plan([], "oa3", ["a"] * 13, 32, 0, 2), groups, [], 3.0, 0.02,
                           1.0, "batch")

    fig = _drawn(certificate_figure_object(cert(67)))
    (banner,) = _red_texts(fig)
    assert banner.get_text().startswith("FAILURES of the paper's laws: ")
    assert "(3/70)" in banner.get_text() and "theorem" in banner.get_text()
    assert "pd" not in banner.get_text()
    renderer = fig.canvas.get_renderer()
    box = banner.get_bbox_patch().get_window_extent(renderer)
    assert all(not _overlap(box, ax.get_tightbbox(renderer)) for ax in fig.axes
               if ax.get_visible())
    assert _red_texts(_drawn(certificate_figure_object(cert(70)))) == []
