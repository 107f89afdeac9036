"""The extended-hysteresis characteristic of Section 2.1 and the exact path of an input.

Command::

    python -m hyst_vsc_ros.plotting.loop --out loop.png [--signal sine|decaying|none|FILE.csv]
        [--preset section5|backlash|deadzone] [--m_r X --c_t Y ...] [--box] [--force]

writes a PNG of the loop (the six lines r, l, t, b, s, i, solid on their segments and
thin dashed beyond, the corners P1..P4, optionally the worst-case corner intervals of the
Section 5 uncertainty box) with the path the actuator traces under the input, and
prints the path of the file.  An existing file is only replaced with ``--force``.

The drawn path is exact: between two samples the input moves monotonically and the output
of eqs. (4)-(6) is piecewise linear in v, with kinks only where the inner line of slope
m_b / m_t meets a boundary line (v_u, v_g, v_d, v_h) or where the boundary changes line
(the corners).  :func:`exact_path` inserts those abscissas, so straight segments between
the returned points are the true path.
"""

from __future__ import annotations

import argparse
import math
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ..core.hysteresis import (
    PARAM_NAMES,
    SEGMENTS,
    ExtendedHysteresis,
    HysteresisError,
    HysteresisParams,
)
from ..core.uncertainty import UncertaintyBox, UncertaintyError

__all__ = [
    "PRESETS",
    "SEGMENT_COLORS",
    "exact_path",
    "main",
    "make_signal",
    "plot_characteristic",
    "plot_path",
    "read_signal_csv",
]

#: Colour of each line (the same as the segment colours of ``plotting.figures``).
SEGMENT_COLORS: dict[str, str] = {
    "i": "tab:purple", "b": "tab:blue", "r": "tab:green",
    "s": "tab:olive", "t": "tab:red", "l": "tab:orange",
}

#: Parameter sets of ``--preset``.  The backlash uses a small c_t = -c_b so that the flat
#: top and bottom are visible; the model equals a play operator while |u| < 1.5.
PRESETS: dict[str, HysteresisParams] = {
    "section5": HysteresisParams.section5(),
    "backlash": HysteresisParams.backlash(1.0, -0.5, 0.5, u_max=1.5),
    "deadzone": HysteresisParams.dead_zone(m_s=1.0, m_i=1.5, c_l=-0.5, c_r=0.5),
}

_CORNER_OFFSETS = {"P1": (-16, 6), "P2": (8, -14), "P3": (8, -4), "P4": (-20, -12)}


# ---------------------------------------------------------------------- geometry helpers
def _g(x: float) -> str:
    return f"{x:.4g}"


def _affine(m: float, c: float) -> str:
    """'m v + c' written compactly."""
    if m == 0.0:
        return _g(c)
    head = "v" if m == 1.0 else f"{_g(m)} v"
    if c == 0.0:
        return head
    return f"{head} {'-' if c < 0 else '+'} {_g(abs(c))}"


def line_label(params: HysteresisParams, segment: str) -> str:
    """Legend text of one line of eq. (3) with the numbers of ``params``."""
    p = params
    if segment in ("r", "l"):
        m, c = getattr(p, f"m_{segment}"), getattr(p, f"c_{segment}")
        inner = "v" if c == 0 else f"v {'-' if c > 0 else '+'} {_g(abs(c))}"
        return f"{segment}: u = {_g(m)} ({inner})"
    m, c = p.slope_offset(segment)
    return f"{segment}: u = {_affine(m, c)}"


def _segment_points(p: HysteresisParams, segment: str, v_lo: float, v_hi: float):
    """End points of the part of a line that belongs to the characteristic."""
    c = p.corners()
    if segment == "i":
        return (min(v_lo, p.v4), p.line("i", min(v_lo, p.v4))), c["P4"]
    if segment == "s":
        return c["P3"], (max(v_hi, p.v3), p.line("s", max(v_hi, p.v3)))
    return {"b": (c["P4"], c["P2"]), "r": (c["P2"], c["P3"]),
            "t": (c["P1"], c["P3"]), "l": (c["P4"], c["P1"])}[segment]


