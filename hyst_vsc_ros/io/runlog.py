"""Run logs: what a run of this package puts into a ROS 2 bag, and how to read it back.

The same layout for a ROS run (written by the recorder node from the live topics) and
for an offline run (written here from a :class:`~hyst_vsc_ros.core.simulate.SimResult`
with simulated time stamps), so every tool (report, replay, re-simulation) works on
both: the run topics of :mod:`hyst_vsc_ros.topics`, the ``hyst_vsc_ros.config``
metadata record (:func:`run_config`: enough to reproduce and analyse the run from the
log alone) and, from a ROS run's recorder, ``hyst_vsc_ros.run_end``
(:func:`run_completeness`).  Topics, fields and records: docs/log-format.md.
"""

from __future__ import annotations

import json
import math
import signal
import threading
from collections.abc import Callable, Iterable, Iterator, Mapping
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .. import __version__, experiment, topics
from ..core.control_step import STATUS_CODES
from ..core.hysteresis import HysteresisParams
from ..core.laws import SEGMENT_CODES
from ..core.steps import StepArrays
from ..params_spec import step_limits
from .bag import BagError, BagReader, BagWriter, open_bag
from .bag.writer import LIBRARY as _MCAP_LIBRARY
from .pairing import pair_commands

__all__ = ["CONFIG_RECORD", "LIBRARY", "RUN_END_RECORD", "LogContext", "RunData", "write_sim_log",
           "load_run", "abs_topic", "diag_layout", "run_completeness", "run_config",
           "SEGMENT_NAMES", "joint_state_msg", "offline_log"]

CONFIG_RECORD = "hyst_vsc_ros.config"
RUN_END_RECORD = "hyst_vsc_ros.run_end"
#: The MCAP header's ``library`` of every log this package writes.
LIBRARY = f"hyst_vsc_ros {__version__}; {_MCAP_LIBRARY}"
SEGMENT_NAMES: dict[int, str] = {code: name for name, code in SEGMENT_CODES.items()}
_REGION_CODES = {**SEGMENT_CODES, "interior": topics.INTERIOR_CODE}


def abs_topic(name: str) -> str:
    return name if name.startswith("/") else "/" + name


def diag_layout(fields: tuple[str, ...]) -> dict[str, Any]:
    """Float64MultiArray layout whose single dimension is labelled with the field names."""
    return {"dim": [{"label": ",".join(fields), "size": len(fields), "stride": len(fields)}],
            "data_offset": 0}


