"""Every command, every kind of bad input: one line naming the rule, exit code 2.

One table, test/bad_input_rows.txt: each row is a command line of ``hyst-vsc`` with one
thing wrong, and the part of the message that must name it.  Each row must exit with
code 2, print no traceback, and leave the directory of the inputs exactly as it was
(nothing new, every existing file byte-identical).  Rows run in-process through
:func:`hyst_vsc_ros.cli.main`; the recorder's row, which starts rclpy before it looks
at its output, and a few others run as a subprocess of the installed command.

Categories: non-finite, negative, zero, wrong type, list for a scalar, unknown key,
empty file, binary file, directory for a file, truncated or corrupt log, existing
output (and an output of the wrong kind); sizes beyond the parameter table's ranges or
the memory (durations, run counts, grids, workers); parameter files too large, alias
bombs, duplicate keys; outputs that cannot be written; a Dask address that refuses or
answers without being a scheduler; ``scripts/demo.sh`` with a duration that would never
end.  No row may take longer than 60 s.
"""

from __future__ import annotations

import hashlib
import json
import os
import socket
import subprocess
import sys
import threading
import time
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
    "short_duration.yaml": _params("    experiment:\n      duration: 0.0005\n"),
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
    "header_only.csv": "t,v,u\n",
    "huge_sample.csv": "v\n0\n1\n1e308\n-1e308\n",
    "long_signal.csv": "v\n" + "0.5\n" * 100_001,
    "header_only_plant.csv": "t,x1,x2,u\n",
    "dup_key.yaml": _params("    lambda: 3.0\n    epsilon: 0.1\n    lambda: 5.0\n"),
    "dup_section.yaml": _params("    lambda: 3.0\n") + _params("    lambda: 5.0\n"),
    "dup_nested.yaml": _params("    hysteresis:\n      m_r: 5.0\n      m_r: 6.0\n"),
    "recursive.yaml": "/**: &a\n  ros__parameters:\n    x: *a\n",
    "deep.yaml": "/**: " + "[" * 3000 + "]" * 3000 + "\n",
    # 9 ** 12 (2.8e11) nodes once expanded, 300 bytes on disk
    "bomb.yaml": "".join(f"a{i}: &a{i} [" + ",".join([f"*a{i - 1}" if i else "x"] * 9)
                         + "]\n" for i in range(13)),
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
    (w / "big.yaml").write_text(FILES["neg_lambda.yaml"] + "# padding\n" * 200_000)
    (w / "resim_done").mkdir()  # this log's --controller result is there already
    (w / "resim_done" / "resim.json").write_text(json.dumps(
        {"log": str(w / "sim" / "log"), "controller": {}}))
    (w / "bomb_bag").mkdir()  # a bag directory whose metadata.yaml is an alias bomb
    (w / "bomb_bag" / "metadata.yaml").write_text(FILES["bomb.yaml"])
    (w / "resim_png").mkdir()  # a plot of an earlier resim, no resim.json
    (w / "resim_png" / "resim_actuator.png").write_bytes(b"an earlier plot")
    (w / "resim_other").mkdir()  # a resim.json of another log
    (w / "resim_other" / "resim.json").write_text(json.dumps({"log": "/elsewhere/log"}))
    return w


@pytest.fixture(scope="module")
def ports():
    """Three local TCP ports: ``silent`` accepts connections and never answers,
    ``garbage`` answers anything with an HTTP error, ``closed`` has no listener."""
    silent = socket.create_server(("127.0.0.1", 0))
    garbage = socket.create_server(("127.0.0.1", 0))
    closed = socket.create_server(("127.0.0.1", 0))
    closed_port = closed.getsockname()[1]
    closed.close()
    stop = threading.Event()

    def answer() -> None:
        garbage.settimeout(0.2)
        while not stop.is_set():
            try:
                conn, _ = garbage.accept()
            except TimeoutError:
                continue
            with conn:
                conn.settimeout(2.0)
                try:
                    conn.recv(1024)
                    conn.sendall(b"HTTP/1.1 400 Bad Request\r\nContent-Length: 0\r\n\r\n")
                except OSError:
                    pass

    thread = threading.Thread(target=answer, daemon=True)
    thread.start()
    yield {"silent": silent.getsockname()[1], "garbage": garbage.getsockname()[1],
           "closed": closed_port}
    stop.set()
    thread.join(timeout=5)
    silent.close()
    garbage.close()


@dataclass(frozen=True)
class Row:
    id: str
    argv: tuple[str, ...]
    message: str
    subprocess: bool = False


#: The shorthands of the table's command lines (test/bad_input_rows.txt).
NEW = "{w}/new_out"
PREFIXES = {
    "{SIM}": "simulate {fig3} --out " + NEW,
    "{FIG}": "figures {fig3} --out {w}/new.png",
    "{SWEEP}": "sweep {fig3} --out " + NEW,
    "{LOOP}": "plot-loop --out {w}/new.png",
    "{CERT}": "certify {fig3} --duration 0.1 -n 1",
    "{DMAP}": "design-map {fig3} --lambda 7 --epsilon 0.05 --duration 0.1",
    "{LOG}": "{w}/sim/log",
    "{NEW}": NEW,
}


def load_rows(path: Path) -> list[pytest.param]:
    """The table of ``path`` (its header says the format), one param a row."""
    rows = []
    for line in path.read_text().splitlines():
        if not line.strip() or line.startswith("#"):
            continue
        id_, argv, message, *flags = (field.strip() for field in line.split(" | "))
        assert flags in ([], ["subprocess"]), line
        for short, text in PREFIXES.items():
            argv = argv.replace(short, text)
        rows.append(pytest.param(Row(id_, tuple(argv.split()), message, bool(flags)),
                                 id=id_))
    ids = [r.id for r in rows]
    assert len(set(ids)) == len(ids), "row ids must be unique"
    return rows


ROWS = load_rows(Path(__file__).with_name("bad_input_rows.txt"))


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
def test_bad_input_is_one_line_exit_2_and_writes_nothing(r: Row, world: Path, ports,
                                                         capsys, monkeypatch):
    monkeypatch.chdir(world)
    fill = {"w": str(world), "fig3": str(FIG3), **ports}
    argv = [a.format(**fill) for a in r.argv]
    before = _tree(world)
    start = time.monotonic()
    code, out, err = _run(r, argv, world, capsys)
    assert time.monotonic() - start < 60, "refused, but only after a minute"
    assert "Traceback" not in out + err
    assert code == 2, f"exit {code}\n{out}\n{err}"
    lines = [line for line in err.splitlines() if line.strip()]
    assert len(lines) == 1, err  # one line: the rule
    assert r.message.format(**fill) in lines[0]
    assert argv[0] in lines[0] or lines[0].startswith(("[bringup]", "player:", "recorder:"))
    assert _tree(world) == before  # nothing written, nothing changed


@pytest.mark.parametrize("duration", ["-1", "0", "nan", "inf", "1e7", "five", "5s"])
def test_demo_refuses_a_duration_that_would_not_end(duration, tmp_path):
    """``scripts/demo.sh config/fig3.yaml -1`` ran for ever (an open-ended bring-up)."""
    done = subprocess.run(["bash", str(ROOT / "scripts" / "demo.sh"), str(FIG3), duration],
                          cwd=tmp_path, capture_output=True, text=True, timeout=60)
    assert done.returncode == 2, done.stdout + done.stderr
    assert done.stderr.strip().splitlines() == [
        f"demo.sh: error: DURATION_S must be a number of seconds > 0 and <= 1e6, "
        f"got '{duration}'"]
    assert not done.stdout and not any(tmp_path.iterdir())