def default_v_range(params: HysteresisParams,
                    box: UncertaintyBox | None = None) -> tuple[float, float]:
    """The loop with a margin of 35 % of its width (and the box's worst corners)."""
    lo, hi = params.v4, params.v3
    if box is not None:
        bounds = box.corner_bounds()
        lo = min(lo, min(b[0] for b in bounds.values()))
        hi = max(hi, max(b[1] for b in bounds.values()))
    width = hi - lo
    pad = 0.35 * width if width > 1e-9 else 0.5
    return lo - pad, hi + pad


# ---------------------------------------------------------------------- drawing
def plot_characteristic(params: HysteresisParams, ax: Any = None,
                        v_range: tuple[float, float] | None = None,
                        box: UncertaintyBox | None = None, *, legend: bool = True) -> Any:
    """Draw the characteristic of ``params`` on ``ax`` (a new figure if None); return ax.

    Each of the six lines of eq. (3) is solid and labelled on its segment of the loop
    (s and i from the corners to the ends of ``v_range``) and continues as a thin dashed
    line (``axline``: it does not change the axis limits).  The corners P1..P4 are marked.
    With ``box`` the worst-case corner abscissas [v̲_j, v̄_j] of the uncertainty box are
    drawn as horizontal bars through the nominal corners.
    """
    if ax is None:
        import matplotlib.pyplot as plt

        _, ax = plt.subplots(figsize=(8, 6), layout="constrained")
        ax.set_title("Extended hysteresis characteristic (Section 2.1)")
    p = params
    v_lo, v_hi = default_v_range(p, box) if v_range is None else v_range
    for seg in SEGMENTS:
        color = SEGMENT_COLORS[seg]
        m, _ = p.slope_offset(seg)
        (va, ua), (vb, ub) = _segment_points(p, seg, v_lo, v_hi)
        # anchored on the segment: axline adds its anchor point to the data limits
        ax.axline((va, ua), slope=m, color=color, lw=0.8, ls=(0, (5, 4)), alpha=0.45,
                  zorder=1)
        ax.plot([va, vb], [ua, ub], color=color, lw=3.2, solid_capstyle="round",
                label=line_label(p, seg), zorder=2)
    corners = p.corners()
    ax.scatter([x[0] for x in corners.values()], [x[1] for x in corners.values()],
               s=30, color="black", zorder=5, label="corners P1..P4")
    for name, (v, u) in corners.items():
        ax.annotate(name, (v, u), xytext=_CORNER_OFFSETS[name], textcoords="offset points",
                    fontsize=10, fontweight="bold", zorder=6)
    if box is not None:
        n = box.nominal
        bounds = box.corner_bounds()
        for k, name in enumerate(("v1", "v2", "v3", "v4")):
            lo, hi = bounds[name]
            v_hat, u_hat = getattr(n, name), getattr(n, "u" + name[1])
            ax.errorbar([v_hat], [u_hat], xerr=[[v_hat - lo], [hi - v_hat]], fmt="none",
                        ecolor="0.25", elinewidth=6, alpha=0.3, capsize=5, capthick=1.5,
                        zorder=3, label="worst-case corner range (box)" if k == 0 else None)
    ax.axhline(0.0, color="0.6", lw=0.6, zorder=0)
    ax.axvline(0.0, color="0.6", lw=0.6, zorder=0)
    if not ax.get_xlabel():
        ax.set_xlabel("v (actuator input)")
    if not ax.get_ylabel():
        ax.set_ylabel("u (actuator output)")
    ax.grid(True, alpha=0.3)
    ax.margins(0.04)
    if legend:
        ax.legend(loc="upper left", fontsize=8, framealpha=0.9)
    return ax


