"""Actuator records (t, v, u): read from a CSV file or a run log, written as both.

A CSV record has a header line naming at least the columns ``t`` (seconds), ``v``
(command) and ``u`` (output); other columns are ignored.  A run log of this package
gives its ``actuator/state`` rows (v, u at the log time of each row), in any namespace.
Every rule a record must meet is checked here and broken with a
:class:`MeasurementError` whose message names it (the commands print it on one line).
"""

from __future__ import annotations

import csv
import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .. import topics
from .bag import BagError, BagWriter, open_bag
from .runlog import CONFIG_RECORD, LIBRARY, abs_topic, diag_layout

__all__ = ["MIN_SAMPLES", "MeasurementError", "Record", "read_record", "write_csv",
           "write_record_log"]

#: Fewest samples a record must have.
MIN_SAMPLES = 10
_COLUMNS = ("t", "v", "u")


class MeasurementError(ValueError):
    """The record breaks a rule; the message names the file and the rule."""


@dataclass
class Record:
    """A measured actuator record: times [s] from the first sample, inputs, outputs."""

    t: np.ndarray
    v: np.ndarray
    u: np.ndarray
    source: str
    kind: str  # "csv" or "log"
    config: dict[str, Any] = field(default_factory=dict)

    def __len__(self) -> int:
        return len(self.t)


def _check(path: Path, t: np.ndarray, v: np.ndarray, u: np.ndarray, rows: str) -> None:
    if len(t) < MIN_SAMPLES:
        raise MeasurementError(f"{path}: {len(t)} samples; at least {MIN_SAMPLES} are needed")
    for name, x in (("t", t), ("v", v), ("u", u)):
        bad = np.flatnonzero(~np.isfinite(x))
        if bad.size:
            raise MeasurementError(f"{path}: {name} is not finite in {rows} {int(bad[0]) + 1} "
                                   f"({bad.size} such); every sample needs finite t, v, u")
    back = np.flatnonzero(np.diff(t) <= 0)
    if back.size:
        k = int(back[0]) + 1
        raise MeasurementError(f"{path}: t must increase strictly: {rows} {k + 1} has t = "
                               f"{t[k]:.9g} after t = {t[k - 1]:.9g}")


def _rows(reader: Any, cols: list[int], path: Path) -> list[list[float]]:
    data = []
    for line, row in enumerate(reader, start=2):
        if not row or all(not x.strip() for x in row):
            continue
        try:
            data.append([float(row[c]) for c in cols])
        except (IndexError, ValueError):
            raise MeasurementError(f"{path}: line {line} has no number in one of the "
                                   f"columns t, v, u: {','.join(row)[:60]!r}") from None
    return data


def _read_csv(path: Path) -> Record:
    try:
        with path.open(newline="") as f:
            line = f.readline()
            header = next(csv.reader([line]), None) if line.strip() else None
            if header is None:
                raise MeasurementError(f"{path}: empty file; a CSV record needs a header "
                                       f"line t,v,u")
            names = [h.strip() for h in header]
            missing = [c for c in _COLUMNS if c not in names]
            if missing:
                raise MeasurementError(
                    f"{path}: the first line must be a header naming the columns t, v and u "
                    f"(missing {', '.join(missing)}; got {','.join(names)[:60]!r})")
            cols = [names.index(c) for c in _COLUMNS]
            body = f.tell()
            try:  # numpy's C parser; on any problem, the slow path names the line
                with np.errstate(all="ignore"):
                    data = np.loadtxt(f, delimiter=",", usecols=cols, ndmin=2)
            except ValueError:
                f.seek(body)
                data = _rows(csv.reader(f), cols, path)
    except UnicodeDecodeError:
        raise MeasurementError(f"{path}: not a text file; expected a CSV with header t,v,u "
                               f"or a run log") from None
    arr = np.asarray(data, dtype=float).reshape(-1, 3)
    t, v, u = arr[:, 0], arr[:, 1], arr[:, 2]
    _check(path, t, v, u, "data row")
    return Record(t - t[0], v, u, str(path), "csv")