def joint_state_msg(t_ns: int, x1: float, x2: float, effort: float) -> dict[str, Any]:
    """The ``joint_states`` message of a state at ``t_ns``, as the plant node writes it
    (``effort``: the u applied before the state)."""
    return {"header": {"stamp": {"sec": int(t_ns // 1_000_000_000),
                                 "nanosec": int(t_ns % 1_000_000_000)}, "frame_id": ""},
            "name": [topics.JOINT_NAME], "position": [x1], "velocity": [x2],
            "effort": [effort]}


@contextmanager
def offline_log(path: str | Path, config: dict[str, Any], names: Iterable[str], *,
                overwrite: bool = False,
                metadata: Mapping[str, Mapping[str, str]] | None = None
                ) -> Iterator[BagWriter]:
    """An offline run log being written: the topics ``names``, ``config`` as its
    :data:`CONFIG_RECORD` (kind offline) and the ``metadata`` records; closed after.

    Interrupted while it is written (Ctrl-C), the log is closed with a
    :data:`RUN_END_RECORD` of reason ``interrupted`` naming the last time written, so
    that what it holds is read as the part of a run (:func:`run_completeness`), never as
    the whole run."""
    with BagWriter(path, overwrite=overwrite, library=LIBRARY) as bag:
        for name in names:
            bag.add_topic(abs_topic(name), topics.TYPES[name])
        bag.add_metadata(CONFIG_RECORD, {"kind": "offline",
                                         "config": json.dumps(config, default=str)})
        for name, values in (metadata or {}).items():
            bag.add_metadata(name, dict(values))
        try:
            yield bag
        except KeyboardInterrupt:
            _mark_interrupted(bag, config)
            raise


class _DeferredInterrupt:
    """Ctrl-C held back while messages are written: :meth:`check` raises the
    KeyboardInterrupt between two samples, never inside a record being written (which
    would leave a cut record in the chunk).  Outside the main thread, nothing changes."""

    def __init__(self) -> None:
        self.requested = False
        self._old: Any = None

    def _hold(self, signum: int, frame: Any) -> None:
        self.requested = True

    def check(self) -> None:
        if self.requested:
            self.requested = False
            raise KeyboardInterrupt

    def __enter__(self) -> _DeferredInterrupt:
        if threading.current_thread() is threading.main_thread():
            self._old = signal.signal(signal.SIGINT, self._hold)
        return self

    def __exit__(self, *exc: object) -> None:
        if self._old is not None:
            signal.signal(signal.SIGINT, self._old)


def _mark_interrupted(bag: BagWriter, config: Mapping[str, Any]) -> None:
    """Add the run-end record of a log whose writing Ctrl-C stopped."""
    written = bag.bag_metadata()
    end = (written["starting_time"]["nanoseconds_since_epoch"]
           + written["duration"]["nanoseconds"]) * 1e-9
    planned, _ = _planned_duration(config, {})
    bag.add_metadata(RUN_END_RECORD, {
        "reason": "interrupted",
        "detail": f"Ctrl-C while the offline log was written, after t = {end:.6g} s",
        "planned_duration_s": "" if planned is None else repr(planned),
        "degraded": "[]"})


def run_config(params: Mapping[str, Mapping[str, Any]], *, source: str,
               overrides: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """The ``config`` of a run's :data:`CONFIG_RECORD`, offline or ROS: one function.

    Parameters
    ----------
    params : mapping
        Node (``plant``, ``actuator``, ``controller``) → its effective parameters (names
        of ``experiment.NODE_PARAMS``); a node may be missing (a ROS run whose node was
        not reached).
    source : str
        Where the parameters came from: the parameter file of an offline run,
        ``"ros:<namespace>"`` for a recorded one.
    overrides : mapping, optional
        The ``--set`` overrides applied on top of the file.

    Returns
    -------
    dict
        ``package_version``, ``source``, ``overrides``, ``params``, and what the TRUE
        system derives from them (as the nodes draw it from ``seed`` and the ``rho.*``
        boxes): ``true_hysteresis`` (from the actuator's parameters), ``true_plant`` and
        ``x0`` (from the plant's); ``errors``: each of those that could not be derived,
        with the reason.  A ROS run adds its recorder's fields.
    """
    errors: dict[str, str] = {}
    config: dict[str, Any] = {
        "package_version": __version__,
        "source": source,
        "overrides": dict(overrides or {}),
        "params": {n: dict(p) for n, p in params.items()},
    }
    if "actuator" in params:
        try:
            config["true_hysteresis"] = experiment.true_hysteresis(params["actuator"]).as_dict()
        except ValueError as err:  # ConfigError is a ValueError
            errors["true_hysteresis"] = str(err)
    if "plant" in params:
        try:
            config["true_plant"] = {k: float(v) for k, v in
                                    experiment.true_plant(params["plant"]).params().items()}
            config["x0"] = [float(v) for v in experiment.initial_state(params["plant"])]
        except ValueError as err:
            errors["true_plant"] = str(err)
    config["errors"] = errors
    return config


def write_sim_log(result: Any, path: str | Path, config: dict[str, Any], *,
                  overwrite: bool = False,
                  metadata: Mapping[str, Mapping[str, str]] | None = None,
                  progress: Callable[[int, int], None] | None = None) -> Path:
    """Write an offline run as a bag in the run-log layout (module docstring).

    Time stamps are simulated time (t = 0 at the start of the run).  Per control
    sample k: the plant's joint state at t_k (effort = the u applied before t_k), the
    controller's v and diagnostics, the actuator's u and state.  ``metadata``: more
    MCAP metadata records (name → string values), e.g. a :data:`RUN_END_RECORD`.
    ``progress(done, total)``: samples written, every 1000 samples and at the end.
    Ctrl-C stops the writing between two samples, and the log says that it was
    interrupted (:func:`offline_log`).
    """
    order = [topics.JOINT_STATES, topics.V, topics.U, topics.CONTROLLER_DIAGNOSTICS,
             topics.ACTUATOR_STATE]
    seg_codes = np.array([SEGMENT_CODES.get(str(s), -2) for s in result.segment], dtype=float)
    regions = np.array([_REGION_CODES.get(str(r), -2) for r in result.region], dtype=float)
    rejected = np.cumsum(np.asarray(result.nonfinite_v, dtype=int))
    sigma = getattr(result, "sigma", None)
    # the controller's counts of rejected states and clipped commands (ControlStep)
    limits = step_limits(config.get("params", {}).get("controller", {}))
    x_ok = np.all(np.abs(np.asarray(result.x, dtype=float)) <= limits["state_bound"], axis=1)
    v_raw = np.asarray(result.v_raw, dtype=float)
    with np.errstate(invalid="ignore"):
        clip = np.isfinite(v_raw) & (np.abs(v_raw) > limits["v_max"])
    n_rejected, n_clipped = np.cumsum(~x_ok), np.cumsum(clip)
    status = np.where(~x_ok, STATUS_CODES["rejected"], np.where(
        np.asarray(result.nonfinite_v, dtype=bool), STATUS_CODES["nonfinite"],
        np.where(clip, STATUS_CODES["clipped"], STATUS_CODES["ok"]))).astype(float)
    total = len(result.t)
    with (offline_log(path, config, order, overwrite=overwrite, metadata=metadata) as bag,
          _DeferredInterrupt() as interrupt):
        u_prev = 0.0
        for k in range(total):
            if progress is not None and k % 1000 == 0:
                progress(k, total)
            interrupt.check()
            t_ns = round(float(result.t[k]) * 1e9)
            x1, x2 = float(result.x[k, 0]), float(result.x[k, 1])
            bag.write_msg(abs_topic(topics.JOINT_STATES), joint_state_msg(t_ns, x1, x2, u_prev),
                          t_ns)
            v, u = float(result.v[k]), float(result.u[k])
            bag.write_msg(abs_topic(topics.V), {"data": v}, t_ns)
            fields = {
                "t_state": t_ns * 1e-9, "x1": x1, "x2": x2, "s": float(result.s[k]), "v": v,
                "segment": seg_codes[k], "theta": float(result.theta[k]),
                "feasible": float(bool(result.feasible[k])),
                "v_r_max": float(result.v_r_max[k]), "v_l_min": float(result.v_l_min[k]),
                "sigma": float(sigma[k]) if sigma is not None else math.nan, "stale": 0.0,
                "status": float(status[k]), "step": float(k), "retunes": 0.0,
                "rejected": float(n_rejected[k]), "clipped": float(n_clipped[k])}
            # by name: a field this writer does not know is 0 in an offline run
            diag = [fields.get(name, 0.0) for name in topics.CONTROLLER_DIAG_FIELDS]
            bag.write_msg(abs_topic(topics.CONTROLLER_DIAGNOSTICS),
                          {"layout": diag_layout(topics.CONTROLLER_DIAG_FIELDS), "data": diag},
                          t_ns)
            bag.write_msg(abs_topic(topics.U), {"data": u}, t_ns)
            bag.write_msg(abs_topic(topics.ACTUATOR_STATE),
                          {"layout": diag_layout(topics.ACTUATOR_STATE_FIELDS),
                           "data": [v, u, regions[k], float(rejected[k]), t_ns * 1e-9]},
                          t_ns)
            u_prev = u
        if progress is not None:
            progress(total, total)
    return Path(path)


def _planned_duration(config: Mapping[str, Any], run_end: Mapping[str, str]
                      ) -> tuple[float | None, str]:
    """(planned seconds or None for open-ended/unknown, where it came from)."""
    if run_end.get("planned_duration_s"):
        try:
            planned = float(run_end["planned_duration_s"])
        except ValueError:
            planned = math.nan
        if math.isfinite(planned) and planned >= 0:
            # 0 and the top of experiment.duration's range are an open-ended run
            return (planned if 0 < planned < _OPEN_ENDED else None), RUN_END_RECORD
    params = config.get("params", {}) if isinstance(config, Mapping) else {}
    for node in ("plant", "controller", "actuator"):
        value = params.get(node, {}).get("experiment.duration")
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            planned = float(value)
            # 0 and the top of the range are how an open-ended run is configured
            if not math.isfinite(planned) or planned <= 0 or planned >= _OPEN_ENDED:
                return None, f"{node} experiment.duration"
            return planned, f"{node} experiment.duration"
    return None, ""


_OPEN_ENDED = float(experiment.SPECS["experiment.duration"].hi)


def run_completeness(config: Mapping[str, Any], metadata: Mapping[str, Mapping[str, str]],
                     t_state: np.ndarray, period: float | None = None) -> dict[str, Any]:
    """Whether a log holds its whole run: the span of its control steps against the
    planned duration, and the recorder's :data:`RUN_END_RECORD` (why the run stopped,
    whether it was degraded).

    Parameters
    ----------
    config : mapping
        The :data:`CONFIG_RECORD` configuration (its ``experiment.duration``).
    metadata : mapping
        All metadata records of the log (``BagReader.metadata()``).
    t_state : ndarray
        The stamps [s] of the joint states the control steps used (finite ones count).
    period : float, optional
        The control period [s] (default: from the controller's ``control_rate_hz``).

    Returns
    -------
    dict
        ``complete`` (bool), ``planned_duration_s`` (None: open-ended or unknown),
        ``span_s``, ``missing_s``, ``missing_fraction``, ``stop_reason`` and
        ``stop_detail`` (None/"" without a run-end record), ``degraded`` (list of
        sentences), ``warnings`` (one sentence each for an incomplete or degraded run)
        and ``banner`` (the same for a plot; "" when all is well).
    """
    run_end = dict(metadata.get(RUN_END_RECORD, {}) or {})
    planned, source = _planned_duration(config, run_end)
    if period is None:
        rate = (config.get("params", {}).get("controller", {}).get("control_rate_hz")
                if isinstance(config, Mapping) else None)
        period = 1.0 / float(rate) if isinstance(rate, (int, float)) and rate > 0 else 1e-3
    t = np.asarray(t_state, dtype=float)
    t = t[np.isfinite(t)]
    span = float(t[-1] - t[0]) if len(t) else None  # None: no step stamps to judge
    missing = None if planned is None or span is None else max(0.0, planned - span)
    # the last step may fall one period short of the end (and wall timing jitters)
    allowed = max(1.5 * period, 0.01 * planned) if planned else 0.0
    short = missing is not None and missing > allowed
    reason = run_end.get("reason") or None
    detail = str(run_end.get("detail", "") or "")
    degraded = _degraded(run_end.get("degraded"))
    # "unknown": no bring-up said how the run ended (a recorder started by hand): the
    # span alone decides
    stopped_early = reason is not None and reason not in ("completed", "unknown")
    warnings: list[str] = []
    if short or stopped_early:
        parts = []
        if short:
            parts.append(f"the log spans {span:.4g} s of the {planned:.4g} s planned "
                         f"({source}): {missing:.4g} s ({100 * missing / planned:.3g} %) "
                         f"missing")
        if stopped_early or reason == "unknown":
            parts.append(f"the run ended: {reason}" + (f" ({detail})" if detail else ""))
        warnings.append("INCOMPLETE run: " + "; ".join(parts)
                        + "; metrics cover only the part that exists")
    if degraded:
        warnings.append("DEGRADED run: " + "; ".join(degraded))
    return {"complete": not (short or stopped_early),
            "planned_duration_s": planned, "planned_from": source, "span_s": span,
            "missing_s": missing,
            "missing_fraction": (missing / planned) if missing is not None else None,
            "stop_reason": reason, "stop_detail": detail, "degraded": degraded,
            "warnings": warnings, "banner": "\n".join(warnings)}


def _degraded(text: Any) -> list[str]:
    if not text:
        return []
    try:
        items = json.loads(text) if isinstance(text, str) else text
    except json.JSONDecodeError:
        return [str(text)]
    if isinstance(items, str):
        return [items]
    return [str(i) for i in items] if isinstance(items, list) else [str(items)]


@dataclass
class RunData(StepArrays):
    """A run read back from a log, aligned per control sample.

    The arrays of :class:`~hyst_vsc_ros.core.steps.StepArrays`: ``t`` is the time of
    the joint state each control step used (s, from the first), ``x`` (K, 2), ``v`` the
    command, ``u`` the actuator output that answered it; ``stale`` per step; ``path``
    the log; ``config`` the logged configuration (may be empty for a foreign log);
    ``kind`` "ros" or "offline"; ``warnings`` what was missing; ``paired`` per step
    whether u is that of the actuator state answering the step's command
    (:mod:`hyst_vsc_ros.io.pairing`; u is nan where it is not) and ``pairing`` the
    summary (``ok`` False: u of this log cannot be trusted and must not be reported).
    """

    path: Path
    stale: np.ndarray
    config: dict[str, Any] = field(default_factory=dict)
    kind: str = ""
    recovered: bool = False
    warnings: list[str] = field(default_factory=list)
    paired: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=bool))
    pairing: dict[str, Any] = field(default_factory=dict)
    completeness: dict[str, Any] = field(default_factory=dict)
    #: '' or the sentence of :func:`_held_steps` (also in ``warnings``).
    held: str = ""

    def true_hysteresis(self) -> HysteresisParams | None:
        """The actuator's TRUE parameters, if the log says."""
        values = self.config.get("true_hysteresis")
        return HysteresisParams.from_mapping(values) if values else None

    def target(self) -> float:
        params = self.config.get("params", {}).get("controller", {})
        return float(params.get("x_ref", 0.0))

    def arrays(self) -> dict[str, np.ndarray]:
        return {"t": self.t, "x": self.x, "v": self.v, "u": self.u, "s": self.s,
                "segment": self.segment}


