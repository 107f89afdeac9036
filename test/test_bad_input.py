"""Every command, every kind of bad input: one line naming the rule, exit code 2.

One table: each row is a command line of ``hyst-vsc`` with one thing wrong, and the
part of the message that must name it.  Each row must exit with code 2, print no
traceback, and leave the directory of the inputs exactly as it was (nothing new,
every existing file byte-identical).  Rows run in-process through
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


def row(id: str, argv: str, message: str, **kw) -> pytest.param:
    return pytest.param(Row(id, tuple(argv.split()), message, **kw), id=id)


NEW = "{w}/new_out"
SIM = "simulate {fig3} --out " + NEW
FIG = "figures {fig3} --out {w}/new.png"
SWEEP = "sweep {fig3} --out " + NEW
LOG = "{w}/sim/log"
LOOP = "plot-loop --out {w}/new.png"
CERT = "certify {fig3} --duration 0.1 -n 1"
DMAP = "design-map {fig3} --lambda 7 --epsilon 0.05 --duration 0.1"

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
    row("plot-loop-zero-samples", LOOP + " --samples 0",
        "must be an integer in [2, 10,000,000] samples, got 0"),
    row("plot-loop-one-sample", LOOP + " --samples 1", "--samples: must be an integer in [2,"),
    row("plot-loop-too-many-samples", LOOP + " --samples 10000000000",
        "must be an integer in [2, 10,000,000] samples"),
    row("plot-loop-huge-dpi", LOOP + " --dpi 100000", "must be an integer in [10, 1,200]"),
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
    # ---- sizes beyond the parameter table's ranges or the memory
    row("simulate-duration-beyond-range", SIM + " --duration 1e9",
        "experiment.duration must be <= 1000000"),
    row("simulate-duration-beyond-memory", SIM + " --duration 999999",
        "would need about"),
    row("figures-duration-beyond-range", FIG + " --duration 1e7",
        "experiment.duration must be <= 1000000"),
    row("sweep-runs-beyond-memory", SWEEP + " -n 100000000000", "would need about"),
    row("sweep-duration-beyond-range", SWEEP + " --duration 1e7",
        "--duration must be <= 1e+06 s (the range of experiment.duration)"),
    row("sweep-workers-beyond-limit", SWEEP + " --workers 100000", "must be <= 256"),
    # ---- certify
    row("certify-nan-duration", CERT + " --duration nan", "must be a finite number > 0"),
    row("certify-duration-beyond-range", CERT + " --duration 1e9",
        "--duration must be <= 1e+06 s"),
    row("certify-inf-tail-tol", CERT + " --tail-tol inf", "must be a finite number > 0"),
    row("certify-zero-tail-tol", CERT + " --tail-tol 0", "must be a finite number > 0"),
    row("certify-nan-x1", CERT + " --x1 nan,1", "must be finite numbers"),
    row("certify-inf-x-ref", CERT + " --x-ref 0,inf", "must be finite numbers"),
    row("certify-text-x2", CERT + " --x2 a,b", "expected comma-separated numbers"),
    row("certify-negative-runs", CERT + " -n -1", "must be an integer >= 0, got -1"),
    row("certify-runs-beyond-memory", CERT + " -n 1000000000", "would need about"),
    row("certify-zero-chunk", CERT + " --chunk 0", "must be an integer > 0"),
    row("certify-workers-beyond-limit", CERT + " --workers 100000", "must be <= 256"),
    row("certify-negative-seed", CERT + " --seed -1", "must be an integer >= 0"),
    row("certify-unknown-law", CERT + " --law theorem,magic", "expected a comma-separated"),
    row("certify-set-typo", CERT + " --set lamda=3", "did you mean 'lambda'"),
    row("certify-duplicate-key", "certify {w}/dup_key.yaml", "duplicate key 'lambda'"),
    row("certify-existing-output", CERT + " --out {w}/outdir", "{w}/outdir exists"),
    row("certify-output-under-a-file", CERT + " --out {w}/existing.png/sub",
        "{w}/existing.png is a file"),
    row("certify-unwritable-output", CERT + " --out /proc/hyst_vsc_out",
        "/proc/hyst_vsc_out: cannot write there"),
    row("certify-silent-scheduler", CERT + " --scheduler tcp://127.0.0.1:{silent}",
        "answers but is not a Dask scheduler"),
    row("certify-closed-scheduler", CERT + " --scheduler tcp://127.0.0.1:{closed}",
        "cannot reach the Dask scheduler"),
    # ---- design-map
    row("design-map-nan-epsilon", DMAP + " --epsilon nan", "needs finite values"),
    row("design-map-inf-lambda", DMAP + " --lambda 1:inf:3", "need finite bounds"),
    row("design-map-billion-grid", DMAP + " --lambda 1:2:1000000000",
        "NUM must be in [1, 10,000] points"),
    row("design-map-beyond-memory", DMAP + " --lambda 1:10:10000 --epsilon 0:1:10000",
        "would need about"),
    row("design-map-text-grid", DMAP + " --lambda 1:2", "expected START:STOP:NUM"),
    row("design-map-negative-lambda", DMAP + " --lambda=-1:2:3", "need lambda > 0"),
    row("design-map-nan-duration", DMAP + " --duration nan", "must be a finite number > 0"),
    row("design-map-inf-band", DMAP + " --band inf", "must be a finite number > 0"),
    row("design-map-zero-draws", DMAP + " --draws 0", "must be an integer > 0"),
    row("design-map-big-file", "design-map {w}/big.yaml", "a parameter file may have at most"),
    row("design-map-garbage-scheduler", DMAP + " --scheduler tcp://127.0.0.1:{garbage}",
        "answers but is not a Dask scheduler"),
    row("design-map-scheduler-not-tcp", DMAP + " --scheduler http://127.0.0.1:80",
        "--scheduler must be tcp://HOST:PORT"),
    row("design-map-unwritable-output", DMAP + " --out /proc/hyst_vsc_out",
        "cannot write there"),
    # ---- parameter files: size, aliases, duplicate keys
    row("simulate-file-too-large", "simulate {w}/big.yaml --out " + NEW,
        "bytes; a parameter file may have at most 1,048,576"),
    row("simulate-alias-bomb", "simulate {w}/bomb.yaml --out " + NEW,
        "expands to more than 100,000 YAML nodes"),
    row("simulate-recursive-alias", "simulate {w}/recursive.yaml --out " + NEW,
        "an alias refers to a node that contains it"),
    row("simulate-nested-too-deeply", "simulate {w}/deep.yaml --out " + NEW,
        "nested too deeply"),
    row("simulate-duplicate-key", "simulate {w}/dup_key.yaml --out " + NEW,
        "duplicate key 'lambda' at line 5"),
    row("simulate-duplicate-nested-key", "simulate {w}/dup_nested.yaml --out " + NEW,
        "duplicate key 'm_r'"),
    row("simulate-duplicate-section", "simulate {w}/dup_section.yaml --out " + NEW,
        "duplicate key '/**'"),
    row("figures-alias-bomb", "figures {w}/bomb.yaml --out {w}/new.png",
        "expands to more than"),
    row("sweep-duplicate-key", "sweep {w}/dup_key.yaml", "duplicate key 'lambda'"),
    # ---- outputs that cannot be written (tried before the work)
    row("simulate-unwritable-output", SIM.replace(NEW, "/proc/hyst_vsc_out"),
        "/proc/hyst_vsc_out: cannot write there"),
    row("simulate-output-under-a-file", "simulate {fig3} --out {w}/existing.png/sub",
        "{w}/existing.png is a file"),
    row("sweep-unwritable-output", "sweep {fig3} -n 2 --out /proc/hyst_vsc_out",
        "cannot write there"),
    row("report-unwritable-output", "report " + LOG + " --out /proc/hyst_vsc_out",
        "cannot write there"),
    row("report-bag-metadata-alias-bomb", "report {w}/bomb_bag --out " + NEW,
        "{w}/bomb_bag/metadata.yaml: expands to more than 100,000 YAML nodes"),
    row("resim-bag-metadata-alias-bomb", "resim {w}/bomb_bag --actuator --out " + NEW,
        "expands to more than"),
    row("report-run-directory", "report {w}/sim --out " + NEW,
        "did you mean {w}/sim/log?"),
    row("plot-loop-unwritable-output", "plot-loop --out /proc/hyst_vsc_loop.png",
        "cannot write there"),
    row("figures-unwritable-output", "figures {fig3} --out /proc/hyst_vsc_fig.png",
        "cannot write there"),
    # ---- resim: tolerance, outputs
    row("resim-nan-tolerance", "resim " + LOG + " --controller --tolerance nan --out " + NEW,
        "must be a finite number >= 0, got nan"),
    row("resim-negative-tolerance", "resim " + LOG + " --actuator --tolerance -1 --out " + NEW,
        "must be a finite number >= 0, got -1"),
    row("resim-inf-tolerance", "resim " + LOG + " --controller --check --tolerance inf",
        "must be a finite number >= 0, got inf"),
    row("resim-existing-result", "resim " + LOG + " --controller --out {w}/resim_done",
        "already holds the --controller result"),
    row("resim-existing-png", "resim " + LOG + " --actuator --plot --out {w}/resim_png",
        "{w}/resim_png/resim_actuator.png exists; pass --force"),
    row("resim-actuator-edit", "resim " + LOG + " --actuator --set lambda=3 --out " + NEW,
        "--set edits the controller"),
    row("resim-other-log", "resim " + LOG + " --controller --out {w}/resim_other",
        "is not the resim.json of"),
    row("resim-unwritable-output", "resim " + LOG + " --controller --out /proc/hyst_vsc_out",
        "cannot write there"),
    row("resim-run-directory", "resim {w}/sim --controller --out " + NEW,
        "did you mean {w}/sim/log?"),
    row("resim-set-typo", "resim " + LOG + " --controller --set lamda=3 --out " + NEW,
        "did you mean 'lambda'"),
    # ---- the command itself
    row("cli-unknown-command", "simulat {fig3}", "did you mean 'simulate'"),
    row("cli-set-typo", SIM + " --set epsilom=0.1", "did you mean 'epsilon'"),
    row("cli-certify-nan", CERT + " --tail-tol nan", "must be a finite number > 0",
        subprocess=True),
    row("cli-design-map-billion", DMAP + " --epsilon 0:1:1000000000", "NUM must be in",
        subprocess=True),
    row("cli-silent-scheduler", DMAP + " --scheduler tcp://127.0.0.1:{silent}",
        "not a Dask scheduler", subprocess=True),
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
