"""Helpers the tests of several files share (no ROS needed): a command's refusal, logs."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from mcap.reader import make_reader

from hyst_vsc_ros import cli
from hyst_vsc_ros.io.bag import BagWriter


class LogLines:
    """A stand-in for a node's logger that keeps what it is told, as (severity, text)."""

    def __init__(self) -> None:
        self.lines: list[tuple[str, str]] = []

    def __getattr__(self, severity: str) -> Any:
        return lambda text, **_kw: self.lines.append((severity, text))


def assert_refused(argv: list[str], rule: str, out: Path, capsys: Any) -> None:
    """``hyst-vsc ARGV`` exits 2 with ``rule`` in the last line of stderr, no traceback,
    and ``out`` not created."""
    code = cli.main(argv)
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2
    assert rule in err[-1], err
    assert not any("Traceback" in line for line in err)
    assert not out.exists()


def node_refusal(proc: Any, timeout: float) -> str:
    """The output of a node process (``ros_helpers.NodeProcess``) that must refuse to
    start: it ends within ``timeout`` s with exit code 2 and no traceback."""
    try:
        proc.popen.wait(timeout=timeout)
    finally:
        proc.stop()
    out = proc.output()
    assert proc.popen.returncode == 2, out
    assert "Traceback" not in out
    return out


def log_of_v_only(path: Path) -> Path:
    """A run log with 20 messages on ``/v`` and no other topic."""
    with BagWriter(path) as w:
        w.add_topic("/v", "std_msgs/msg/Float64")
        for k in range(20):
            w.write_msg("/v", {"data": float(k)}, k * 1000)
    return path


def copy_layout(reader: Any, bag: BagWriter) -> None:
    """The topics and the metadata records (but rosbag2's own) of ``reader`` into ``bag``:
    a copy of a log whose messages the caller writes, changed as the test needs."""
    for topic, info in reader.topics().items():
        bag.add_topic(topic, info.msgtype)
    for name, data in reader.metadata().items():
        if name != "rosbag2":
            bag.add_metadata(name, data)


def mcap_records(mcap: Path) -> tuple[Any, Any, list[Any]]:
    """The header, the summary and the metadata records of an MCAP file (mcap's reader)."""
    with mcap.open("rb") as f:
        reader = make_reader(f)
        return reader.get_header(), reader.get_summary(), list(reader.iter_metadata())


def ros2_schemas(summary: Any) -> dict[str, Any]:
    """The schemas of an MCAP summary by name, checked as rosbag2 writes them: ros2msg
    text, JointState's with its dependencies in ``MSG:`` sections."""
    schemas = {s.name: s for s in summary.schemas.values()}
    for schema in schemas.values():
        assert schema.encoding == "ros2msg"
    js = schemas["sensor_msgs/msg/JointState"].data.decode()
    assert js.startswith("std_msgs/Header header\n")
    assert "=" * 80 + "\nMSG: std_msgs/Header\n" in js
    assert "=" * 80 + "\nMSG: builtin_interfaces/Time\n" in js
    return schemas
