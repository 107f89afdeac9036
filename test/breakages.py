"""Break the code on purpose, one promise at a time, and see whether the tests notice.

Run by hand (not collected by pytest, not run by CI), from the repository::

    .venv/bin/python test/breakages.py            # every breakage
    .venv/bin/python test/breakages.py -k certif  # those whose name matches "certif"
    .venv/bin/python test/breakages.py --list

Each breakage replaces one exact piece of source text in a scratch copy of the
repository (its tracked and untracked, not ignored, files) and runs the tests that
guard that promise there (``pytest -x``).  The copy is imported, not this checkout: its
directory is the tests' working directory and first on ``PYTHONPATH`` (checked before
anything runs).  Printed per breakage: ``caught`` (some test failed), ``MISSED`` (every
test passed), ``error`` (pytest itself failed: collection, usage) or ``stale`` (the text
to replace is no longer in the file: the breakage needs updating).  First the same
tests run on the unbroken copy, which must pass.  Exit code 0 when every breakage is
caught, 1 otherwise.
"""

from __future__ import annotations

import argparse
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


@dataclass(frozen=True)
class Breakage:
    """Replace ``old`` (exactly once in ``path``) by ``new``; ``tests`` must notice."""

    name: str
    path: str
    old: str
    new: str
    tests: tuple[str, ...]


CERT = "hyst_vsc_ros/studies/certify.py"
MAP = "hyst_vsc_ros/studies/design_map.py"
T_CERT = ("test/test_certify.py",)
T_MAP = ("test/test_design_map.py",)
T_CMP = ("test/test_compare.py", "test/test_commands.py")

BREAKAGES: tuple[Breakage, ...] = (
    Breakage("compare: state difference forced to 0.0", "hyst_vsc_ros/commands/report.py",
             'diff[f"max_abs_diff_{name}"] = float(np.max(np.abs(xa - xb)))',
             'diff[f"max_abs_diff_{name}"] = 0.0', T_CMP),
    Breakage("compare: B's metrics are A's", "hyst_vsc_ros/commands/report.py",
             "ma, mb = run_metrics(a), run_metrics(b)",
             "ma, mb = run_metrics(a), run_metrics(a)", T_CMP),
    Breakage("certificate: a diverged run counts as a success", CERT,
             'ok = (not m["diverged"] and m["nonfinite_v"] == 0',
             'ok = m["diverged"] or (m["nonfinite_v"] == 0', T_CERT),
    Breakage("certificate: a non-finite command counts as a success", CERT,
             'ok = (not m["diverged"] and m["nonfinite_v"] == 0',
             'ok = (not m["diverged"]', T_CERT),
    Breakage("certificate: success_rate off by one run", CERT,
             "return self.n_success / self.n if self.n else math.nan",
             "return self.n_success / (self.n + 1) if self.n else math.nan", T_CERT),
    Breakage("certificate: the best run reported as the worst", CERT,
             'if best is None or rank > best["_rank"]:',
             'if best is None or rank < best["_rank"]:', T_CERT),
    Breakage("certificate: envelope of the last run only", CERT,
             "g.envelope[:n] = np.fmax(g.envelope[:n], err[:n])",
             "g.envelope[:n] = err[:n]", T_CERT),
    Breakage("certificate: bound-vs-bank as bank minus bound", CERT,
             'd = np.array([bound[c][m] - bank[c][m] for c in common], dtype=float)',
             'd = np.array([bank[c][m] - bound[c][m] for c in common], dtype=float)', T_CERT),
    Breakage("design map: the last draw kept instead of the worst", MAP,
             "values[name][i, j] = max(values[name][i, j], value)",
             "values[name][i, j] = value", T_MAP),
    Breakage("design map: settling map replaced by the effort map", MAP,
             '"settling_time": settling_time(sim.t, e, chunk.band, absolute=True),',
             '"settling_time": control_effort(sim.t, sim.u),', T_MAP),
    Breakage("design map: lambda and epsilon swapped in the Pareto labels", MAP,
             'pts = [{"lambda": float(self.lambdas[j]), "epsilon": float(self.epsilons[i]),',
             'pts = [{"lambda": float(self.epsilons[i]), "epsilon": float(self.lambdas[j]),',
             T_MAP),
    Breakage("design map: Pareto front of final error against effort", MAP,
             'return pareto_front(self.values["final_error"], self.values["chattering"])',
             'return pareto_front(self.values["final_error"], self.values["control_effort"])',
             T_MAP),
    Breakage("resim: the actuator ignores the logged TRUE parameters",
             "hyst_vsc_ros/studies/resim.py",
             'actuator = experiment.make_actuator(ctx.node_params("actuator"), params)',
             'actuator = experiment.make_actuator(ctx.node_params("actuator"))',
             ("test/test_resim.py",)),
    Breakage("resim: the recorded u compared with itself", "hyst_vsc_ros/studies/resim.py",
             'return Comparison("u", t_v[finite][:n], u_rec[:n], np.array(outputs[:n])), '
             '"config"',
             'return Comparison("u", t_v[finite][:n], u_rec[:n], u_rec[:n].copy()), "config"',
             ("test/test_resim.py",)),
    Breakage("simulate: a run leaving the floats inside a period raises",
             "hyst_vsc_ros/core/simulate.py",
             "except (ValueError, OverflowError):  # the state left the floats",
             "except ZeroDivisionError:  # the state left the floats", T_CERT),
    Breakage("player: a dropped resume reply is not said", "hyst_vsc_ros/nodes/player_node.py",
             "                lost = True\n", "                lost = False\n",
             ("test/test_player.py::test_a_dropped_resume_reply_is_said_and_the_player_plays",)),
    Breakage("player: the resume is not said on stderr", "hyst_vsc_ros/nodes/player_node.py",
             'print(f"player: resumed by a call of {name}"',
             'print(f"player: resuming after a call of {name}"',
             ("test/test_player.py::test_start_offset_skips_the_beginning",)),
    Breakage("player: --start-offset ignored", "hyst_vsc_ros/nodes/player_node.py",
             "origin = start + round(self.options.start_offset * 1e9)", "origin = start",
             ("test/test_player.py::test_start_offset_skips_the_beginning",)),
    Breakage("batch hysteresis: rising and falling inner slopes swapped",
             "hyst_vsc_ros/core/batch.py",
             "line = u0 + np.where(rising, p.m_b, p.m_t) * (v - v0)",
             "line = u0 + np.where(rising, p.m_t, p.m_b) * (v - v0)",
             ("test/test_hysteresis_properties.py", "-m", "not slow")),
    Breakage("compiled loop: divergence judged on x1 only", "hyst_vsc_ros/core/closed_loop.py",
             "if not (abs(x1) <= setup.max_state and abs(x2) <= setup.max_state):",
             "if not (abs(x1) <= setup.max_state):",
             ("test/test_batch_sim.py", "-m", "not slow")),
    Breakage("hysteresis (scalar): rising inner slope m_t instead of m_b",
             "hyst_vsc_ros/core/hysteresis.py",
             "line = u0 + p.m_b * (v - v0)", "line = u0 + p.m_t * (v - v0)",
             ("test/test_hysteresis.py", "-m", "not slow")),
)