def _fields(label: str, expected: tuple[str, ...]) -> tuple[str, ...]:
    names = tuple(label.split(",")) if label else ()
    return names if names else expected


def load_run(path: str | Path) -> RunData:
    """Read a run log (ROS or offline) into per-step arrays.

    Raises :class:`BagError` naming the file if it is not a readable bag, or if it has
    no ``/controller/diagnostics`` (the per-step record of the law).  Each command is
    paired with the actuator state that answered it by content, at any offset between
    the two topics (:func:`~hyst_vsc_ros.io.pairing.pair_commands`); a missing
    ``/actuator/state`` or a failed pairing is reported in ``warnings`` and in
    ``pairing``, and u is then nan.  A recovered (truncated) log says so in
    ``warnings`` too.
    """
    path = Path(path)
    reader = open_bag(path)
    present = set(reader.topics())
    # a namespaced run records /ns/controller/diagnostics ...: find the namespace
    suffix = abs_topic(topics.CONTROLLER_DIAGNOSTICS)
    found = sorted(t for t in present if t.endswith(suffix))
    ns = found[0][: -len(suffix)] if found else ""
    diag_topic = ns + suffix
    if diag_topic not in present:
        raise BagError(f"{path}: no {diag_topic} topic (topics present: "
                       f"{', '.join(sorted(present)) or 'none'}); not a hyst_vsc_ros run log")
    warnings: list[str] = [f"recovered log: {note}" for note in reader.notes
                           ] if reader.recovered else []
    rows, t_rows = [], []
    names = topics.CONTROLLER_DIAG_FIELDS
    for item in reader.messages([diag_topic]):
        label = item.message.layout.dim[0].label if item.message.layout.dim else ""
        names = _fields(label, names)
        rows.append(np.asarray(item.message.data, dtype=float))
        t_rows.append(item.log_time_ns)
    if not rows:
        raise BagError(f"{path}: {diag_topic} has no messages")
    diag = np.vstack([r[: len(names)] for r in rows])
    col = {n: diag[:, i] for i, n in enumerate(names)}
    t_log = np.asarray(t_rows, dtype=float) * 1e-9
    act_topic = ns + abs_topic(topics.ACTUATOR_STATE)
    states, t_states = [], []
    if act_topic in present:
        for item in reader.messages([act_topic]):
            states.append(np.asarray(item.message.data, dtype=float))
            t_states.append(item.log_time_ns)
    else:
        warnings.append(f"no {act_topic} topic: u unknown")
    a = np.vstack([s_[:4] for s_ in states]) if states else np.empty((0, 4))
    pairing = pair_commands(col["v"], t_log, a[:, 0], np.asarray(t_states, float) * 1e-9,
                            a[:, 3] if a.shape[1] > 3 else None)
    # a failed pairing gives no u at all: a verified pair among wrong ones proves nothing
    u = pairing.take(a[:, 1]) if pairing.ok else np.full(len(col["v"]), np.nan)
    paired = pairing.paired & pairing.ok
    meta = reader.metadata().get(CONFIG_RECORD, {})
    config: dict[str, Any] = {}
    if meta.get("config"):
        try:
            config = json.loads(meta["config"])
        except json.JSONDecodeError:
            warnings.append(f"{CONFIG_RECORD} metadata is not valid JSON")
    else:
        warnings.append(f"no {CONFIG_RECORD} metadata: TRUE parameters unknown")
    # steps before the first joint state (stale hold, no state yet) carry no x: drop them
    keep = np.isfinite(col["t_state"]) & np.isfinite(col["x1"]) & np.isfinite(col["x2"])
    if not keep.any():
        raise BagError(f"{path}: no control step used a joint state (plant not running?)")
    if not keep.all():
        warnings.append(f"{int((~keep).sum())} control steps before the first joint state "
                        f"(held command) left out")
    col = {n: c[keep] for n, c in col.items()}
    u, paired = u[keep], paired[keep]
    k = int(keep.sum())
    gap = _step_gaps(col.get("step"), col["t_state"])
    if gap:
        warnings.append(gap)
    if not pairing.ok:
        if act_topic in present:
            warnings.append(f"commands and actuator states cannot be paired: "
                            f"{pairing.reason}")
    elif not paired.all():
        warnings.append(f"{int((~paired).sum())} commands logged outside the actuator's "
                        f"recording: u unknown there")
    plant_topic = ns + abs_topic(topics.PLANT_DIAGNOSTICS)
    if plant_topic in present:
        late = [float(item.message.data[0]) for item in reader.messages([plant_topic])
                if len(item.message.data) >= 2 and item.message.data[1] >= 1]
        if late:
            warnings.append(
                f"{len(late)} late step(s), first at t = {late[0]:.6f} s: the plant got no "
                f"u within step_timeout and applied the held u, so this sim run is not "
                f"the lockstep run of its file")
    held = _held_steps(col.get("status"))
    if held:
        warnings.append(held)
    complete = run_completeness(config, reader.metadata(), col["t_state"])
    warnings += complete["warnings"]
    t = col["t_state"] - col["t_state"][0]
    seg = np.array([SEGMENT_NAMES.get(int(c), "?") if math.isfinite(c) else "?"
                    for c in col["segment"]], dtype=object)
    return RunData(
        path=path, t=t, x=np.column_stack([col["x1"], col["x2"]]), v=col["v"], u=u,
        s=col["s"], segment=seg, theta=col["theta"], feasible=col["feasible"] > 0.5,
        stale=col.get("stale", np.zeros(k)) > 0.5, config=config,
        kind=meta.get("kind", ""), recovered=bool(getattr(reader, "recovered", False)),
        warnings=warnings, paired=paired, pairing=pairing.as_dict(), completeness=complete,
        held=held)


