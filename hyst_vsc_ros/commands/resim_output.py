"""Output of ``hyst-vsc resim``: the table, ``resim.json`` and the optional plot."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from ._common import json_text

__all__ = ["check_existing", "compare", "plot", "write_json"]


def compare(result: dict[str, Any]) -> str:
    """The table printed by :func:`main`."""
    lines = [f"resim --{result['mode']} {result['log']} ({result['kind'] or '?'} log"
             + (f", source {result['source']}" if "source" in result else "")
             + (", from the first recorded state" if result.get("initial_state") ==
                "recorded" else "")
             + (f", edits {_edits(result['edits'])}" if result.get("edits") else "") + ")"]
    head = (f"{'quantity':<9} {'steps':>7} {'max|diff|':>11} {'rms':>11} {'mean':>11} "
            f"{'differ':>8} {'first at':>10}")
    lines.append(head)
    for name, s in result["comparisons"].items():
        first = "-" if s["first_differing_step"] is None else (
            f"{s['first_differing_time']:.4f}s")
        if name == "segment":  # codes: only whether they agree is meaningful
            numbers = f"{'-':>11} {'-':>11} {'-':>11}"
        else:
            numbers = (f"{s['max_abs_diff']:>11.4g} {s['rms_diff']:>11.4g} "
                       f"{s['mean_diff']:>11.4g}")
        lines.append(f"{name:<9} {s['steps']:>7d} {numbers} {s['differing_steps']:>8d} "
                     f"{first:>10}")
    return "\n".join(lines)


def _edits(edits: dict[str, Any]) -> str:
    return ", ".join(f"{k}={v}" for k, v in edits.items())


def _old(path: Path) -> dict[str, Any] | None:
    try:
        old = json.loads(path.read_text())
    except (OSError, ValueError):
        return None
    return old if isinstance(old, dict) else None


def check_existing(path: Path, log: str, mode: str, force: bool) -> None:
    """Refuse (FileExistsError) to replace, without ``force``, a ``resim.json`` of
    another log or one that holds a result of ``mode`` already (adding the other mode
    of the same log replaces nothing)."""
    if force or not path.exists():
        return
    old = _old(path)
    if old is None or old.get("log") != str(log):
        raise FileExistsError(f"{path} exists and is not the resim.json of {log}; pass "
                              f"--force to overwrite it")
    if mode in old:
        raise FileExistsError(f"{path} already holds the --{mode} result of {log}; pass "
                              f"--force to overwrite it")


def write_json(result: dict[str, Any], path: Path, force: bool) -> None:
    """Write (or add this mode to) ``path``; see :func:`check_existing` for ``force``."""
    check_existing(path, result["log"], result["mode"], force)
    old = _old(path) if path.exists() else None
    doc: dict[str, Any] = old if old is not None and old.get("log") == result["log"] else {
        "log": result["log"]}
    doc[result["mode"]] = {k: v for k, v in result.items() if k not in ("series", "log")}
    path.write_text(json_text(doc))


#: Axis label of each re-simulated quantity.
_QUANTITY = {"v": "v, commanded torque [N·m]", "u": "u, actuator torque [N·m]"}


def plot(result: dict[str, Any], path: Path, banner: str = "") -> None:
    """Recorded and re-simulated series (left) and their difference (right), against
    the run's own time (the stamps of the states used: simulated time in sim mode)."""
    from ..plotting import style

    series = [c for c in result["series"].values()
              if c.name not in ("segment", "retunes")]
    xlabel = ("t [s] (stamp of the state used, from the first)"
              if result["mode"] == "controller" else "t [s] (log time, from the first)")

    @style.styled
    def draw() -> Path:
        fig = style.new_figure(2.9 * len(series) + 0.9)
        axes = fig.subplots(len(series), 2, squeeze=False)
        for row, comp in zip(axes, series, strict=True):
            label = _QUANTITY.get(comp.name, comp.name)
            row[0].plot(comp.t, comp.recorded, lw=1.0, label=f"recorded {comp.name}")
            row[0].plot(comp.t, comp.resim, "--", lw=1.0, label=f"re-simulated {comp.name}")
            row[0].set_ylabel(label)
            row[0].set_title(f"{comp.name}: recorded and re-simulated")
            row[0].legend(loc="upper right")
            diff = comp.resim - comp.recorded
            row[1].plot(comp.t, diff, lw=0.8, color="tab:red")
            row[1].axhline(0.0, color="black", lw=0.6)
            if not np.any(np.abs(diff[np.isfinite(diff)]) > 0):
                row[1].set_ylim(-1.0, 1.0)
                row[1].text(0.5, 0.62, "difference = 0 at every step", ha="center",
                            transform=row[1].transAxes, color="0.25")
            row[1].set_ylabel(f"re-simulated - recorded {label[label.index('['):]}"
                              if "[" in label else "re-simulated - recorded")
            row[1].set_title(f"{comp.name}: re-simulated - recorded")
            for ax in row:
                ax.set_xlabel(xlabel)
        title = f"resim --{result['mode']}: {result['log']}"
        if result.get("edits"):
            title += f" (--set {_edits(result['edits'])})"
        fig.suptitle(title)
        style.tidy_legends(fig)
        if banner:
            from ..plotting.figures import add_banner

            add_banner(fig, banner)
        return style.save(fig, path)

    draw()
