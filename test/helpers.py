"""Checks the identification commands' tests share: a refusal is one line, nothing written."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from hyst_vsc_ros import cli
from hyst_vsc_ros.io.bag import BagWriter


def assert_refused(argv: list[str], rule: str, out: Path, capsys: Any) -> None:
    """``hyst-vsc ARGV`` exits 2 with ``rule`` in the last line of stderr, no traceback,
    and ``out`` not created."""
    code = cli.main(argv)
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2
    assert rule in err[-1], err
    assert not any("Traceback" in line for line in err)
    assert not out.exists()


def log_of_v_only(path: Path) -> Path:
    """A run log with 20 messages on ``/v`` and no other topic."""
    with BagWriter(path) as w:
        w.add_topic("/v", "std_msgs/msg/Float64")
        for k in range(20):
            w.write_msg("/v", {"data": float(k)}, k * 1000)
    return path
