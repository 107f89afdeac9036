"""Every command, every kind of bad input: one line naming the rule, exit code 2.

One table: each row is a command line of ``hyst-vsc`` with one thing wrong, and the
part of the message that must name it.  Each row must exit with code 2, print no
traceback, and leave the directory of the inputs exactly as it was (nothing new,
every existing file byte-identical).  Rows run in-process through
:func:`hyst_vsc_ros.cli.main`; the recorder's row, which starts rclpy before it looks
at its output, and a few others run as a subprocess of the installed command.

Categories: non-finite, negative, zero, wrong type, list for a scalar, unknown key,
empty file, binary file, directory for a file, truncated or corrupt log, existing
output (and an output of the wrong kind).
"""

from __future__ import annotations

import hashlib
import os
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

from hyst_vsc_ros.cli import main as cli

ROOT = Path(__file__).resolve().parent.parent
FIG3 = ROOT / "config" / "fig3.yaml"


def _params(body: str) -> str:
    return f"/**:\n  ros__parameters:\n{body}"


FILES = {
    "neg_duration.yaml": _params("    experiment:\n      duration: -1.0\n"),
    "zero_duration.yaml": _params("    experiment:\n      duration: 0.0\n"),
    "nan_lambda.yaml": _params("    lambda: .nan\n"),
    "neg_lambda.yaml": _params("    lambda: -3.0\n"),
    "text_lambda.yaml": _params("    lambda: fast\n"),
    "list_lambda.yaml": _params("    lambda: [1.0, 2.0]\n"),
    "typo.yaml": _params("    lamda: 3.0\n"),
    "invalid.yaml": "controller:\n  ros__parameters: {lambda: [\n",
    "no_section.yaml": "lambda: 3.0\n",
    "empty.yaml": "",
    "empty.mcap": "",
    "empty.csv": "",
}