#: Step statuses (:data:`~hyst_vsc_ros.core.control_step.STATUS_CODES`) at which the
#: controller held its last command instead of the law's, and why, for a reader.
_HELD_WHY = {"rejected": "state rejected (beyond state_bound)",
             "nonfinite": "non-finite command", "law_failed": "the law failed"}


def _held_steps(status: np.ndarray | None) -> str:
    """'' or a sentence: at how many steps the controller held its command, and why
    (a log without the status field says nothing)."""
    if status is None or not len(status):
        return ""
    counts = {why: int(np.sum(status == STATUS_CODES[name])) for name, why in
              _HELD_WHY.items()}
    total = sum(counts.values())
    if not total:
        return ""
    parts = ", ".join(f"{why}: {n:,}" for why, n in counts.items() if n)
    return (f"HELD: the controller held its last command at {total:,} of {len(status):,} "
            f"steps ({parts}); the law did not act there")


def _step_gaps(step: np.ndarray | None, t_state: np.ndarray) -> str:
    """'' or a warning naming the control steps missing between logged rows.

    Each diagnostics row counts its step; a jump of more than one means rows the
    recorder never got (a jump back is a restarted controller, not a gap).
    """
    if step is None or len(step) < 2:
        return ""
    d = np.diff(step)
    jumps = np.flatnonzero(d > 1)
    if not jumps.size:
        return ""
    first = int(jumps[0])
    return (f"{int(np.sum(d[jumps] - 1))} control step(s) missing from the log in "
            f"{jumps.size} gap(s), the first after step {int(step[first])} (t = "
            f"{t_state[first]:.6f} s): the recorder did not get them, so this log is not "
            f"the whole run")


