"""Measured records: read from a CSV file or a run log, written as both.

An actuator record (:func:`read_record`) is (t, v, u): a CSV file whose header line
names at least the columns ``t`` (seconds), ``v`` (command) and ``u`` (output), or a
run log of this package (its ``actuator/state`` rows: v, u at the log time of each row,
in any namespace).  A plant record (:func:`read_plant_record`) is (t, x1, x2, u): a CSV
with the columns ``t,x1,x2,u`` (u of a row held until the next row's t), or a run log's
``joint_states`` (the state's stamp, position, velocity, and the effort: the u applied
before that state).  Other columns are ignored.  Every rule a record must meet is
checked here and broken with a :class:`MeasurementError` whose message names it (the
commands print it on one line).
"""

from __future__ import annotations

import csv
import json
import math
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .. import topics

__all__ = ["MIN_SAMPLES", "MeasurementError", "PlantRecord", "Record", "read_plant_record",
           "read_record", "write_csv", "write_plant_log", "write_record_log"]

#: Fewest samples a record must have.
MIN_SAMPLES = 10
_COLUMNS = ("t", "v", "u")


class MeasurementError(ValueError):
    """The record breaks a rule; the message names the file and the rule."""


@dataclass(kw_only=True)
class _Measured:
    """What every record has: times, the file read, its kind and the log's config."""

    source: str
    kind: str  # "csv" or "log"
    config: dict[str, Any] = field(default_factory=dict)
    t: np.ndarray  # [s] from the first sample
    #: What a reader must know of the record: a log recovered from a cut-short file
    #: holds only its first part.
    warnings: list[str] = field(default_factory=list)

    def __len__(self) -> int:
        return len(self.t)


@dataclass(kw_only=True)
class Record(_Measured):
    """A measured actuator record: times t, inputs v, outputs u."""

    v: np.ndarray
    u: np.ndarray


@dataclass(kw_only=True)
class PlantRecord(_Measured):
    """A measured plant record: times t, states x (K, 2), and the inputs u (K - 1,),
    u[k] held from t[k] to t[k + 1]."""

    x: np.ndarray
    u: np.ndarray


def _check(path: Path, t: np.ndarray, v: np.ndarray, u: np.ndarray, rows: str,
           names: tuple[str, ...] = _COLUMNS, more: tuple[np.ndarray, ...] = ()) -> None:
    if len(t) < MIN_SAMPLES:
        raise MeasurementError(f"{path}: {len(t)} samples; at least {MIN_SAMPLES} are needed")
    for name, x in zip(names, (t, v, u, *more), strict=True):
        bad = np.flatnonzero(~np.isfinite(x))
        if bad.size:
            raise MeasurementError(f"{path}: {name} is not finite in {rows} {int(bad[0]) + 1} "
                                   f"({bad.size} such); every sample needs finite "
                                   f"{', '.join(names)}")
    back = np.flatnonzero(np.diff(t) <= 0)
    if back.size:
        k = int(back[0]) + 1
        raise MeasurementError(f"{path}: t must increase strictly: {rows} {k + 1} has t = "
                               f"{t[k]:.9g} after t = {t[k - 1]:.9g}")


def _rows(reader: Any, cols: list[int], path: Path, columns: tuple[str, ...]
          ) -> list[list[float]]:
    data = []
    for line, row in enumerate(reader, start=2):
        if not row or all(not x.strip() for x in row):
            continue
        try:
            data.append([float(row[c]) for c in cols])
        except (IndexError, ValueError):
            raise MeasurementError(f"{path}: line {line} has no number in one of the "
                                   f"columns {', '.join(columns)}: "
                                   f"{','.join(row)[:60]!r}") from None
    return data