def _read_log(path: Path) -> Record:
    try:
        reader = open_bag(path)
    except BagError as err:
        raise MeasurementError(str(err)) from None
    suffix = abs_topic(topics.ACTUATOR_STATE)
    found = sorted(t for t in reader.topics() if t.endswith(suffix))
    if not found:
        present = ", ".join(sorted(reader.topics())) or "none"
        raise MeasurementError(f"{path}: no {suffix} topic (the actuator's v, u); topics "
                               f"present: {present}")
    rows, stamps = [], []
    for item in reader.messages([found[0]]):
        data = list(item.message.data)
        if len(data) >= 2:
            rows.append(data[:2])
            stamps.append(item.log_time_ns)
    arr = np.asarray(rows, dtype=float).reshape(-1, 2)
    t = (np.asarray(stamps, dtype=np.int64) - (stamps[0] if stamps else 0)) * 1e-9
    _check(path, t, arr[:, 0], arr[:, 1], f"{found[0]} message")
    meta = reader.metadata().get(CONFIG_RECORD, {})
    try:
        config = json.loads(meta["config"]) if meta.get("config") else {}
    except json.JSONDecodeError:
        config = {}
    return Record(t, arr[:, 0], arr[:, 1], str(path), "log", config)


def read_record(path: str | Path) -> Record:
    """Read a CSV record or a run log (a bag directory or its ``.mcap``); see module doc.

    Raises
    ------
    MeasurementError
        Missing file, no header t,v,u, a non-number, non-finite values, t not strictly
        increasing, fewer than :data:`MIN_SAMPLES` samples, a log without
        ``actuator/state``.
    """
    path = Path(path)
    if not path.exists():
        raise MeasurementError(f"{path}: no such file or directory")
    if path.is_dir() or path.suffix.lower() == ".mcap":
        return _read_log(path)
    try:
        with path.open("rb") as f:
            magic = f.read(8)
    except OSError as err:
        raise MeasurementError(f"{path}: cannot be read ({err.strerror})") from None
    if magic.startswith(b"\x89MCAP"):
        return _read_log(path)
    return _read_csv(path)


def write_csv(path: str | Path, t: np.ndarray, v: np.ndarray, u: np.ndarray | None = None,
              extra: dict[str, np.ndarray] | None = None) -> Path:
    """Write ``t,v[,u][,extra...]`` with a header line (17 significant digits)."""
    cols = {"t": t, "v": v}
    if u is not None:
        cols["u"] = u
    cols.update(extra or {})
    path = Path(path)
    arr = np.column_stack([np.asarray(c) for c in cols.values()])
    np.savetxt(path, arr, delimiter=",", header=",".join(cols), comments="", fmt="%.17g")
    return path


def write_record_log(path: str | Path, t: np.ndarray, v: np.ndarray, u: np.ndarray,
                     config: dict[str, Any], *, region: np.ndarray | None = None,
                     overwrite: bool = False) -> Path:
    """A run log of an actuator record: ``/v``, ``/u`` and ``/actuator/state`` per sample.

    The layout of :mod:`hyst_vsc_ros.io.runlog` (the actuator's topics only), with
    ``config`` as the ``hyst_vsc_ros.config`` record (``kind`` offline); ``region`` the
    region code of each state (``actuator/state``'s field; NaN if not given) and
    t_state the sample time.
    """
    region = np.full(len(t), math.nan) if region is None else np.asarray(region, float)
    with BagWriter(path, overwrite=overwrite, library=LIBRARY) as bag:
        for name in (topics.V, topics.U, topics.ACTUATOR_STATE):
            bag.add_topic(abs_topic(name), topics.TYPES[name])
        bag.add_metadata(CONFIG_RECORD, {"kind": "offline",
                                         "config": json.dumps(config, default=str)})
        layout = diag_layout(topics.ACTUATOR_STATE_FIELDS)
        for k in range(len(t)):
            t_ns = round(float(t[k]) * 1e9)
            vk, uk = float(v[k]), float(u[k])
            bag.write_msg(abs_topic(topics.V), {"data": vk}, t_ns)
            bag.write_msg(abs_topic(topics.U), {"data": uk}, t_ns)
            bag.write_msg(abs_topic(topics.ACTUATOR_STATE),
                          {"layout": layout, "data": [vk, uk, float(region[k]), 0.0, t_ns * 1e-9]},
                          t_ns)
    return Path(path)