@dataclass
class LogContext:
    """A run log opened for re-simulation: reader, configuration and topic names."""

    path: Path
    reader: BagReader
    config: dict[str, Any]
    kind: str
    prefix: str
    warnings: list[str] = field(default_factory=list)

    @classmethod
    def open(cls, path: str | Path) -> LogContext:
        """Open ``path``; raises :class:`BagError` if it is not a usable run log."""
        path = Path(path)
        reader = open_bag(path)
        meta = reader.metadata().get(CONFIG_RECORD)
        if not meta or not meta.get("config"):
            raise BagError(f"{path}: no {CONFIG_RECORD} metadata record, so the run's "
                           "parameters and TRUE actuator are unknown (not a hyst_vsc_ros "
                           "run log, or recorded without the recorder's configuration)")
        try:
            config = json.loads(meta["config"])
        except json.JSONDecodeError as err:
            raise BagError(f"{path}: the {CONFIG_RECORD} record is not valid JSON "
                           f"({err})") from None
        namespace = str(config.get("namespace", "/") or "/")
        ctx = cls(path, reader, config, str(meta.get("kind", "")), namespace.rstrip("/"))
        if reader.recovered:
            ctx.warnings += [f"recovered log: {note}" for note in reader.notes]
        return ctx

    def topic(self, name: str) -> str:
        """The bag name of run topic ``name`` (relative, e.g. ``"v"``)."""
        return f"{self.prefix}/{name}"

    def has(self, name: str) -> bool:
        return self.topic(name) in self.reader.topics()

    def require(self, name: str, why: str) -> str:
        """The bag name of ``name``; :class:`BagError` naming file and topic if absent."""
        full = self.topic(name)
        if full not in self.reader.topics():
            present = ", ".join(sorted(self.reader.topics())) or "none"
            raise BagError(f"{self.path}: no {full} topic, needed {why} (topics present: "
                           f"{present})")
        return full

    def node_params(self, node: str) -> dict[str, Any]:
        params = self.config.get("params", {})
        if node not in params:
            raise BagError(f"{self.path}: the {CONFIG_RECORD} record has no parameters of "
                           f"the {node} (missing_nodes: {self.config.get('missing_nodes')})")
        return dict(params[node])

    def completeness(self) -> dict[str, Any]:
        """:func:`run_completeness` of this log (from its diagnostics rows' stamps); the
        warnings it has are added to :attr:`warnings`."""
        t_state: list[float] = []
        diag = self.topic(topics.CONTROLLER_DIAGNOSTICS)
        if diag in self.reader.topics():
            names = topics.CONTROLLER_DIAG_FIELDS
            for item in self.reader.messages([diag]):
                label = item.message.layout.dim[0].label if item.message.layout.dim else ""
                names = _fields(label, names)
                if "t_state" in names and len(item.message.data) > names.index("t_state"):
                    t_state.append(float(item.message.data[names.index("t_state")]))
        out = run_completeness(self.config, self.reader.metadata(), np.array(t_state))
        self.warnings += out["warnings"]
        return out

    def series(self, name: str) -> tuple[np.ndarray, list[Any]]:
        """Log times (s from the log's start) and decoded messages of run topic ``name``."""
        items = list(self.reader.messages([self.topic(name)]))
        start = self.reader.start_ns or 0
        t = np.array([(m.log_time_ns - start) * 1e-9 for m in items])
        return t, [m.message for m in items]
