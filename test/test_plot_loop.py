"""The loop plot: ``hyst-vsc plot-loop`` writes a PNG (never over an existing file without
--force, exit 2 then), and the drawn path is the exact path of the actuator."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from matplotlib.figure import Figure

from hyst_vsc_ros.cli import main as cli
from hyst_vsc_ros.commands.plot_loop import read_signal_csv
from hyst_vsc_ros.core.hysteresis import ExtendedHysteresis, HysteresisParams
from hyst_vsc_ros.core.hysteresis_path import exact_path, make_signal
from hyst_vsc_ros.core.uncertainty import UncertaintyBox
from hyst_vsc_ros.plotting import plot_characteristic, plot_path

REPO = Path(__file__).resolve().parents[1]
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def _run(*args: str) -> subprocess.CompletedProcess:
    env = dict(os.environ, PYTHONPATH=str(REPO) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    env.pop("DISPLAY", None)
    return subprocess.run([sys.executable, "-m", "hyst_vsc_ros.cli", "plot-loop", *args],
                          capture_output=True, text=True, env=env, cwd=REPO, timeout=120)


def plot_loop(args: list[str]) -> int:
    """``hyst-vsc plot-loop ARGS`` in this process; its exit code."""
    return cli(["plot-loop", *args])


def _is_png(path: Path) -> bool:
    data = path.read_bytes()
    return data[:8] == PNG_MAGIC and len(data) > 20_000


# ---------------------------------------------------------------- the command
def test_command_writes_png_and_prints_its_path(tmp_path):
    out = tmp_path / "sub" / "loop.png"
    res = _run("--out", str(out), "--signal", "decaying", "--box")
    assert res.returncode == 0, res.stderr
    assert res.stdout.strip() == str(out)
    assert _is_png(out)
    assert "RuntimeWarning" not in res.stderr  # -m of a lazily imported package module


def test_command_refuses_to_overwrite_without_force(tmp_path):
    out = tmp_path / "loop.png"
    out.write_bytes(b"keep me")
    res = _run("--out", str(out), "--signal", "sine")
    assert res.returncode == 2
    assert "exists" in res.stderr and "--force" in res.stderr
    assert out.read_bytes() == b"keep me"
    res = _run("--out", str(out), "--signal", "sine", "--force")
    assert res.returncode == 0, res.stderr
    assert _is_png(out)


@pytest.mark.parametrize("preset", ["section5", "backlash", "deadzone"])
def test_presets_in_process(tmp_path, preset, capsys):
    out = tmp_path / f"{preset}.png"
    assert plot_loop(["--out", str(out), "--preset", preset, "--samples", "120"]) == 0
    assert capsys.readouterr().out.strip() == str(out)
    assert _is_png(out)


def test_csv_signal_and_overrides(tmp_path):
    csv = tmp_path / "v.csv"
    t = np.linspace(0.0, 3.0, 90)
    rows = ["t,v"] + [f"{a:.4f},{b:.6f}" for a, b in zip(t, 1.8 * np.sin(2 * t), strict=True)]
    csv.write_text("\n".join(rows) + "\n")
    out = tmp_path / "csv.png"
    assert plot_loop(["--out", str(out), "--signal", str(csv), "--m_t", "0.3", "--m_b", "0.9",
                 "--no-inset"]) == 0
    assert _is_png(out)
    np.testing.assert_allclose(read_signal_csv(csv), np.round(1.8 * np.sin(2 * t), 6))


def test_bad_inputs_exit_2_with_a_message(tmp_path, capsys):
    out = tmp_path / "x.png"
    assert plot_loop(["--out", str(out), "--m_s", "0"]) == 2
    assert "m_s must be > 0" in capsys.readouterr().err
    assert plot_loop(["--out", str(out), "--signal", str(tmp_path / "missing.csv")]) == 2
    bad = tmp_path / "bad.csv"
    bad.write_text("v\n1.0\noops\n")
    assert plot_loop(["--out", str(out), "--signal", str(bad)]) == 2
    assert "not a number" in capsys.readouterr().err
    assert plot_loop(["--out", str(tmp_path / "x.jpg")]) == 2
    assert not out.exists()


# ---------------------------------------------------------------- the drawing functions
def _params():
    return [HysteresisParams.section5(), HysteresisParams.section5().replace(m_t=0.4, m_b=0.9),
            HysteresisParams.backlash(1.0, -0.5, 0.5, u_max=1.5),
            HysteresisParams.dead_zone(1.0, 1.5, -0.5, 0.5)]


@pytest.mark.parametrize("p", _params())
def test_plot_characteristic_draws_six_labelled_lines_and_corners(p):
    ax = Figure().add_subplot()
    box = UncertaintyBox.relative(p)
    assert plot_characteristic(p, ax=ax, box=box) is ax
    solid = [ln for ln in ax.get_lines() if ln.get_label()[:2] in {"r:", "l:", "t:", "b:",
                                                                   "s:", "i:"}]
    assert sorted(ln.get_label()[0] for ln in solid) == sorted("rltbsi")
    ends = {ln.get_label()[0]: np.column_stack(ln.get_data()) for ln in solid}
    c = p.corners()
    np.testing.assert_allclose(ends["b"], [c["P4"], c["P2"]])
    np.testing.assert_allclose(ends["r"], [c["P2"], c["P3"]])
    np.testing.assert_allclose(ends["t"], [c["P1"], c["P3"]])
    np.testing.assert_allclose(ends["l"], [c["P4"], c["P1"]])
    np.testing.assert_allclose(ends["s"][0], c["P3"])
    np.testing.assert_allclose(ends["i"][1], c["P4"])
    texts = sorted(t.get_text() for t in ax.texts)
    assert texts == ["P1", "P2", "P3", "P4"]
    legend = [t.get_text() for t in ax.get_legend().get_texts()]
    assert "worst-case corner range (box)" in legend
    assert ax.get_xlabel().startswith("v") and ax.get_ylabel().startswith("u")
    # the dashed extensions must not blow up the view: limits stay near the loop
    lo, hi = ax.get_ylim()
    u_all = [x[1] for x in c.values()]
    span = max(u_all) - min(u_all) + 1.0
    assert hi - lo < 10 * span


@pytest.mark.parametrize("p", _params())
@pytest.mark.parametrize("kind", ["sine", "decaying"])
def test_exact_path_is_piecewise_linear_between_vertices(p, kind):
    vs = make_signal(kind, p, samples=150)
    pv, pu, pk = exact_path(p, vs)
    # at the samples: the plain actuator output
    ref = ExtendedHysteresis(p, v0=vs[0])
    u_samples = ref.run(vs)
    last = np.r_[np.flatnonzero(np.diff(pk)), len(pk) - 1][1:]  # last vertex of each move
    np.testing.assert_allclose(pu[last], u_samples, atol=1e-12)
    np.testing.assert_allclose(pv[last], vs)
    # between consecutive vertices the true path is the straight segment
    state = ExtendedHysteresis(p, v0=pv[0], u0=pu[0])
    for j in range(1, len(pv)):
        probe = ExtendedHysteresis(p, v0=state.v, u0=state.u)
        for f in (0.25, 0.5, 0.75):
            vm = pv[j - 1] + f * (pv[j] - pv[j - 1])
            um = pu[j - 1] + f * (pu[j] - pu[j - 1])
            assert probe.step(vm) == pytest.approx(um, abs=1e-9)
        state = ExtendedHysteresis(p, v0=pv[j], u0=pu[j])
        # monotone within a move: the vertices are ordered in v
        if pk[j] == pk[j - 1] and j >= 2 and pk[j - 1] == pk[j - 2]:
            assert (pv[j] - pv[j - 1]) * (pv[j - 1] - pv[j - 2]) >= 0


def test_exact_path_inserts_the_kinks():
    p = HysteresisParams.section5()
    # from an interior point, one rising move beyond P3: kinks at v_u (meets r) and v3
    v0, u0 = 0.0, 0.0
    pv, pu, _ = exact_path(p, [2.0], v0=v0, u0=u0)
    v_u = (5.0 * 1.0 + u0 - 0.5 * v0) / (5.0 - 0.5)
    assert pv[0] == v0 and pv[-1] == 2.0
    # vertices: start, corner abscissa v2 (no kink there: still on the inner line), v_u, v3
    np.testing.assert_allclose(pv, [v0, p.v2, v_u, p.v3, 2.0], rtol=0, atol=1e-12)
    np.testing.assert_allclose(pu, [u0, 0.5 * p.v2, 5.0 * (v_u - 1.0), p.u3, p.line("s", 2.0)],
                               atol=1e-12)
    assert exact_path(p, [0.0], v0=0.0, u0=0.0)[0].tolist() == [0.0, 0.0]
    with pytest.raises(ValueError, match="empty"):
        exact_path(p, [])


def test_plot_path_returns_vertices_and_draws_them():
    p = HysteresisParams.section5()
    fig = Figure()
    ax = fig.add_subplot()
    plot_characteristic(p, ax=ax, legend=False)
    vs = make_signal("decaying", p, samples=80)
    pv, pu = plot_path(p, vs, ax)
    ref_v, ref_u, _ = exact_path(p, vs)
    np.testing.assert_array_equal(pv, ref_v)
    np.testing.assert_array_equal(pu, ref_u)
    (lc,) = ax.collections[-1:]
    assert len(lc.get_segments()) == len(pv) - 1
    ax2 = Figure().add_subplot()
    pv2, _ = plot_path(p, vs, ax2, cmap=None)
    assert len(pv2) == len(pv) and ax2.get_lines()[0].get_label() == "path"
