"""The ``hyst-vsc`` command itself: ``--version``, no command at all, did-you-mean for a
misspelt command or ``--set`` name, the bag inside a run directory, and ``resim``'s
outputs that are not replaced without ``--force``."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from hyst_vsc_ros import __version__
from hyst_vsc_ros.cli import main as cli

ROOT = Path(__file__).resolve().parent.parent
FIG3 = ROOT / "config" / "fig3.yaml"
EXE = Path(sys.executable).with_name("hyst-vsc")


def _installed(*args: str, cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run([str(EXE), *args], cwd=cwd, capture_output=True, text=True,
                          timeout=60)


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory) -> Path:
    """A run directory of ``hyst-vsc simulate``: ``RUN/log`` is the bag."""
    out = tmp_path_factory.mktemp("cli") / "run"
    assert cli(["simulate", str(FIG3), "--out", str(out), "--duration", "0.2",
                "--no-report"]) == 0
    return out


def test_version_is_the_package_version(tmp_path, capsys):
    assert cli(["--version"]) == 0
    assert capsys.readouterr().out.strip() == f"hyst-vsc {__version__}"
    done = _installed("--version", cwd=tmp_path)
    assert done.returncode == 0 and done.stdout.strip() == f"hyst-vsc {__version__}"


def test_no_command_prints_the_commands_on_stderr_and_exits_2(tmp_path):
    done = _installed(cwd=tmp_path)
    assert done.returncode == 2
    assert done.stdout == "" and done.stderr.startswith("usage: hyst-vsc COMMAND")
    assert "simulate" in done.stderr and "resim" in done.stderr
    help_ = _installed("-h", cwd=tmp_path)  # asked for: stdout, exit 0
    assert help_.returncode == 0 and help_.stdout.startswith("usage: hyst-vsc COMMAND")


@pytest.mark.parametrize(("typed", "meant"), [("simulat", "simulate"), ("reprot", "report"),
                                              ("desing-map", "design-map")])
def test_a_misspelt_command_gets_one_line_with_the_closest(typed, meant, capsys):
    assert cli([typed]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [f"hyst-vsc: error: unknown command {typed!r}; did you mean {meant!r}? "
                   f"(hyst-vsc -h lists the commands)"]


@pytest.mark.parametrize(("typed", "meant"), [("lamda", "lambda"), ("epsilom", "epsilon"),
                                              ("hysteresis.m_rr", "hysteresis.m_r")])
def test_a_misspelt_set_name_gets_the_closest(typed, meant, tmp_path, capsys):
    assert cli(["simulate", str(FIG3), "--out", str(tmp_path / "o"), "--set",
                f"{typed}=1"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and f"unknown parameter {typed!r}; did you mean {meant!r}" in err[0]
    assert not (tmp_path / "o").exists()


def test_a_set_name_with_nothing_close_says_where_the_names_are(tmp_path, capsys):
    assert cli(["simulate", str(FIG3), "--out", str(tmp_path / "o"), "--set", "zzz=1"]) == 2
    assert "unknown parameter 'zzz' (docs/parameters.md lists them)" in (
        capsys.readouterr().err)


def test_a_run_directory_names_its_bag(run_dir, tmp_path, capsys):
    assert cli(["report", str(run_dir), "--out", str(tmp_path / "r")]) == 2
    err = capsys.readouterr().err
    assert f"{run_dir}: not a bag directory" in err and f"did you mean {run_dir / 'log'}?" in err
    (tmp_path / "empty").mkdir()  # nothing inside: no guess
    assert cli(["report", str(tmp_path / "empty"), "--out", str(tmp_path / "r")]) == 2
    err = capsys.readouterr().err
    assert "not a bag directory" in err and "did you mean" not in err
    assert cli(["report", str(run_dir / "log"), "--out", str(tmp_path / "r")]) == 0


def test_resim_replaces_its_results_only_with_force(run_dir, tmp_path, capsys):
    log, out = str(run_dir / "log"), tmp_path / "resim"
    assert cli(["resim", log, "--controller", "--plot", "--out", str(out)]) == 0
    first = (out / "resim.json").read_bytes()
    png = (out / "resim_controller.png").read_bytes()
    # the other mode of the same log is added, nothing is replaced
    assert cli(["resim", log, "--actuator", "--out", str(out)]) == 0
    doc = json.loads((out / "resim.json").read_text())
    assert set(doc) == {"log", "controller", "actuator"}
    capsys.readouterr()
    for mode in ("--controller", "--actuator"):
        assert cli(["resim", log, mode, "--out", str(out)]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and f"already holds the {mode} result" in err[0], err
        assert "pass --force" in err[0]
    assert (out / "resim_controller.png").read_bytes() == png
    assert json.loads((out / "resim.json").read_text()) == doc
    assert cli(["resim", log, "--controller", "--plot", "--out", str(out), "--force"]) == 0
    again = json.loads((out / "resim.json").read_text())
    assert again["controller"] == json.loads(first)["controller"]  # same log, same answer
    assert set(again) == {"log", "controller", "actuator"}


def _with_reader_gone(argv: list[str]) -> subprocess.CompletedProcess:
    """Run ``argv`` with stdout a pipe whose reader has already left (as ``| head``
    after its lines): every write to it fails with EPIPE, deterministically."""
    read_end, write_end = os.pipe()
    os.close(read_end)
    try:
        return subprocess.run(argv, stdout=write_end, stderr=subprocess.PIPE, text=True,
                              timeout=60)
    finally:
        os.close(write_end)


@pytest.mark.parametrize("argv", [["--help"], ["--version"]])
def test_a_reader_that_leaves_ends_the_command_without_a_traceback(argv):
    done = _with_reader_gone([str(EXE), *argv])
    assert done.returncode == 141, done.stderr
    assert "Traceback" not in done.stderr and "BrokenPipeError" not in done.stderr


def test_a_node_s_help_to_a_reader_that_left_has_no_traceback():
    done = _with_reader_gone([str(EXE.with_name("plant")), "--help"])
    assert done.returncode == 141, done.stderr
    assert "Traceback" not in done.stderr and "BrokenPipeError" not in done.stderr


def test_report_of_a_long_log_says_what_it_does_next(run_dir, tmp_path, capsys, monkeypatch):
    """The metrics and the four panels of a long log take seconds (about 8 s for 60 s
    at 1 kHz): once the log is read, a line says so; a short log gets none."""
    from hyst_vsc_ros.commands import report

    log = run_dir / "log"
    assert cli(["report", str(log), "--out", str(tmp_path / "short")]) == 0
    assert "computing the metrics" not in capsys.readouterr().err
    monkeypatch.setattr(report, "STATUS_STEPS", 100)  # the 0.2 s log has 201 steps
    assert cli(["report", str(log), "--out", str(tmp_path / "long")]) == 0
    first = capsys.readouterr().err.splitlines()[0]
    assert first == (f"read {log}: 201 steps over 0.2 s; computing the metrics and drawing "
                     f"{tmp_path / 'long' / 'report.png'} ...")