def _copy(dst: Path) -> None:
    files = subprocess.run(["git", "ls-files", "-z", "--cached", "--others",
                            "--exclude-standard"], cwd=REPO, capture_output=True,
                           check=True).stdout.split(b"\0")
    for name in filter(None, (f.decode() for f in files)):
        src = REPO / name
        if src.is_file():
            (dst / name).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(src, dst / name)


def _env(root: Path) -> dict[str, str]:
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(root), *filter(None, [env.get("PYTHONPATH")])])
    env.pop("ROS_DOMAIN_ID", None)  # conftest claims a free one
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    return env


def _pytest(root: Path, args: tuple[str, ...]) -> tuple[int, str]:
    out = subprocess.run([sys.executable, "-m", "pytest", "-x", "-q", "-p", "no:cacheprovider",
                          *args], cwd=root, env=_env(root), capture_output=True, text=True)
    lines = [ln for ln in out.stdout.splitlines() if ln.strip()]
    failed = [ln for ln in lines if ln.startswith("FAILED ") or ln.startswith("ERROR ")]
    return out.returncode, (failed[0] if failed else lines[-1] if lines else out.stderr[-300:])


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("-k", default="", metavar="REGEX",
                    help="only the breakages whose name this matches (case-insensitive)")
    ap.add_argument("--list", action="store_true", help="list the breakages and exit")
    args = ap.parse_args(argv)
    chosen = [b for b in BREAKAGES if re.search(args.k, b.name, re.IGNORECASE)]
    if args.list or not chosen:
        for b in chosen or BREAKAGES:
            print(f"{b.name}  [{b.path}; {' '.join(b.tests)}]")
        return 0 if chosen else 2
    root = Path(tempfile.mkdtemp(prefix="breakages_"))
    try:
        _copy(root)
        probe = subprocess.run([sys.executable, "-c", "import hyst_vsc_ros; "
                                "print(hyst_vsc_ros.__file__)"], cwd=root, env=_env(root),
                               capture_output=True, text=True)
        if not probe.stdout.strip().startswith(str(root)):
            print(f"the scratch copy is not what gets imported ({probe.stdout.strip()} "
                  f"{probe.stderr.strip()})", file=sys.stderr)
            return 2
        for tests in dict.fromkeys(b.tests for b in chosen):
            code, line = _pytest(root, tests)
            print(f"unbroken: {'pass' if code == 0 else 'FAIL'} {' '.join(tests)} ({line})",
                  flush=True)
            if code != 0:
                return 2
        results = []
        for b in chosen:
            path = root / b.path
            text = path.read_text()
            if text.count(b.old) != 1:
                verdict, line, took = "stale", f"{text.count(b.old)} matches in {b.path}", 0.0
            else:
                path.write_text(text.replace(b.old, b.new))
                start = time.monotonic()
                try:
                    code, line = _pytest(root, b.tests)
                finally:
                    path.write_text(text)
                took = time.monotonic() - start
                verdict = {0: "MISSED", 1: "caught"}.get(code, "error")
            results.append(verdict)
            print(f"{verdict:<7} {b.name}  ({took:.0f} s; {line})", flush=True)
        print(f"{results.count('caught')} of {len(results)} caught"
              + "".join(f", {results.count(v)} {v}" for v in ("MISSED", "error", "stale")
                        if v in results))
        return 0 if all(r == "caught" for r in results) else 1
    finally:
        shutil.rmtree(root, ignore_errors=True)


if __name__ == "__main__":
    raise SystemExit(main())
