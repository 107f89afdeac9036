"""Re-simulate a run log: its recorded inputs into a fresh actuator or controller, ROS-free.

:func:`resim_actuator` feeds the recorded inputs (the ``/actuator/state`` rows, or
``/v`` and ``/u``) into an actuator built from the log's TRUE parameters and compares its
outputs with the recorded u; :func:`resim_controller` feeds the recorded states into a
controller built from the log's parameters (with edits), step by step through
:class:`~hyst_vsc_ros.core.control_step.ControlStep` as the node does, applying the
parameter changes recorded in ``/parameter_events`` as the node applied them, and
compares its v with the recorded v.  Everything comes from the log itself
(:class:`~hyst_vsc_ros.io.runlog.LogContext`).  For an unedited log the difference is 0
exactly.  The command: :mod:`hyst_vsc_ros.commands.resim`; what each mode does, in full:
docs/user-guide.md ("resim") and docs/log-format.md ("Live parameter changes and
`resim`").
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from .. import experiment, topics
from ..core.control_step import DIAG_FIELDS, STATUS_CODES, ControlStep
from ..core.hysteresis import ExtendedHysteresis, HysteresisError, HysteresisParams
from ..experiment import ConfigError
from ..io.bag import BagError
from ..io.runlog import CONFIG_RECORD, LogContext
from ..params_spec import step_limits

__all__ = ["Comparison", "resim_actuator", "resim_controller"]

#: Controller parameters whose change does not rebuild the law (as in the node).
_LAW_INDEPENDENT = frozenset({"stale_periods"})
_SEGMENT = DIAG_FIELDS.index("segment")
_PARAMETER_TYPES = {1: "bool_value", 2: "integer_value", 3: "double_value", 4: "string_value",
                    5: "byte_array_value", 6: "bool_array_value", 7: "integer_array_value",
                    8: "double_array_value", 9: "string_array_value"}


@dataclass
class Comparison:
    """A recorded and a re-simulated series of the same quantity, step by step."""

    name: str
    t: np.ndarray
    recorded: np.ndarray
    resim: np.ndarray

    def stats(self) -> dict[str, Any]:
        """max |diff|, RMS, mean, count and first step of the differing samples."""
        diff = self.resim - self.recorded
        both_nan = np.isnan(self.resim) & np.isnan(self.recorded)
        differs = ~both_nan & ~(diff == 0)
        finite = diff[np.isfinite(diff)]
        first = int(np.argmax(differs)) if differs.any() else None
        return {
            "steps": len(diff),
            "max_abs_diff": float(np.max(np.abs(finite))) if len(finite) else 0.0,
            "rms_diff": float(np.sqrt(np.mean(finite**2))) if len(finite) else 0.0,
            "mean_diff": float(np.mean(finite)) if len(finite) else 0.0,
            "differing_steps": int(differs.sum()),
            "nonfinite_mismatch": int((~both_nan & ~np.isfinite(diff)).sum()),
            "first_differing_step": first,
            "first_differing_time": float(self.t[first]) if first is not None else None,
        }


# ---------------------------------------------------------------------- (a) actuator
def _true_params(ctx: LogContext) -> HysteresisParams:
    values = ctx.config.get("true_hysteresis")
    if not values:
        raise BagError(f"{ctx.path}: the {CONFIG_RECORD} record has no true_hysteresis "
                       f"(errors: {ctx.config.get('errors') or 'none'})")
    params = HysteresisParams.from_mapping(values)
    try:
        derived = experiment.true_hysteresis(ctx.node_params("actuator"))
    except (ConfigError, ValueError) as err:
        ctx.warnings.append(f"cannot re-derive the TRUE parameters from the actuator's "
                            f"parameters ({err}); using the logged ones")
    else:
        if derived != params:
            ctx.warnings.append("the logged TRUE parameters differ from those derived from "
                                "the actuator's parameters with this package version; "
                                "using the logged ones")
    return params


def resim_actuator(log: str | Path, source: str = "auto") -> dict[str, Any]:
    """Mode (a): recorded inputs → fresh actuator; outputs compared with the recorded u.

    Parameters
    ----------
    log : str or Path
        The run log.
    source : {"auto", "state", "topics"}
        ``state``: the ``/actuator/state`` rows; ``topics``: ``/v`` and ``/u``;
        ``auto``: the state rows if the log has them, else the topics.

    Returns
    -------
    dict
        ``{"mode", "log", "kind", "source", "initial_state", "true_hysteresis",
        "warnings", "comparisons": {"u": stats}, "series": {"u": Comparison}}``
        (``series`` is not JSON; ``hyst-vsc resim`` drops it).
    """
    if source not in ("auto", "topics", "state"):
        raise ValueError(f"source must be auto, state or topics, got {source!r}")
    ctx = LogContext.open(log)
    params = _true_params(ctx)
    actuator = experiment.make_actuator(ctx.node_params("actuator"), params)
    if source == "auto":
        source = "state" if ctx.has(topics.ACTUATOR_STATE) else "topics"
    if source == "state":
        ctx.require(topics.ACTUATOR_STATE, "as the record of the actuator's inputs and "
                                           "outputs (use --source topics for /v and /u)")
        comparison, initial = _actuator_from_state(ctx, actuator, params)
    else:
        ctx.require(topics.V, "as the actuator's input")
        ctx.require(topics.U, "as the recorded actuator output")
        comparison, initial = _actuator_from_topics(ctx, actuator)
    complete = ctx.completeness()
    return {"mode": "actuator", "log": str(ctx.path), "kind": ctx.kind, "source": source,
            "completeness": complete, "initial_state": initial, "true_hysteresis": params.as_dict(),
            "warnings": ctx.warnings, "comparisons": {"u": comparison.stats()},
            "series": {"u": comparison}}


def _actuator_from_topics(ctx: LogContext, actuator: Any) -> tuple[Comparison, str]:
    t_v, v_msgs = ctx.series(topics.V)
    _t_u, u_msgs = ctx.series(topics.U)
    v = np.array([m.data for m in v_msgs], dtype=float)
    u_rec = np.array([m.data for m in u_msgs], dtype=float)
    finite = np.isfinite(v)
    n_in = int(finite.sum())
    if n_in != len(u_rec):
        ctx.warnings.append(
            f"{n_in} finite {ctx.topic(topics.V)} messages but {len(u_rec)} "
            f"{ctx.topic(topics.U)} messages: they do not pair up (the recorder missed "
            f"some); comparing the first {min(n_in, len(u_rec))} in order")
    outputs = [actuator.step(float(value)) for value in v[finite]]
    n = min(len(outputs), len(u_rec))
    if n and outputs[0] != u_rec[0]:
        ctx.warnings.append("the first recorded u does not follow from the logged initial "
                            "state (did the recording start late? --source state can "
                            "restart from a recorded state)")
    return Comparison("u", t_v[finite][:n], u_rec[:n], np.array(outputs[:n])), "config"


def _actuator_from_state(ctx: LogContext, actuator: Any, params: HysteresisParams
                         ) -> tuple[Comparison, str]:
    """Rows (v, u, region, rejected): the actuator's state after each input it got.

    A rejected (non-finite) input shows as a row whose ``rejected`` count grew; the
    fresh actuator is given NaN there and must keep its state too.  In a ROS log whose
    first row does not follow from the logged initial state (the recorder matched the
    actuator late), the fresh actuator restarts from that recorded state: the state
    (v, u) is all the memory a hysteresis has, so the rest is still re-simulated exactly.
    """
    t, msgs = ctx.series(topics.ACTUATOR_STATE)
    rows = [np.asarray(m.data, dtype=float) for m in msgs]
    if not rows:
        raise BagError(f"{ctx.path}: {ctx.topic(topics.ACTUATOR_STATE)} has no messages")
    names = _labels(msgs[0], topics.ACTUATOR_STATE_FIELDS)
    missing = [n for n in ("v", "u") if n not in names]
    if missing:
        raise BagError(f"{ctx.path}: {ctx.topic(topics.ACTUATOR_STATE)} has no field(s) "
                       f"{missing} (its fields: {', '.join(names)})")
    col = {n: np.array([r[i] for r in rows]) for i, n in enumerate(names)}
    v, u_rec = col["v"], col["u"]
    rejected = col.get("rejected", np.zeros(len(v)))
    initial = "config"
    out = np.empty(len(v))
    for k in range(len(v)):
        if k > 0 and rejected[k] > rejected[k - 1]:
            try:  # the input was not finite: the actuator kept its state
                actuator.step(math.nan)
            except HysteresisError:
                pass
            out[k] = actuator.state[1]
        else:
            out[k] = actuator.step(float(v[k]))
        if k == 0 and out[0] != u_rec[0] and ctx.kind == "ros":
            try:
                actuator = ExtendedHysteresis(params, float(v[0]), float(u_rec[0]))
            except HysteresisError as err:
                ctx.warnings.append(f"the first recorded actuator state is not a state of "
                                    f"the TRUE hysteresis ({err})")
            else:
                out[0] = u_rec[0]
                initial = "recorded"
                ctx.warnings.append(
                    "the first recorded actuator state does not follow from the logged "
                    "initial state (the recording started late): re-simulated from the "
                    f"first recorded state (v={v[0]:.6g}, u={u_rec[0]:.6g}), step 0 not "
                    "compared")
    return Comparison("u", t, u_rec, out), initial


def _labels(msg: Any, expected: tuple[str, ...]) -> tuple[str, ...]:
    label = msg.layout.dim[0].label if msg.layout.dim else ""
    names = tuple(label.split(",")) if label else ()
    return names or expected


# ---------------------------------------------------------------------- (b) controller
def resim_controller(log: str | Path, edits: dict[str, Any] | None = None) -> dict[str, Any]:
    """Mode (b): recorded states → fresh controller (with ``edits``); v compared.

    Parameters
    ----------
    log : str or Path
        The run log.
    edits : dict, optional
        Controller parameter → new value (as from ``--set``).

    Returns
    -------
    dict
        As :func:`resim_actuator`, with comparisons ``v`` and ``segment`` (the segment
        codes used, recorded vs re-simulated).

    Raises
    ------
    BagError
        The log lacks what is needed.
    ConfigError
        An edit names no controller parameter or makes the parameters invalid.
    """
    ctx = LogContext.open(log)
    edits = dict(edits or {})
    allowed = experiment.NODE_PARAMS["controller"]
    foreign = [k for k in edits if k not in allowed]
    if foreign:
        raise ConfigError(f"{', '.join(foreign)}: not a parameter of the controller (the "
                          "actuator and plant are the recorded truth and cannot be edited)")
    p = ctx.node_params("controller")
    p.update(edits)
    experiment.check(p, "controller")
    v0 = float(p.get("initial.v", experiment.SPECS["initial.v"].default))
    period = 1.0 / float(p.get("control_rate_hz", experiment.SPECS["control_rate_hz"].default))
    stale = int(p.get("stale_periods", experiment.SPECS["stale_periods"].default))
    step = ControlStep(experiment.make_law(p), v0, stale_limit=stale * period,
                       **step_limits(p))

    diag_topic = ctx.require(topics.CONTROLLER_DIAGNOSTICS, "for the recorded states")
    items = list(ctx.reader.messages([diag_topic]))
    if not items:
        raise BagError(f"{ctx.path}: {diag_topic} has no messages")
    names = _labels(items[0].message, topics.CONTROLLER_DIAG_FIELDS)
    missing = [n for n in ("x1", "x2", "v") if n not in names]
    if missing:
        raise BagError(f"{ctx.path}: {diag_topic} has no field(s) {missing} "
                       f"(its fields: {', '.join(names)})")
    index = {n: i for i, n in enumerate(names)}
    events = _controller_events(ctx)
    recorded_values = ctx.node_params("controller")  # the node's values, without edits
    start = ctx.reader.start_ns or 0
    t = np.empty(len(items))
    v_rec = np.empty(len(items))
    v_new = np.empty(len(items))
    seg_rec = np.full(len(items), np.nan)
    seg_new = np.full(len(items), np.nan)
    ret_rec = np.full(len(items), np.nan)
    ret_new = np.full(len(items), np.nan)
    tally = {"retunes": 0, "other": 0, "no-op": 0, "edited": 0}
    by_count = "retunes" in index
    for k, item in enumerate(items):
        row = np.asarray(item.message.data, dtype=float)
        # a change takes effect at the step whose row first counts it (by log time for
        # logs without the count); a no-op or law-independent change is no retune
        while events and (_due_by_count(_effective(events[0][1], recorded_values),
                                        tally["retunes"], row[index["retunes"]])
                          if by_count else events[0][0] <= item.log_time_ns):
            _, changes = events.pop(0)
            _apply_recorded(changes, recorded_values, p, set(edits), step, tally)
        t[k] = (item.log_time_ns - start) * 1e-9
        v_rec[k] = row[index["v"]]
        if "segment" in index:
            seg_rec[k] = row[index["segment"]]
        if by_count:
            ret_rec[k] = row[index["retunes"]]
            ret_new[k] = tally["retunes"]
        x = (row[index["x1"]], row[index["x2"]])
        if "status" in index:
            held = row[index["status"]] in (STATUS_CODES["no_state"], STATUS_CODES["stale"])
        else:
            held = "stale" in index and row[index["stale"]] > 0.5
        if not (math.isfinite(x[0]) and math.isfinite(x[1])):
            out = step.update(None)
        else:  # a recorded stale step is replayed as stale (the law does not run)
            out = step.update(np.array(x), age=math.inf if held else 0.0)
        v_new[k] = out.v
        seg_new[k] = out.row()[_SEGMENT]
    ctx.warnings += _change_notes(tally, events, ret_rec)
    if "step" in index:
        ctx.warnings += _step_notes(np.array([float(i.message.data[index["step"]])
                                              for i in items]))
    complete = ctx.completeness()
    t = _state_time(t, items, index, period)
    v_cmp = Comparison("v", t, v_rec, v_new)
    seg_cmp = Comparison("segment", t, seg_rec, seg_new)
    comparisons = {"v": v_cmp.stats(), "segment": seg_cmp.stats()}
    series = {"v": v_cmp, "segment": seg_cmp}
    if by_count:
        ret_cmp = Comparison("retunes", t, ret_rec, ret_new)
        comparisons["retunes"] = ret_cmp.stats()
        series["retunes"] = ret_cmp
    return {"mode": "controller", "log": str(ctx.path), "kind": ctx.kind, "edits": edits,
            "completeness": complete, "warnings": ctx.warnings, "live_changes": tally,
            "comparisons": comparisons, "series": series}


def _same(a: Any, b: Any) -> bool:
    """Whether a recorded value equals the current one, as the node compares them (a
    number of either type against a number; booleans and strings by type too)."""
    numbers = (int, float)
    if isinstance(a, bool) or isinstance(b, bool) or not (isinstance(a, numbers)
                                                          and isinstance(b, numbers)):
        return type(a) is type(b) and a == b
    return float(a) == float(b)


def _effective(changes: dict[str, Any], values: dict[str, Any]) -> dict[str, Any]:
    """The changes that change a value: the node skips the others (a no-op set)."""
    return {k: v for k, v in changes.items() if k not in values or not _same(v, values[k])}


def _apply_recorded(changes: dict[str, Any], recorded_values: dict[str, Any],
                    p: dict[str, Any], edited: set[str], step: ControlStep,
                    tally: dict[str, int]) -> None:
    """One recorded parameter event, as the controller applied it.

    ``recorded_values`` follows the node's own values (what decides a no-op and whether
    the node retuned); ``p`` are the re-simulation's (with the ``--set`` edits, which
    the recorded changes of the same names do not override).
    """
    effective = _effective(changes, recorded_values)
    if not effective:
        tally["no-op"] += 1
        return
    recorded_values.update(effective)
    retune = not set(effective) <= _LAW_INDEPENDENT
    tally["retunes" if retune else "other"] += 1
    mine = {k: v for k, v in effective.items() if k not in edited}
    if len(mine) < len(effective):
        tally["edited"] += 1
    p.update(mine)
    if mine and not set(mine) <= _LAW_INDEPENDENT:
        step.retune(experiment.make_law(p), mine)


def _change_notes(tally: dict[str, int], left: list[tuple[int, dict]],
                  ret_rec: np.ndarray) -> list[str]:
    """Warnings on the recorded live changes: what was applied, skipped, or does not
    agree with the retunes the controller counted."""
    notes = []
    applied = tally["retunes"] + tally["other"]
    if applied or tally["no-op"]:
        notes.append(f"recorded parameter changes of the controller (/parameter_events): "
                     f"{tally['retunes']} retune(s), {tally['other']} other change(s) "
                     f"applied, {tally['no-op']} no-op set(s) (value unchanged) skipped")
    if tally["edited"]:
        notes.append(f"{tally['edited']} recorded change(s) of a parameter given with "
                     f"--set not applied (the edit wins)")
    finite = ret_rec[np.isfinite(ret_rec)]
    recorded = int(finite[-1]) if len(finite) else None
    if recorded is not None and recorded != tally["retunes"]:
        notes.append(f"the controller counted {recorded} retune(s) but the log's "
                     f"/parameter_events hold {tally['retunes'] + len(left)} change(s) "
                     f"that retune, {tally['retunes']} of them before the last logged "
                     f"step: the re-simulation cannot be the recorded run")
    elif left:
        notes.append(f"{len(left)} recorded parameter change(s) after the last logged "
                     f"step not applied")
    return notes


def _state_time(t_log: np.ndarray, items: list[Any], index: dict[str, int],
                period: float) -> np.ndarray:
    """Time of each step on the run's own clock: the stamp of the state it used (the
    simulated time in sim mode), from the first; a step without a state is placed one
    control period per step before the next step that has one.  Logs without
    ``t_state`` keep the log time ``t_log``."""
    if "t_state" not in index:
        return t_log
    ts = np.array([float(item.message.data[index["t_state"]]) for item in items])
    have = np.isfinite(ts)
    if not have.any():
        return t_log
    out = np.empty(len(ts))
    k_next = len(ts)
    for k in range(len(ts) - 1, -1, -1):
        if have[k]:
            out[k], k_next = ts[k], k
        else:
            out[k] = (ts[k_next] if k_next < len(ts) else ts[have][-1]) - (
                k_next - k) * period
    return out - ts[have][0]


def _due_by_count(changes: dict[str, Any], done: int, recorded: float) -> bool:
    """Whether a recorded change is applied before the step whose row says ``recorded``
    retunes: a law-independent change at once, the next retune when the count reached it."""
    return set(changes) <= _LAW_INDEPENDENT or recorded > done


def _step_notes(steps: np.ndarray) -> list[str]:
    """Why a re-simulation from these rows may not be the recorded run: the controller's
    first steps, or steps inside the run, are not in the log (its ``step`` counts)."""
    notes = []
    if len(steps) and steps[0] > 0:
        notes.append(f"the log starts at the controller's step {int(steps[0])}: its first "
                     f"{int(steps[0])} steps are not in the log, so the re-simulated law "
                     f"starts from its initial state, not from the recorded one")
    gaps = np.flatnonzero(np.diff(steps) > 1) if len(steps) > 1 else np.array([], int)
    if gaps.size:
        lost = int(np.sum(np.diff(steps)[gaps] - 1))
        notes.append(f"{lost} control step(s) missing from the log in {gaps.size} gap(s) "
                     f"(the first after step {int(steps[gaps[0]])}): the law state after "
                     f"them may differ from the recorded run's")
    return notes


def _controller_events(ctx: LogContext) -> list[tuple[int, dict]]:
    """(log time, changes) of the controller's recorded parameter events (a set that
    rclpy accepted, the no-ops included: rclpy publishes every accepted set)."""
    if "/parameter_events" not in ctx.reader.topics():
        return []
    node = ctx.config.get("nodes", {}).get("controller", ctx.prefix + "/controller")
    own = set(experiment.NODE_PARAMS["controller"])
    out = []
    for item in ctx.reader.messages(["/parameter_events"]):
        if item.message.node != node:
            continue
        changes = {prm.name: _parameter_value(prm.value) for prm in
                   item.message.changed_parameters if prm.name in own}
        if changes:
            out.append((item.log_time_ns, changes))
    return out


def _parameter_value(value: Any) -> Any:
    attr = _PARAMETER_TYPES.get(int(value.type))
    if attr is None:
        return None
    got = getattr(value, attr)
    return got.tolist() if isinstance(got, np.ndarray) else got