def _csv_columns(path: Path, columns: tuple[str, ...]) -> np.ndarray:
    """The named columns of a CSV file with a header line, (rows, len(columns))."""
    spelled = ", ".join(columns[:-1]) + " and " + columns[-1]
    try:
        with path.open(newline="") as f:
            line = f.readline()
            header = next(csv.reader([line]), None) if line.strip() else None
            if header is None:
                raise MeasurementError(f"{path}: empty file; a CSV record needs a header "
                                       f"line {','.join(columns)}")
            names = [h.strip() for h in header]
            missing = [c for c in columns if c not in names]
            if missing:
                raise MeasurementError(
                    f"{path}: the first line must be a header naming the columns {spelled} "
                    f"(missing {', '.join(missing)}; got {','.join(names)[:60]!r})")
            cols = [names.index(c) for c in columns]
            body = f.tell()
            try:  # numpy's C parser; on any problem, the slow path names the line
                with np.errstate(all="ignore"), warnings.catch_warnings():
                    # a header without rows: the count is checked (and named) below
                    warnings.simplefilter("ignore", UserWarning)
                    data = np.loadtxt(f, delimiter=",", usecols=cols, ndmin=2)
            except ValueError:
                f.seek(body)
                data = _rows(csv.reader(f), cols, path, columns)
    except UnicodeDecodeError:
        raise MeasurementError(f"{path}: not a text file; expected a CSV with header "
                               f"{','.join(columns)} or a run log") from None
    return np.asarray(data, dtype=float).reshape(-1, len(columns))


def _read_csv(path: Path) -> Record:
    arr = _csv_columns(path, _COLUMNS)
    t, v, u = arr[:, 0], arr[:, 1], arr[:, 2]
    _check(path, t, v, u, "data row")
    return Record(t=t - t[0], v=v, u=u, source=str(path), kind="csv")


def _open_log(path: Path) -> Any:
    from .bag import BagError, open_bag

    try:
        return open_bag(path)
    except BagError as err:
        raise MeasurementError(str(err)) from None


def _log_warnings(reader: Any) -> list[str]:
    return [f"recovered log: {note}; only the part before the cut is used"
            for note in reader.notes] if reader.recovered else []


def _log_config(reader: Any) -> dict[str, Any]:
    from .runlog import CONFIG_RECORD

    meta = reader.metadata().get(CONFIG_RECORD, {})
    try:
        return json.loads(meta["config"]) if meta.get("config") else {}
    except json.JSONDecodeError:
        return {}


def _log_topic(path: Path, name: str, what: str) -> tuple[Any, str]:
    """The open log and its topic ``.../name`` (the first, in any namespace)."""
    reader = _open_log(path)
    found = sorted(t for t in reader.topics() if t.endswith("/" + name))
    if not found:
        present = ", ".join(sorted(reader.topics())) or "none"
        raise MeasurementError(f"{path}: no /{name} topic ({what}); topics present: "
                               f"{present}")
    return reader, found[0]


def _read_log(path: Path) -> Record:
    reader, topic = _log_topic(path, topics.ACTUATOR_STATE, "the actuator's v, u")
    rows, stamps = [], []
    for item in reader.messages([topic]):
        data = list(item.message.data)
        if len(data) >= 2:
            rows.append(data[:2])
            stamps.append(item.log_time_ns)
    arr = np.asarray(rows, dtype=float).reshape(-1, 2)
    t = (np.asarray(stamps, dtype=np.int64) - (stamps[0] if stamps else 0)) * 1e-9
    _check(path, t, arr[:, 0], arr[:, 1], f"{topic} message")
    return Record(t=t, v=arr[:, 0], u=arr[:, 1], source=str(path), kind="log",
                  config=_log_config(reader), warnings=_log_warnings(reader))


_PLANT_COLUMNS = ("t", "x1", "x2", "u")


def _read_plant_log(path: Path) -> PlantRecord:
    reader, topic = _log_topic(path, topics.JOINT_STATES,
                               "the plant's x1, x2 and the u it applied")
    rows = []
    for item in reader.messages([topic]):
        m = item.message
        stamp = m.header.stamp
        if len(m.position) and len(m.velocity) and len(m.effort):
            rows.append((stamp.sec * 1_000_000_000 + stamp.nanosec, m.position[0],
                         m.velocity[0], m.effort[0]))
    stamps = np.array([r[0] for r in rows], dtype=np.int64)
    arr = np.array([r[1:] for r in rows], dtype=float).reshape(-1, 3)
    t = (stamps - (stamps[0] if len(stamps) else 0)) * 1e-9
    _check(path, t, arr[:, 0], arr[:, 1], f"{topic} message", _PLANT_COLUMNS, (arr[:, 2],))
    # the effort of state k + 1 is the u applied from state k to state k + 1
    return PlantRecord(t=t, x=arr[:, :2], u=arr[1:, 2], source=str(path), kind="log",
                       config=_log_config(reader), warnings=_log_warnings(reader))