def _breakpoints(p: HysteresisParams, v0: float, u0: float, v: float) -> list[float]:
    """Abscissas strictly between v0 and v where the path of the move may have a kink."""
    if v == v0:
        return []
    cands = [p.v1, p.v2, p.v3, p.v4]
    if p.v4 < v0 < p.v3:
        # inner line u = m v + c0: rising m = m_b (c0 = c_u), falling m = m_t (c0 = c_d);
        # it leaves at v_u (r) or v_g (t) when rising, v_d (l) or v_h (b) when falling
        m = p.m_b if v > v0 else p.m_t
        c0 = u0 - m * v0
        cands.append((p.m_r * p.c_r + c0) / (p.m_r - m))  # meets r
        cands.append((p.m_l * p.c_l + c0) / (p.m_l - m))  # meets l
        if m != p.m_t:
            cands.append((p.c_t - c0) / (m - p.m_t))  # meets t
        if m != p.m_b:
            cands.append((c0 - p.c_b) / (p.m_b - m))  # meets b (v_h, sign corrected)
    lo, hi = min(v0, v), max(v0, v)
    inside = sorted({x for x in cands if lo < x < hi and math.isfinite(x)})
    return inside if v > v0 else inside[::-1]


def exact_path(params: HysteresisParams, v_signal: Sequence[float] | np.ndarray,
               v0: float | None = None, u0: float | None = None, *,
               project: bool = False) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Vertices (v, u) of the exact path and the sample index k of each vertex.

    The actuator starts at (v0, u0) (default: the first sample and the midpoint of
    Sigma_B there; ``project`` as in :class:`ExtendedHysteresis`) and moves to each sample
    in turn.  Index 0 is the initial state; the vertices of move k carry index k.
    """
    vs = np.asarray(v_signal, dtype=float).ravel()
    if vs.size == 0:
        raise ValueError("the input signal is empty")
    act = ExtendedHysteresis(params, v0=float(vs[0]) if v0 is None else v0, u0=u0,
                             project=project)
    pv, pu, pk = [act.v], [act.u], [0]
    for k, v in enumerate(vs.tolist(), start=1):
        if not math.isfinite(v):
            raise HysteresisError(f"sample {k} of the input signal is not finite: {v}")
        for b in _breakpoints(params, act.v, act.u, v):
            pu.append(act.step(b))
            pv.append(b)
            pk.append(k)
        pu.append(act.step(v))
        pv.append(v)
        pk.append(k)
    return np.array(pv), np.array(pu), np.array(pk)


def plot_path(params: HysteresisParams, v_signal: Sequence[float] | np.ndarray, ax: Any = None,
              v0: float | None = None, u0: float | None = None, *, project: bool = False,
              cmap: str | None = "viridis", color: str = "black", label: str = "path",
              colorbar: bool = True) -> tuple[np.ndarray, np.ndarray]:
    """Draw the exact path of the actuator under ``v_signal``; return its vertices (v, u).

    With ``cmap`` the path is coloured by sample index (and a colour bar is added when
    ``colorbar``); otherwise it is drawn in ``color``.  Start and end are marked.
    """
    if ax is None:
        import matplotlib.pyplot as plt

        _, ax = plt.subplots(figsize=(8, 6), layout="constrained")
    pv, pu, pk = exact_path(params, v_signal, v0, u0, project=project)
    if cmap is None or len(pv) < 2:
        ax.plot(pv, pu, color=color, lw=1.3, label=label, zorder=4)
    else:
        from matplotlib.collections import LineCollection

        pts = np.column_stack([pv, pu])
        segs = np.stack([pts[:-1], pts[1:]], axis=1)
        lc = LineCollection(segs, cmap=cmap, linewidths=1.3, zorder=4, label=label)
        lc.set_array(pk[1:].astype(float))
        ax.add_collection(lc, autolim=True)
        ax.autoscale_view()
        if colorbar:
            ax.figure.colorbar(lc, ax=ax, label="input sample k", pad=0.01)
    ax.plot([pv[0]], [pu[0]], marker="o", ms=7, mfc="white", mec="black", ls="none",
            zorder=6, label="start")
    ax.plot([pv[-1]], [pu[-1]], marker="s", ms=6, color="black", ls="none", zorder=6,
            label="end")
    return pv, pu


# ---------------------------------------------------------------------- signals
def make_signal(kind: str, params: HysteresisParams, samples: int = 400,
                cycles: float | None = None) -> np.ndarray:
    """A test input centred on the loop whose first swing passes both corners P3, P4.

    ``sine``: constant amplitude (2 cycles by default); ``decaying``: the amplitude falls
    to 1/12 over 6 cycles, so that the path shows nested inner loops.
    """
    center = 0.5 * (params.v3 + params.v4)
    amp = 1.5 * max(0.5 * (params.v3 - params.v4), 0.25)
    if kind == "sine":
        t = np.linspace(0.0, 2.0 if cycles is None else cycles, samples)
        return center + amp * np.sin(2.0 * np.pi * t)
    if kind == "decaying":
        n = 6.0 if cycles is None else cycles
        t = np.linspace(0.0, n, samples)
        return center + amp * np.exp(-t * math.log(12.0) / n) * np.sin(2.0 * np.pi * t)
    raise ValueError(f"unknown signal {kind!r}; expected sine, decaying or a CSV file")


def read_signal_csv(path: str | Path) -> np.ndarray:
    """Input samples from a CSV file: the last column of each row (e.g. ``t,v`` or ``v``).

    Blank lines and ``#`` comments are skipped, as are header rows before the first
    number.
    """
    values: list[float] = []
    for n, raw in enumerate(Path(path).read_text().splitlines(), start=1):
        line = raw.split("#", 1)[0].strip()
        if not line:
            continue
        field = line.replace(";", ",").replace("\t", ",").split(",")[-1].strip()
        try:
            values.append(float(field))
        except ValueError:
            if values:
                raise ValueError(f"{path}:{n}: not a number: {field!r}") from None
    if not values:
        raise ValueError(f"{path}: no input samples found")
    return np.array(values)


# ---------------------------------------------------------------------- command
def _parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(
        prog="python -m hyst_vsc_ros.plotting.loop",
        description="Draw the extended-hysteresis loop (Section 2.1) and the exact path "
                    "of an input signal to a PNG file.")
    ap.add_argument("--out", required=True, help="PNG file to write")
    ap.add_argument("--force", action="store_true", help="overwrite an existing file")
    ap.add_argument("--preset", choices=sorted(PRESETS), default="section5",
                    help="parameter set (default section5: m_s = m_i = 1)")
    ap.add_argument("--signal", default="decaying",
                    help="sine, decaying (default), none, or a CSV file of samples")
    ap.add_argument("--samples", type=int, default=400, help="samples of sine/decaying")
    ap.add_argument("--cycles", type=float, default=None, help="cycles of sine/decaying")
    ap.add_argument("--v0", type=float, default=None, help="initial input (default: 1st sample)")
    ap.add_argument("--u0", type=float, default=None,
                    help="initial output (default: middle of Sigma_B; projected onto it)")
    ap.add_argument("--box", action="store_true",
                    help="draw the worst-case corner ranges of the uncertainty box")
    ap.add_argument("--rel-m", type=float, default=0.15, help="box: relative bound on m_j")
    ap.add_argument("--rel-c", type=float, default=0.35, help="box: relative bound on c_j")
    ap.add_argument("--no-inset", action="store_true", help="omit the v_k, u_k inset")
    ap.add_argument("--title", default=None)
    ap.add_argument("--dpi", type=int, default=130)
    group = ap.add_argument_group("parameter overrides (applied to the preset)")
    for name in PARAM_NAMES:
        group.add_argument(f"--{name}", type=float, default=None, metavar="X")
    return ap


def _time_inset(ax: Any, params: HysteresisParams, signal: np.ndarray,
                v0: float | None, u0: float | None) -> None:
    """Small panel (lower right, where a loop has no points) with v_k and u_k."""
    act = ExtendedHysteresis(params, v0=float(signal[0]) if v0 is None else v0, u0=u0,
                             project=True)
    u = act.run(signal)
    inset = ax.inset_axes((0.63, 0.05, 0.35, 0.25))
    k = np.arange(1, len(signal) + 1)
    inset.plot(k, signal, color="0.2", lw=1.0, label="v_k")
    inset.plot(k, u, color="tab:red", lw=1.0, label="u_k")
    inset.set_xlabel("sample k", fontsize=7, labelpad=1)
    inset.tick_params(labelsize=6)
    inset.grid(True, alpha=0.3)
    inset.legend(fontsize=6, loc="upper right", ncols=2, framealpha=0.8)
    inset.patch.set_alpha(0.92)


def _fail(message: str, code: int) -> int:
    print(f"plot-loop: error: {message}", file=sys.stderr)
    return code


def main(argv: Sequence[str] | None = None) -> int:
    """Command line entry point; returns the exit code (0 ok, 1 file exists, 2 bad input)."""
    args = _parser().parse_args(None if argv is None else list(argv))
    out = Path(args.out)
    if out.exists() and not args.force:
        return _fail(f"{out} exists; pass --force to overwrite it", 1)
    if out.suffix.lower() != ".png":
        return _fail(f"--out must name a .png file, got {out}", 2)
    overrides = {k: getattr(args, k) for k in PARAM_NAMES if getattr(args, k) is not None}
    try:
        params = PRESETS[args.preset].replace(**overrides)
    except HysteresisError as exc:
        return _fail(f"invalid hysteresis parameters: {exc}", 2)
    signal: np.ndarray | None
    try:
        if args.signal == "none":
            signal = None
        elif args.signal in ("sine", "decaying"):
            if args.samples < 2:
                return _fail("--samples must be >= 2", 2)
            signal = make_signal(args.signal, params, args.samples, args.cycles)
        else:
            signal = read_signal_csv(args.signal)
    except (OSError, ValueError) as exc:
        return _fail(str(exc), 2)
    box = None
    if args.box:
        try:
            box = UncertaintyBox.relative(params, args.rel_m, args.rel_c)
        except UncertaintyError as exc:
            return _fail(f"invalid uncertainty box: {exc}", 2)

    import matplotlib

    matplotlib.use("Agg")  # a file is written: no display needed
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(9.5, 7.0), layout="constrained")
    try:
        v_range = default_v_range(params, box)
        if signal is not None:
            v_range = (min(v_range[0], float(signal.min())), max(v_range[1], float(signal.max())))
        plot_characteristic(params, ax, v_range=v_range, box=box, legend=False)
        if signal is not None:
            try:
                plot_path(params, signal, ax, v0=args.v0, u0=args.u0, project=True,
                          label=f"path ({args.signal if len(args.signal) < 20 else 'CSV'})")
            except HysteresisError as exc:
                return _fail(str(exc), 2)
            if not args.no_inset:
                _time_inset(ax, params, signal, args.v0, args.u0)
        source = "" if signal is None else f", {len(signal)} samples of a {args.signal} input"
        if signal is not None and args.signal not in ("sine", "decaying"):
            source = f", {len(signal)} samples from {Path(args.signal).name}"
        preset = args.preset + (" (modified)" if overrides else "")
        title = args.title or f"Extended hysteresis — {preset}{source}"
        values = ", ".join(f"{k}={getattr(params, k):.4g}" for k in PARAM_NAMES)
        ax.set_title(f"{title}\n{values}", fontsize=10)
        ax.legend(loc="upper left", fontsize=8, framealpha=0.9)
        out.parent.mkdir(parents=True, exist_ok=True)
        fig.savefig(out, dpi=args.dpi)
    finally:
        plt.close(fig)
    print(out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
