"""The install sets: scripts/setup_env.sh knows exactly the runtime and the test set, the
test set includes the runtime set, and a command that needs ROS 2 where rclpy is not
installed (``pip install .`` without the extra "ros") says so in one line, exit 2."""

from __future__ import annotations

import subprocess
import sys
import types
from pathlib import Path

import pytest

from hyst_vsc_ros import cli

ROOT = Path(__file__).resolve().parents[1]


def test_setup_env_refuses_an_unknown_set_before_touching_anything(tmp_path):
    res = subprocess.run(["bash", str(ROOT / "scripts" / "setup_env.sh"), "everything"],
                         capture_output=True, text=True, timeout=60)
    assert res.returncode == 2
    assert res.stderr.strip() == "[setup] unknown set 'everything' (runtime or test)"


def test_the_test_set_is_the_runtime_set_plus_test_tools():
    dev = (ROOT / "requirements-dev.txt").read_text().splitlines()
    assert "-r requirements.txt" in dev
    runtime = (ROOT / "requirements.txt").read_text()
    for tool in ("pytest", "ruff", "hypothesis"):
        assert any(line.startswith(tool) for line in dev)
        assert tool not in runtime  # the demo does not install the test tools
    script = (ROOT / "scripts" / "test.sh").read_text()
    assert "bash scripts/setup_env.sh test" in script
    assert "bash scripts/setup_env.sh\n" in (ROOT / "scripts" / "demo.sh").read_text()


def _fake_command(monkeypatch, command: str, missing: str) -> None:
    """``hyst-vsc COMMAND`` runs a module whose ``main`` raises the ModuleNotFoundError
    of an import of ``missing``."""
    fake = types.ModuleType(f"fake_{command}_command")

    def main(argv):
        raise ModuleNotFoundError(f"No module named '{missing}'", name=missing)

    fake.main = main
    monkeypatch.setitem(sys.modules, fake.__name__, fake)
    monkeypatch.setitem(cli.COMMANDS, command, (fake.__name__, f"needs {missing}"))


def test_a_ros_command_without_rclpy_is_one_line_and_exit_2(monkeypatch, capsys):
    _fake_command(monkeypatch, "fake", "rclpy")
    assert cli.main(["fake"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ["hyst-vsc fake: needs ROS 2 (rclpy is not installed): source a ROS 2 "
                   "Jazzy install, or pip install 'hyst_vsc_ros[ros]' for its wheels"]


def test_another_missing_module_is_not_hidden(monkeypatch):
    _fake_command(monkeypatch, "broken", "numpyy")
    with pytest.raises(ModuleNotFoundError) as err:
        cli.main(["broken"])
    assert err.value.name == "numpyy"