@pytest.fixture(scope="module")
def world(tmp_path_factory) -> Path:
    """A directory with every bad input, a valid log and existing outputs."""
    w = tmp_path_factory.mktemp("bad_input")
    for name, text in FILES.items():
        (w / name).write_text(text)
    rng = np.random.default_rng(9)
    (w / "random.yaml").write_bytes(rng.integers(0, 256, 600, dtype=np.uint8).tobytes())
    (w / "random.mcap").write_bytes(rng.integers(0, 256, 600, dtype=np.uint8).tobytes())
    (w / "adir").mkdir()
    (w / "adir" / "keep.txt").write_text("keep")
    (w / "existing.png").write_bytes(b"an existing figure")
    (w / "outdir").mkdir()
    for name in ("report.json", "report.png", "sweep.json"):
        (w / "outdir" / name).write_text(f"old {name}")
    assert cli(["simulate", str(FIG3), "--out", str(w / "sim"), "--duration", "0.3",
                "--no-report"]) == 0
    mcap = next((w / "sim" / "log").glob("*.mcap")).read_bytes()
    (w / "truncated.mcap").write_bytes(mcap[:20])
    corrupt = bytearray(mcap)
    corrupt[len(mcap) // 3: len(mcap) // 3 + 200] = b"\xff" * 200
    (w / "corrupt.mcap").write_bytes(bytes(corrupt))
    return w


@dataclass(frozen=True)
class Row:
    id: str
    argv: tuple[str, ...]
    message: str
    subprocess: bool = False


def row(id: str, argv: str, message: str, **kw) -> pytest.param:
    return pytest.param(Row(id, tuple(argv.split()), message, **kw), id=id)


NEW = "{w}/new_out"
SIM = "simulate {fig3} --out " + NEW
FIG = "figures {fig3} --out {w}/new.png"
SWEEP = "sweep {fig3} --out " + NEW
LOG = "{w}/sim/log"
LOOP = "plot-loop --out {w}/new.png"

ROWS = [
    # ---- simulate
    row("simulate-nan-duration", SIM + " --duration nan", "must be a finite number > 0"),
    row("simulate-inf-duration", SIM + " --duration inf", "must be a finite number > 0"),
    row("simulate-negative-duration", SIM + " --duration -1", "must be a finite number > 0"),
    row("simulate-zero-duration", SIM + " --duration 0", "must be a finite number > 0"),
    row("simulate-text-duration", SIM + " --duration long", "must be a number, got 'long'"),
    row("simulate-file-negative-duration", "simulate {w}/neg_duration.yaml --out " + NEW,
        "experiment.duration must be >= 0, got -1.0"),
    row("simulate-file-zero-duration", "simulate {w}/zero_duration.yaml --out " + NEW,
        "experiment.duration must be a finite number > 0, got 0.0"),
    row("simulate-file-nan", "simulate {w}/nan_lambda.yaml --out " + NEW,
        "lambda must be finite"),
    row("simulate-file-negative", "simulate {w}/neg_lambda.yaml --out " + NEW,
        "lambda must be >= 1e-06, got -3.0"),
    row("simulate-file-wrong-type", "simulate {w}/text_lambda.yaml --out " + NEW,
        "lambda must be a number, got 'fast'"),
    row("simulate-file-list", "simulate {w}/list_lambda.yaml --out " + NEW,
        "lambda must be a number, got [1.0, 2.0]"),
    row("simulate-set-list", SIM + " --set lambda=[1,2]", "lambda must be a number"),
    row("simulate-set-nan", SIM + " --set lambda=.nan", "lambda must be finite"),
    row("simulate-set-not-yaml", SIM + " --set lambda=[1,", "--set lambda: not a value"),
    row("simulate-set-no-value", SIM + " --set lambda", "--set expects NAME=VALUE"),
    row("simulate-set-unknown", SIM + " --set lamda=3", "unknown parameter 'lamda'"),
    row("simulate-file-unknown", "simulate {w}/typo.yaml --out {w}/typo_out "
        "--duration 0.01 --no-report", "unknown parameter 'lamda'"),
    row("simulate-empty-file", "simulate {w}/empty.yaml --out " + NEW,
        "{w}/empty.yaml: expected a mapping"),
    row("simulate-invalid-yaml", "simulate {w}/invalid.yaml --out " + NEW,
        "{w}/invalid.yaml: not valid YAML"),
    row("simulate-not-a-parameter-file", "simulate {w}/no_section.yaml --out " + NEW,
        "{w}/no_section.yaml: section 'lambda' has no 'ros__parameters' key"),
    row("simulate-binary-file", "simulate {w}/random.yaml --out " + NEW,
        "{w}/random.yaml: not a text file"),
    row("simulate-directory-for-file", "simulate {w}/adir --out " + NEW,
        "{w}/adir is a directory, expected a file"),
    row("simulate-missing-file", "simulate {w}/missing.yaml --out " + NEW,
        "{w}/missing.yaml: no such file"),
    row("simulate-existing-output", "simulate {fig3} --out {w}/outdir",
        "{w}/outdir exists; pass --force"),
    row("simulate-file-as-output-dir", "simulate {fig3} --out {w}/existing.png",
        "{w}/existing.png is a file, expected a directory"),
    # ---- figures
    row("figures-nan-duration", FIG + " --duration nan", "must be a finite number > 0"),
    row("figures-inf-duration", FIG + " --duration inf", "must be a finite number > 0"),
    row("figures-negative-duration", FIG + " --duration -1", "must be a finite number > 0"),
    row("figures-file-negative-duration", "figures {w}/neg_duration.yaml --out {w}/new.png",
        "experiment.duration must be >= 0, got -1.0"),
    row("figures-wrong-suffix", "figures {fig3} --out {w}/fig.txt",
        "must name a .png or .pdf or .svg file, got {w}/fig.txt"),
    row("figures-directory-as-output", "figures {fig3} --out {w}/adir",
        "must name a .png or .pdf or .svg file"),
    row("figures-existing-output", "figures {fig3} --out {w}/existing.png",
        "{w}/existing.png exists; pass --force"),
    row("figures-invalid-yaml", "figures {w}/invalid.yaml --out {w}/new.png",
        "{w}/invalid.yaml: not valid YAML"),
    row("figures-binary-file", "figures {w}/random.yaml --out {w}/new.png",
        "{w}/random.yaml: not a text file"),
    # ---- sweep
    row("sweep-negative-n", SWEEP + " -n -3", "must be an integer > 0, got -3"),
    row("sweep-zero-n", SWEEP + " -n 0", "must be an integer > 0, got 0"),
    row("sweep-text-n", SWEEP + " -n 2.5", "must be an integer, got '2.5'"),
    row("sweep-zero-workers", SWEEP + " --workers 0", "must be an integer > 0, got 0"),
    row("sweep-negative-duration", SWEEP + " --duration -1", "must be a finite number > 0"),
    row("sweep-nan-duration", SWEEP + " --duration nan", "must be a finite number > 0"),
    row("sweep-binary-file", "sweep {w}/random.yaml", "{w}/random.yaml: not a text file"),
    row("sweep-directory-for-file", "sweep {w}/adir", "{w}/adir is a directory"),
    row("sweep-existing-output", "sweep {fig3} -n 2 --out {w}/outdir",
        "{w}/outdir exists; pass --force"),
    row("sweep-file-as-output-dir", "sweep {fig3} -n 2 --out {w}/existing.png",
        "is a file, expected a directory"),
    # ---- report
    row("report-empty-log", "report {w}/empty.mcap --out " + NEW, "empty file"),
    row("report-binary-log", "report {w}/random.mcap --out " + NEW, "not an MCAP file"),
    row("report-truncated-log", "report {w}/truncated.mcap --out " + NEW,
        "truncated or corrupt MCAP header"),
    row("report-corrupt-log", "report {w}/corrupt.mcap --out " + NEW, "damaged data"),
    row("report-directory-without-log", "report {w}/adir --out " + NEW,
        "not a bag directory"),
    row("report-params-file-as-log", "report {fig3} --out " + NEW, "not an MCAP file"),
    row("report-existing-output", "report " + LOG + " --out {w}/outdir",
        "{w}/outdir/report.png exists; pass --force"),
    row("report-file-as-output-dir", "report " + LOG + " --out {w}/existing.png",
        "is a file, expected a directory"),
    row("report-compare-corrupt", "report " + LOG + " --compare {w}/corrupt.mcap --out " + NEW,
        "damaged data"),
    # ---- resim
    row("resim-binary-log", "resim {w}/random.mcap --actuator --out " + NEW,
        "not an MCAP file"),
    row("resim-truncated-log", "resim {w}/truncated.mcap --actuator --out " + NEW,
        "truncated or corrupt MCAP header"),
    row("resim-corrupt-log", "resim {w}/corrupt.mcap --controller --out " + NEW,
        "damaged data"),
    row("resim-set-unknown", "resim " + LOG + " --controller --set lamda=3 --out " + NEW,
        "unknown parameter 'lamda'"),
    row("resim-set-list", "resim " + LOG + " --controller --set lambda=[1,2] --out " + NEW,
        "lambda must be a number"),
    # ---- play (nothing is published: the log or the options are refused first)
    row("play-binary-log", "play {w}/random.mcap", "not an MCAP file"),
    row("play-empty-log", "play {w}/empty.mcap", "empty file"),
    row("play-corrupt-header", "play {w}/truncated.mcap", "truncated or corrupt MCAP header"),
    row("play-zero-rate", "play " + LOG + " --rate 0", "must be a finite number > 0"),
    row("play-nan-rate", "play " + LOG + " --rate nan", "must be a finite number > 0"),
    row("play-negative-offset", "play " + LOG + " --start-offset -1",
        "must be a finite number >= 0"),
    # ---- plot-loop
    row("plot-loop-nan-parameter", LOOP + " --m_s nan", "must be a finite number, got nan"),
    row("plot-loop-zero-slope", LOOP + " --m_s 0", "m_s must be > 0"),
    row("plot-loop-zero-samples", LOOP + " --samples 0", "must be an integer > 0, got 0"),
    row("plot-loop-one-sample", LOOP + " --samples 1", "--samples: must be >= 2"),
    row("plot-loop-negative-box", LOOP + " --box --rel-m -0.1", "must be a finite number >= 0"),
    row("plot-loop-text-dpi", LOOP + " --dpi high", "must be an integer, got 'high'"),
    row("plot-loop-inf-v0", LOOP + " --v0 inf", "must be a finite number, got inf"),
    row("plot-loop-wrong-suffix", "plot-loop --out {w}/loop.txt", "must name a .png file"),
    row("plot-loop-existing-output", "plot-loop --out {w}/existing.png",
        "{w}/existing.png exists; pass --force"),
    row("plot-loop-empty-csv", LOOP + " --signal {w}/empty.csv", "no input samples found"),
    row("plot-loop-binary-csv", LOOP + " --signal {w}/random.yaml", "not a text file"),
    row("plot-loop-directory-csv", LOOP + " --signal {w}/adir", "is a directory"),
    # ---- bringup (nothing is started: the file and options are refused first)
    row("bringup-binary-file", "bringup {w}/random.yaml", "{w}/random.yaml: not a text file"),
    row("bringup-empty-file", "bringup {w}/empty.yaml", "expected a mapping"),
    row("bringup-directory-for-file", "bringup {w}/adir", "{w}/adir is a directory"),
    row("bringup-file-nan", "bringup {w}/nan_lambda.yaml", "lambda must be finite"),
    row("bringup-file-list", "bringup {w}/list_lambda.yaml", "lambda must be a number"),
    # the file is checked first, before the existing --record directory
    row("bringup-file-unknown", "bringup {w}/typo.yaml --record {w}/outdir",
        "unknown parameter 'lamda'"),
    row("bringup-nan-duration", "bringup {fig3} --duration nan", "must be a finite number"),
    row("bringup-rt-priority", "bringup {fig3} --rt-priority 120", "rt_priority must be <= 99"),
    row("bringup-existing-record", "bringup {fig3} --record {w}/outdir",
        "{w}/outdir exists; pass --overwrite"),
    # ---- record (a subprocess: the recorder starts rclpy before it opens the bag)
    row("record-existing-output", "record {w}/existing.png", "already exists",
        subprocess=True),
    row("record-zero-chunk", "record {w}/new_bag --chunk-size 0", "must be an integer > 0"),
    row("record-nan-flush", "record {w}/new_bag --flush-period nan",
        "must be a finite number > 0"),
    # ---- a few rows through the installed command, as a user runs them
    row("cli-simulate-nan-duration", SIM + " --duration nan", "must be a finite number > 0",
        subprocess=True),
    row("cli-sweep-zero-n", SWEEP + " -n 0", "must be an integer > 0", subprocess=True),
    row("cli-plot-loop-existing", "plot-loop --out {w}/existing.png", "exists; pass --force",
        subprocess=True),
    row("cli-report-corrupt", "report {w}/corrupt.mcap --out " + NEW, "damaged data",
        subprocess=True),
]


def _tree(root: Path) -> dict[str, str]:
    """Every file and directory under ``root`` with a hash of its bytes."""
    out = {}
    for path in sorted(root.rglob("*")):
        key = str(path.relative_to(root))
        out[key] = "dir" if path.is_dir() else hashlib.sha256(path.read_bytes()).hexdigest()
    return out


def _run(r: Row, argv: list[str], cwd: Path, capsys) -> tuple[int, str, str]:
    if r.subprocess:
        exe = Path(sys.executable).with_name("hyst-vsc")
        done = subprocess.run([str(exe), *argv], cwd=cwd, capture_output=True, text=True,
                              timeout=120, env=os.environ)  # the network rule: conftest.py
        return done.returncode, done.stdout, done.stderr
    code = cli(argv)
    out = capsys.readouterr()
    return code, out.out, out.err


@pytest.mark.parametrize("r", ROWS)
def test_bad_input_is_one_line_exit_2_and_writes_nothing(r: Row, world: Path, capsys,
                                                         monkeypatch):
    monkeypatch.chdir(world)
    fill = {"w": str(world), "fig3": str(FIG3)}
    argv = [a.format(**fill) for a in r.argv]
    before = _tree(world)
    code, out, err = _run(r, argv, world, capsys)
    assert "Traceback" not in out + err
    assert code == 2, f"exit {code}\n{out}\n{err}"
    lines = [line for line in err.splitlines() if line.strip()]
    assert len(lines) == 1, err  # one line: the rule
    assert r.message.format(**fill) in lines[0]
    assert argv[0] in lines[0] or lines[0].startswith(("[bringup]", "player:", "recorder:"))
    assert _tree(world) == before  # nothing written, nothing changed