def _read_plant_csv(path: Path) -> PlantRecord:
    arr = _csv_columns(path, _PLANT_COLUMNS)
    t = arr[:, 0]
    _check(path, t, arr[:, 1], arr[:, 2], "data row", _PLANT_COLUMNS, (arr[:, 3],))
    return PlantRecord(t=t - t[0], x=arr[:, 1:3], u=arr[:-1, 3], source=str(path), kind="csv")


def _is_log(path: Path) -> bool:
    if not path.exists():
        raise MeasurementError(f"{path}: no such file or directory")
    if path.is_dir() or path.suffix.lower() == ".mcap":
        return True
    try:
        with path.open("rb") as f:
            magic = f.read(8)
    except OSError as err:
        raise MeasurementError(f"{path}: cannot be read ({err.strerror})") from None
    return magic.startswith(b"\x89MCAP")


def read_plant_record(path: str | Path) -> PlantRecord:
    """Read a plant record: a CSV with header ``t,x1,x2,u`` or a run log (module doc).

    Raises
    ------
    MeasurementError
        Missing file, no header t,x1,x2,u, a non-number, non-finite values, t not
        strictly increasing, fewer than :data:`MIN_SAMPLES` samples, a log without
        ``joint_states``.
    """
    path = Path(path)
    return _read_plant_log(path) if _is_log(path) else _read_plant_csv(path)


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
    return _read_log(path) if _is_log(path) else _read_csv(path)


def write_csv(path: str | Path, t: np.ndarray, v: np.ndarray, u: np.ndarray | None = None,
              extra: dict[str, np.ndarray] | None = None) -> Path:
    """Write ``t,v[,u][,extra...]`` with a header line (17 significant digits)."""
    cols = {"t": t, "v": v}
    if u is not None:
        cols["u"] = u
    cols.update(extra or {})
    path = Path(path)
    arr = np.column_stack([np.asarray(c, dtype=float) for c in cols.values()])
    # the text of np.savetxt(fmt="%.17g"), formatted in one operation (twice as fast)
    row = ",".join(["%.17g"] * arr.shape[1]) + "\n"
    path.write_text(",".join(cols) + "\n" + (row * len(arr)) % tuple(arr.ravel().tolist()))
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
    from .runlog import abs_topic, diag_layout, offline_log

    region = np.full(len(t), math.nan) if region is None else np.asarray(region, float)
    with offline_log(path, config, (topics.V, topics.U, topics.ACTUATOR_STATE),
                     overwrite=overwrite) as bag:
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


def write_plant_log(path: str | Path, t: np.ndarray, x: np.ndarray, u: np.ndarray,
                    config: dict[str, Any], *, overwrite: bool = False) -> Path:
    """A run log of a plant record: ``/joint_states`` per state, as the plant node writes
    it (stamp t_k, position x1, velocity x2, effort = the u applied before the state:
    u[k - 1], 0 for the first), with ``config`` as the ``hyst_vsc_ros.config`` record
    (e.g. ``true_plant``); :func:`read_plant_record` reads it back."""
    from .runlog import abs_topic, joint_state_msg, offline_log

    topic = abs_topic(topics.JOINT_STATES)
    with offline_log(path, config, (topics.JOINT_STATES,), overwrite=overwrite) as bag:
        for k in range(len(t)):
            t_ns = round(float(t[k]) * 1e9)
            bag.write_msg(topic, joint_state_msg(t_ns, float(x[k, 0]), float(x[k, 1]),
                                                 float(u[k - 1]) if k else 0.0), t_ns)
    return Path(path)
