"""``hyst-vsc resim LOG --actuator | --controller [--set NAME=VALUE ...]``: re-simulate a log.

LOG is a run log (bag directory or ``.mcap`` file) of a ROS run (recorder) or of an
offline run (``hyst-vsc simulate``).  Everything needed comes from the log itself: its
``hyst_vsc_ros.config`` metadata record (parameters of every node and the TRUE actuator
parameters) and its topics.  ROS-free.

``--actuator``
    Feed the recorded input sequence into a fresh actuator built from the log's
    configuration (``experiment.make_actuator`` with the logged TRUE parameters and
    initial state) and compare its outputs with the recorded u.  By default (``--source
    auto``) the inputs and outputs are the ``/actuator/state`` rows: the actuator's own
    (v, u) after each input it received, a rejected (non-finite) input included, so
    they pair up even when the recorder missed messages of ``/v`` or ``/u``.  A ROS log
    whose first row does not follow from the initial state (the recorder matched the
    actuator late) is re-simulated from that first recorded state.  ``--source topics``
    uses ``/v`` and ``/u`` instead (one u per finite v, in order), the only choice for
    logs without ``/actuator/state``.  For an unedited log the difference is 0 exactly.
    The actuator is the truth of the run: its parameters cannot be edited.

``--controller``
    Feed the recorded states (x1, x2 of each ``/controller/diagnostics`` row: the state
    the controller used at that step) into a fresh controller built from the log's
    controller parameters with the edits of ``--set`` (e.g. ``--set lambda=5``), step by
    step as the controller node does (``law.reset(initial.v)`` first; a stale step --
    ``stale`` = 1, also before the first joint state -- holds the last safe command
    without calling the law; a non-finite command or a failing law holds it too), and
    report how its v differs from the recorded v.  Parameter changes recorded
    in ``/parameter_events`` for the controller are applied (``ControlStep.retune``) at
    the step the controller applied them (the ``retunes`` count of its diagnostics
    rows; by log time in older logs), except for the names given with ``--set``.
    Without edits the difference is 0 for an offline log.  This is open loop: the
    states are the recorded ones, not the states the edited law would have produced.

Output: a table on stdout and ``OUT/resim.json`` (one entry per mode, kept when the
other mode runs later on the same log; OUT defaults to the log's parent directory);
``--plot`` adds ``OUT/resim_<mode>.png`` (recorded vs re-simulated, and the difference).
``--check`` makes the exit code 1 when the largest difference exceeds ``--tolerance``.
Errors (unreadable, foreign or incomplete logs, bad edits) exit with 2 and a message
naming the file and the missing topic or record.
"""

from __future__ import annotations

import argparse
import math
import sys
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from .. import experiment, topics
from ..argtypes import CommandParser
from ..core.control_step import DIAG_FIELDS, STATUS_CODES, ControlStep
from ..core.hysteresis import ExtendedHysteresis, HysteresisError, HysteresisParams
from ..experiment import ConfigError
from ..io.bag_reader import BagError
from ..io.runlog import CONFIG_RECORD, LogContext
from ..params_spec import step_limits
from ._common import add_set_argument, fail, parse_set
from .resim_output import compare, plot, write_json

