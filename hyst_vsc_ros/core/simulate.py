"""Offline closed loop: sampled controller → hysteresis actuator → continuous plant.

The same objects the ROS nodes use, in one process.  At each control sample
t_k = k T (T = ``control_period``)::

    v_k   = ControlStep.update(x_k).v      # the law (Lemma 3.1, Theorem 3.1 or a
                                           # baseline); v_{k-1} held if not finite or
                                           # the law raised (flagged in ``nonfinite_v``)
    u_k   = actuator.step(v_k)             # exact hysteresis map, eqs. (4)-(6)
    x_{k+1} = x(t_{k+1}) of x' = f_true(x, u_k) from x_k   (ZOH, RK4 with sub-step dt)

Samples k = 0 .. K-1 with K = round(duration / T) + 1, so the last row is at
t = duration (the controller and actuator are evaluated there too; its u is not
integrated).  A non-finite command never reaches the actuator: the previous applied
input is held (v_{-1} is the actuator's initial input).  The run stops early, with
``diverged = True``, if the state becomes non-finite or exceeds ``max_state``.  A
configuration the compiled loop knows (:func:`~.closed_loop.supported`) runs there
(:mod:`.closed_loop`, the same numbers), any other in this module's Python loop.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field, fields
from typing import Any, Protocol

import numpy as np

from . import closed_loop
from .control_step import STATUS_CODES, ControlStep, rejection_message
from .hysteresis import ExtendedHysteresis
from .laws import SEGMENT_CODES, SlidingModeLaw, SlidingSurface
from .metrics import classify_array
from .plants import Plant, make_zoh

__all__ = ["LABELS", "Actuator", "SimResult", "simulate"]

#: The segment name of each code of :data:`~.laws.SEGMENT_CODES` (an object array).
LABELS = np.empty(max(SEGMENT_CODES.values()) + 1, dtype=object)
for _name, _code in SEGMENT_CODES.items():
    LABELS[_code] = _name
_HOLD, _REJECTED, _OK = SEGMENT_CODES["hold"], STATUS_CODES["rejected"], STATUS_CODES["ok"]


class Actuator(Protocol):
    """What the loop needs of an actuator (``ExtendedHysteresis`` is one)."""

    @property
    def state(self) -> tuple[float, float]: ...

    def step(self, v: float) -> float: ...


_ARRAY_FIELDS = ("t", "x", "v", "u", "s", "segment", "theta", "feasible", "region",
                 "v_raw", "nonfinite_v", "reason", "v_r_max", "v_l_min")


@dataclass
class SimResult:
    """A closed-loop run, one row per control sample (see the module docstring).

    Arrays (K = number of samples): ``t`` (K,), ``x`` (K, n), ``v`` applied input,
    ``u`` actuator output, ``s`` sliding variable, ``segment`` (str) and ``theta`` used
    by the law, ``feasible`` (bool), ``region`` (actuator region of (v_k, u_k):
    ``'interior'`` or a segment name, ``''`` if the actuator cannot tell), ``v_raw``
    the controller's own output (may be nan), ``nonfinite_v`` (bool, v_raw was not
    finite and the previous input was held), ``reason`` (str), ``v_r_max``, ``v_l_min``.
    """

    t: np.ndarray
    x: np.ndarray
    v: np.ndarray
    u: np.ndarray
    s: np.ndarray
    segment: np.ndarray
    theta: np.ndarray
    feasible: np.ndarray
    region: np.ndarray
    v_raw: np.ndarray
    nonfinite_v: np.ndarray
    reason: np.ndarray
    v_r_max: np.ndarray
    v_l_min: np.ndarray
    state_names: tuple[str, ...] = ()
    control_period: float = float("nan")
    dt: float = float("nan")
    diverged: bool = False
    wall_time: float = float("nan")
    meta: dict[str, Any] = field(default_factory=dict)
    #: ``segment`` as codes of :data:`~.laws.SEGMENT_CODES` when the run has them (the
    #: compiled loop), for the metrics' counts; None otherwise.
    segment_code: np.ndarray | None = field(default=None, repr=False, compare=False)

    def __len__(self) -> int:
        return len(self.t)

    def to_dict(self) -> dict[str, Any]:
        """Arrays and scalars as a flat dict (``np.savez(**r.to_dict())`` works).

        String arrays are converted to fixed-width unicode so no pickling is needed.
        """
        out: dict[str, Any] = {}
        for name in _ARRAY_FIELDS:
            arr = getattr(self, name)
            out[name] = arr.astype(str) if arr.dtype == object else arr
        out["state_names"] = np.array(self.state_names, dtype=str)
        out["control_period"] = self.control_period
        out["dt"] = self.dt
        out["diverged"] = self.diverged
        out["wall_time"] = self.wall_time
        return out

    @classmethod
    def from_arrays(cls, t: Any, x: Any, v: Any, u: Any, **rest: Any) -> SimResult:
        """Build from arrays (e.g. a recorded ROS log or :meth:`to_dict` output).

        Only t, x, v, u are required; missing arrays are filled with nan / ``''`` /
        True / False; ``v_raw`` defaults to ``v``.  Unknown keys raise TypeError.
        """
        t = np.asarray(t, dtype=float)
        k = len(t)
        x = np.asarray(x, dtype=float)
        if x.ndim == 1:
            x = x[:, None]
        v = np.asarray(v, dtype=float)
        u = np.asarray(u, dtype=float)
        for name, arr in (("x", x), ("v", v), ("u", u)):
            if len(arr) != k:
                raise ValueError(f"{name} has {len(arr)} samples, t has {k}")
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(rest) - known)
        if unknown:
            raise TypeError(f"unknown SimResult fields {unknown}")
        defaults: dict[str, Callable[[], np.ndarray]] = {
            "s": lambda: np.full(k, np.nan),
            "segment": lambda: np.full(k, "", dtype=object),
            "theta": lambda: np.full(k, np.nan),
            "feasible": lambda: np.ones(k, dtype=bool),
            "region": lambda: np.full(k, "", dtype=object),
            "v_raw": lambda: v.copy(),
            "nonfinite_v": lambda: np.zeros(k, dtype=bool),
            "reason": lambda: np.full(k, "", dtype=object),
            "v_r_max": lambda: np.full(k, np.nan),
            "v_l_min": lambda: np.full(k, np.nan),
        }
        dtypes = {"segment": object, "region": object, "reason": object,
                  "feasible": bool, "nonfinite_v": bool}
        arrays = {}
        for name, make in defaults.items():
            if name in rest and rest[name] is not None:
                arr = np.asarray(rest.pop(name), dtype=dtypes.get(name, float))
                if dtypes.get(name) is object:
                    arr = np.array([str(a) for a in arr], dtype=object)
                if len(arr) != k:
                    raise ValueError(f"{name} has {len(arr)} samples, t has {k}")
                arrays[name] = arr
            else:
                rest.pop(name, None)
                arrays[name] = make()
        scalars = {}
        if "state_names" in rest:
            scalars["state_names"] = tuple(str(s) for s in np.atleast_1d(rest.pop("state_names")))
        for name in ("control_period", "dt", "wall_time"):
            if name in rest:
                scalars[name] = float(rest.pop(name))
        if "diverged" in rest:
            scalars["diverged"] = bool(rest.pop("diverged"))
        if "meta" in rest:
            scalars["meta"] = dict(rest.pop("meta"))
        return cls(t=t, x=x, v=v, u=u, **arrays, **scalars)


def _obj(values: list[Any]) -> np.ndarray:
    """A 1-D object array of the values (strings stay Python str)."""
    arr = np.empty(len(values), dtype=object)
    arr[:] = values
    return arr


def _surface_fn(surface: Any) -> Callable[[np.ndarray], float] | None:
    if surface is None:
        return None
    if hasattr(surface, "value"):
        return surface.value
    if callable(surface):
        return surface
    raise TypeError("surface must be callable or have a value(x) method")


def simulate(plant_true: Plant, actuator: Actuator, controller: Any, x0: Any,
             duration: float, control_period: float = 1e-3, dt: float = 1e-4,
             surface: Any = None, *, reset_controller: bool = True,
             max_state: float = 1e6, meta: Mapping[str, Any] | None = None,
             step_limits: Mapping[str, float] | None = None,
             compiled: bool | None = None) -> SimResult:
    """Run the sampled closed loop (module docstring) and record every sample.

    Parameters
    ----------
    plant_true : Plant
        The plant with its TRUE parameters.
    actuator : Actuator
        E.g. ``ExtendedHysteresis(true_params, v0)``; stepped in place (its final state
        is the state after the run).
    controller : Controller
        ``compute(x) -> LawOutput``; if ``reset_controller``, ``reset(v0)`` is called
        first with the actuator's initial input v0.
    x0 : array (n,)
    duration, control_period, dt : float
        Run length, sampling period T and RK4 sub-step (the last sub-step of each
        period is shortened to land on t_{k+1}).
    surface : callable or object with ``value(x)``, optional
        If given, s is recorded as surface(x_k); otherwise the controller's ``out.s``.
    max_state : float
        Stop (``diverged``) when any |x_i| exceeds it or is not finite (finite, > 0).
    step_limits : mapping, optional
        ``v_max`` and ``state_bound`` of the control step (:class:`ControlStep`; its
        defaults otherwise), as the controller node has them.
    compiled : bool, optional
        The compiled loop (True: raise TypeError if it cannot run this configuration) or
        the Python loop (False); default: the compiled one when it can.
    """
    x = tuple(float(a) for a in np.asarray(x0, dtype=float).ravel())
    if len(x) != plant_true.n:
        raise ValueError(f"x0 has {len(x)} entries, the plant has {plant_true.n} states")
    if not all(math.isfinite(a) for a in x):
        raise ValueError(f"x0 must be finite, got {x}")
    if not (math.isfinite(duration) and duration >= 0):
        raise ValueError(f"duration must be finite and >= 0, got {duration}")
    if not (math.isfinite(max_state) and max_state > 0):
        raise ValueError(f"max_state must be finite and > 0, got {max_state}")
    step = ControlStep(controller, float(actuator.state[0]), reset=reset_controller,
                       **dict(step_limits or {}))
    info = dict(state_names=tuple(plant_true.state_names), control_period=float(control_period),
                dt=float(dt), meta=dict(meta or {}))
    if compiled is not False:
        why = (closed_loop.supported(plant_true, actuator, controller)
               or ("" if surface is None or type(surface) is SlidingSurface
                   else "a custom surface"))
        if not why:
            return _compiled(plant_true, actuator, step, x, duration, control_period, dt,
                             surface, max_state, info)
        if compiled:
            raise TypeError(f"the compiled loop cannot run this configuration: {why}")
    return _python(plant_true, actuator, step, x, duration, control_period, dt, surface,
                   max_state, info)


def _compiled(plant: Plant, actuator: ExtendedHysteresis, step: ControlStep,
              x: tuple[float, ...], duration: float, control_period: float, dt: float,
              surface: Any, max_state: float, info: dict[str, Any]) -> SimResult:
    """The run in the compiled loop (:mod:`.closed_loop`, N = 1); the actuator and the
    law are left as the Python loop leaves them."""
    law = step.law
    kernel, setup, state, rec = closed_loop.prepare(
        [plant], [actuator], [law], np.array([x]), duration, control_period, dt,
        max_state=max_state, v_max=step.v_max, state_bound=step.state_bound,
        surface=surface, reset=False)
    start = time.perf_counter()
    kernel(setup, state, rec, 0, setup.n_steps + 1)
    closed_loop.write_back(state, actuator, law)
    k = int(rec.last[0]) + 1
    xs = rec.x[0, :k].copy()
    v, u, seg, status = rec.v[0, :k], rec.u[0, :k], rec.segment[0, :k], rec.status[0, :k]
    v_raw, vr, vl = rec.v_raw[0, :k], rec.v_r_max[0, :k], rec.v_l_min[0, :k]
    reason = _obj([""] * k)
    rejected, scratch = 0, np.zeros((2, 6, 3))
    for j in np.flatnonzero((seg == _HOLD) | (status == _REJECTED)).tolist():
        if status[j] == _REJECTED:  # the messages of ControlStep and the law's fallbacks
            rejected += 1
            reason[j] = rejection_message(step.implausible(xs[j]), float(v[j]), rejected)
        elif type(law) is SlidingModeLaw:
            reason[j] = law.decide_at(xs[j], float(vr[j]), float(vl[j]), float(v_raw[j]),
                                      scratch).reason
        else:
            reason[j] = law.evaluate(xs[j], float(v_raw[j])).reason
    region = classify_array(actuator.params, v, u)
    return SimResult(
        t=np.arange(k) * control_period, x=xs, v=v.copy(), u=u.copy(), s=rec.s[0, :k].copy(),
        segment=LABELS[seg], theta=rec.theta[0, :k].copy(),
        feasible=rec.feasible[0, :k].copy(), region=region, v_raw=v_raw.copy(),
        nonfinite_v=status != _OK, reason=reason, v_r_max=vr.copy(), v_l_min=vl.copy(),
        diverged=bool(rec.diverged[0]), wall_time=time.perf_counter() - start,
        segment_code=seg.copy(), **info)


def _python(plant_true: Plant, actuator: Actuator, step: ControlStep, x: tuple[float, ...],
            duration: float, control_period: float, dt: float, surface: Any,
            max_state: float, info: dict[str, Any]) -> SimResult:
    """The run in Python, through :meth:`ControlStep.update` sample by sample."""
    advance = make_zoh(plant_true, control_period, dt)
    n_steps = round(duration / control_period)
    s_fn = _surface_fn(surface)
    # regions of an ExtendedHysteresis are classified after the run, vectorised
    exact_params = actuator.params if isinstance(actuator, ExtendedHysteresis) else None
    region_fn = None if exact_params is not None else getattr(actuator, "region", None)

    cols: dict[str, list[Any]] = {name: [] for name in _ARRAY_FIELDS}
    ts, xs, vs, us, ss = cols["t"], cols["x"], cols["v"], cols["u"], cols["s"]
    segs, ths, feas, regs = cols["segment"], cols["theta"], cols["feasible"], cols["region"]
    raws, bad, why = cols["v_raw"], cols["nonfinite_v"], cols["reason"]
    vrs, vls = cols["v_r_max"], cols["v_l_min"]
    nan = math.nan
    diverged = False
    two = len(x) == 2
    start = time.perf_counter()
    for k in range(n_steps + 1):
        xa = np.array(x)
        res = step.update(xa)
        v = res.v
        out = res.out
        bad.append(res.status != "ok")
        u = float(actuator.step(v))
        ts.append(k * control_period)
        xs.append(x)
        vs.append(v)
        us.append(u)
        raws.append(res.v_raw)
        if out is None:  # the law raised: held, nothing of the law to record
            ss.append(float(s_fn(xa)) if s_fn is not None else nan)
            segs.append("hold")
            ths.append(nan)
            feas.append(False)
            why.append(res.message)
            vrs.append(nan)
            vls.append(nan)
        else:
            ss.append(float(s_fn(xa)) if s_fn is not None else float(out.s))
            segs.append(out.segment)
            ths.append(out.theta)
            feas.append(bool(out.feasible))
            why.append(out.reason)
            vrs.append(out.v_r_max)
            vls.append(out.v_l_min)
        if region_fn is not None:
            regs.append(region_fn())
        if k == n_steps:
            break
        try:
            x = advance(x, u)
        except (ValueError, OverflowError):  # the state left the floats within the period
            diverged = True  # (math.sin(inf) raises): as the batch simulator, diverged
            break
        # nan compares False, so this also catches non-finite states
        if two:
            if not (abs(x[0]) <= max_state and abs(x[1]) <= max_state):
                diverged = True
                break
        elif not all(abs(a) <= max_state for a in x):
            diverged = True
            break
    if exact_params is not None:
        region = classify_array(exact_params, vs, us)
    else:
        region = _obj(regs) if region_fn is not None else _obj([""] * len(ts))
    wall = time.perf_counter() - start

    return SimResult(
        t=np.array(ts), x=np.array(xs, dtype=float).reshape(len(ts), plant_true.n),
        v=np.array(vs), u=np.array(us), s=np.array(ss, dtype=float), segment=_obj(segs),
        theta=np.array(ths, dtype=float), feasible=np.array(feas, dtype=bool),
        region=region, v_raw=np.array(raws), nonfinite_v=np.array(bad, dtype=bool),
        reason=_obj(why), v_r_max=np.array(vrs, dtype=float),
        v_l_min=np.array(vls, dtype=float), diverged=diverged, wall_time=wall, **info)