__all__ = ["Comparison", "compare", "main", "resim_actuator", "resim_controller"]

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
        (``series`` is not JSON; :func:`main` drops it).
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
    return {"mode": "actuator", "log": str(ctx.path), "kind": ctx.kind, "source": source,
            "initial_state": initial, "true_hysteresis": params.as_dict(),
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
    events = _controller_events(ctx, set(edits))
    start = ctx.reader.start_ns or 0
    t = np.empty(len(items))
    v_rec = np.empty(len(items))
    v_new = np.empty(len(items))
    seg_rec = np.full(len(items), np.nan)
    seg_new = np.full(len(items), np.nan)
    applied = 0
    by_count = "retunes" in index
    for k, item in enumerate(items):
        row = np.asarray(item.message.data, dtype=float)
        # a change takes effect at the step whose row first counts it (by log time for
        # logs without the count)
        while events and (_due_by_count(events[0][1], len(step.retunes),
                                        row[index["retunes"]]) if by_count
                          else events[0][0] <= item.log_time_ns):
            _, changes = events.pop(0)
            p.update(changes)
            if not set(changes) <= _LAW_INDEPENDENT:
                step.retune(experiment.make_law(p), changes)
            applied += 1
        t[k] = (item.log_time_ns - start) * 1e-9
        v_rec[k] = row[index["v"]]
        if "segment" in index:
            seg_rec[k] = row[index["segment"]]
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
    if applied:
        ctx.warnings.append(f"applied {applied} recorded parameter change(s) of the "
                            "controller from /parameter_events")
    v_cmp = Comparison("v", t, v_rec, v_new)
    seg_cmp = Comparison("segment", t, seg_rec, seg_new)
    return {"mode": "controller", "log": str(ctx.path), "kind": ctx.kind, "edits": edits,
            "warnings": ctx.warnings,
            "comparisons": {"v": v_cmp.stats(), "segment": seg_cmp.stats()},
            "series": {"v": v_cmp, "segment": seg_cmp}}


def _due_by_count(changes: dict[str, Any], done: int, recorded: float) -> bool:
    """Whether a recorded change is applied before the step whose row says ``recorded``
    retunes: a law-independent change at once, the next retune when the count reached it."""
    return set(changes) <= _LAW_INDEPENDENT or recorded > done


def _controller_events(ctx: LogContext, skip: Iterable[str]) -> list[tuple[int, dict]]:
    """(log time, changes) of the controller's recorded parameter changes."""
    if "/parameter_events" not in ctx.reader.topics():
        return []
    node = ctx.config.get("nodes", {}).get("controller", ctx.prefix + "/controller")
    skip = set(skip)
    own = set(experiment.NODE_PARAMS["controller"])
    out = []
    for item in ctx.reader.messages(["/parameter_events"]):
        if item.message.node != node:
            continue
        changes = {prm.name: _parameter_value(prm.value) for prm in
                   item.message.changed_parameters if prm.name in own and prm.name not in skip}
        if changes:
            out.append((item.log_time_ns, changes))
    return out


def _parameter_value(value: Any) -> Any:
    attr = _PARAMETER_TYPES.get(int(value.type))
    if attr is None:
        return None
    got = getattr(value, attr)
    return got.tolist() if isinstance(got, np.ndarray) else got


def main(argv: list[str] | None = None) -> int:
    """``hyst-vsc resim``; exit code 0, 1 (``--check`` failed) or 2 (error)."""
    ap = CommandParser(prog="hyst-vsc resim", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("log", help="bag directory or .mcap file")
    mode = ap.add_mutually_exclusive_group(required=True)
    mode.add_argument("--actuator", action="store_true",
                      help="recorded v into a fresh actuator, compared with the recorded u")
    mode.add_argument("--controller", action="store_true",
                      help="recorded states into a fresh controller, compared with the "
                           "recorded v")
    add_set_argument(ap)
    ap.add_argument("--source", choices=("auto", "state", "topics"), default="auto",
                    help="--actuator: the /actuator/state rows (state), /v and /u (topics) "
                         "or state if the log has it (auto, default)")
    ap.add_argument("--out", default=None, help="output directory (default: beside the log)")
    ap.add_argument("--plot", action="store_true", help="also write resim_<mode>.png")
    ap.add_argument("--force", action="store_true",
                    help="overwrite a resim.json that belongs to another log")
    ap.add_argument("--check", action="store_true",
                    help="exit 1 if the largest difference exceeds --tolerance")
    ap.add_argument("--tolerance", type=float, default=0.0,
                    help="for --check (default 0: exactly equal)")
    args = ap.parse_args(argv)
    prog = "hyst-vsc resim"
    try:
        edits = parse_set(args.set)
        if args.actuator and edits:
            raise ConfigError("--set edits the controller (with --controller); the "
                              "actuator's parameters are the recorded truth")
        if args.actuator:
            result = resim_actuator(args.log, args.source)
        else:
            result = resim_controller(args.log, edits)
        log = Path(args.log)
        out = Path(args.out) if args.out else log.parent
        out.mkdir(parents=True, exist_ok=True)
        write_json(result, out / "resim.json", args.force)
        written = [out / "resim.json"]
        if args.plot:
            png = out / f"resim_{result['mode']}.png"
            plot(result, png)
            written.append(png)
    except (BagError, ConfigError, ValueError, FileExistsError, OSError,
            argparse.ArgumentTypeError) as err:
        return fail(prog, err)
    print(compare(result))
    for warning in result["warnings"]:
        print(f"warning: {warning}", file=sys.stderr)
    print("wrote " + " and ".join(str(p) for p in written))
    if args.check:
        worst = max(s["max_abs_diff"] + (math.inf if s["nonfinite_mismatch"] else 0.0)
                    for name, s in result["comparisons"].items() if name != "segment")
        if worst > args.tolerance:
            print(f"{prog}: check failed: max |diff| {worst:.4g} > {args.tolerance:g}",
                  file=sys.stderr)
            return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
