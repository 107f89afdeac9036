"""One control step: state in (or none), command v and one diagnostics row out (ROS-free).

Every caller that decides what a control sample does uses this object: the controller
node (:mod:`hyst_vsc_ros.nodes.controller_node`), the offline simulator
(:func:`hyst_vsc_ros.core.simulate.simulate`) and the re-simulation of a log
(``hyst-vsc resim --controller``).  As in ros2_controllers' single ``update()``, the
whole per-sample policy lives in :meth:`ControlStep.update`: v = law.compute(x_k)
(status ``ok``), or the last safe command held when there is no state yet, the state is
stale or not plausible (the law is not called), or the law fails or returns a non-finite
v; a v beyond ``v_max`` is clipped.  The last safe command starts at ``v0``
(``initial.v``), so ``v`` is never NaN or inf.  Every row counts the rejected states
and the clipped commands so far (:meth:`ControlStep.count_rejected` for a state dropped
without a step).  A law with ``decide(x)`` and ``commit(out)`` is called as the two, with
the command handed to the optional ``send`` in between (a node publishes v before the
law's bookkeeping; the outputs are the same).  A live parameter change goes through
:meth:`ControlStep.retune` (the new law takes over the old one's knowledge of the
actuator, from the next step on).

The diagnostics schema is defined here once: :data:`DIAG_FIELDS` (the order of a
``controller/diagnostics`` row) and :data:`STATUS_CODES`; segments are coded with
:data:`hyst_vsc_ros.core.laws.SEGMENT_CODES`.  Each status with its code, and the rules
of hold, send and retune: docs/log-format.md ("The status of a control step").
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from typing import Any

from .laws import SEGMENT_CODES, LawOutput

__all__ = ["DIAG_FIELDS", "STATUS_CODES", "ControlStep", "Retune", "StepOutput", "carry_over",
           "rejection_message"]

#: Field order of one diagnostics row (``controller/diagnostics``, its
#: ``layout.dim[0].label`` comma-joined).  t_state: stamp of the state used [s] (NaN:
#: none); segment: ``SEGMENT_CODES``; feasible, stale: 0/1; status: :data:`STATUS_CODES`;
#: step: index of the step (0 for the first call of :meth:`ControlStep.update`);
#: retunes: live parameter changes applied before this step (a re-simulation applies
#: the i-th recorded change at the first row whose count reaches i); rejected, clipped:
#: states rejected and commands clipped up to this step (counts, docs/ros-guide.md).
DIAG_FIELDS: tuple[str, ...] = (
    "t_state", "x1", "x2", "s", "v", "segment", "theta", "feasible", "v_r_max", "v_l_min",
    "sigma", "stale", "status", "step", "retunes", "rejected", "clipped",
)

#: Numeric status of a step, in :data:`DIAG_FIELDS` ``status``.
STATUS_CODES: dict[str, int] = {"ok": 0, "no_state": 1, "stale": 2, "nonfinite": 3,
                                "law_failed": 4, "rejected": 5, "clipped": 6}


_NAN = float("nan")
_HOLD = float(SEGMENT_CODES["hold"])


@dataclass(slots=True)
class StepOutput:
    """What one :meth:`ControlStep.update` decided.

    ``v`` the command to send (always finite), ``v_raw`` the law's own output (NaN if
    the law was not called or failed), ``status`` a key of :data:`STATUS_CODES`,
    ``message`` why it held ('' for ``ok``), ``out`` the law's :class:`LawOutput`
    (None if not called or failed), ``t_state``, ``x`` the state used, ``step`` its
    index.
    """

    v: float
    v_raw: float
    status: str
    message: str
    out: LawOutput | None
    t_state: float
    x: Sequence[float] | None
    step: int
    retunes: int = 0
    rejected: int = 0
    clipped: int = 0

    @property
    def stale(self) -> bool:
        """The law did not run on a fresh state (no state yet, or a stale one)."""
        return self.status in ("no_state", "stale")

    def row(self) -> list[float]:
        """The diagnostics row in :data:`DIAG_FIELDS` order (NaN: not computed)."""
        x1, x2 = (_NAN, _NAN) if self.x is None else (float(self.x[0]), float(self.x[1]))
        head = [self.t_state, x1, x2]
        out = self.out
        if out is None:
            body = [_NAN, self.v, _HOLD, _NAN, 0.0, _NAN, _NAN, _NAN]
        else:
            body = [float(out.s), self.v, float(SEGMENT_CODES.get(out.segment, _HOLD)),
                    float(out.theta), float(bool(out.feasible)), float(out.v_r_max),
                    float(out.v_l_min), float(out.sigma)]
        return [*head, *body, float(self.stale), float(STATUS_CODES[self.status]),
                float(self.step), float(self.retunes), float(self.rejected),
                float(self.clipped)]


@dataclass(frozen=True)
class Retune:
    """A parameter change: the step it took effect at and the changed values."""

    step: int
    changes: dict[str, Any]


@dataclass
class ControlStep:
    """The per-sample policy of the module docstring around one control law.

    Parameters
    ----------
    law : Controller
        ``compute(x) -> LawOutput`` and ``reset(v0)`` (``SlidingModeLaw`` or a baseline).
    v0 : float
        The command held before the first fresh state (``initial.v``); ``law.reset(v0)``
        is called unless ``reset`` is False.
    stale_limit : float
        A state whose age (as given to :meth:`update`) exceeds this many seconds is
        stale (inf: never).
    v_max : float
        Bound of every command sent: a finite v beyond it is sent as ±v_max (``clipped``;
        inf: none).  The nodes and the runs that must equal them take the parameter's
        (:func:`hyst_vsc_ros.params_spec.step_limits`).
    state_bound : float
        A state with a non-finite entry or one beyond ±state_bound is ``rejected`` (inf:
        only non-finite ones); also from the parameter in the nodes.
    """

    law: Any
    v0: float = 0.0
    stale_limit: float = math.inf
    reset: bool = True
    v_max: float = math.inf
    state_bound: float = math.inf
    v_safe: float = field(init=False)
    steps: int = field(init=False, default=0)
    retunes: list[Retune] = field(init=False, default_factory=list)
    rejected: int = field(init=False, default=0)
    clipped: int = field(init=False, default=0)

    def __post_init__(self) -> None:
        self.v0 = float(self.v0)
        if not math.isfinite(self.v0):
            raise ValueError(f"v0 must be finite, got {self.v0}")
        if not (self.stale_limit > 0):
            raise ValueError(f"stale_limit must be > 0, got {self.stale_limit}")
        for name in ("v_max", "state_bound"):
            value = float(getattr(self, name))
            if not value > 0:
                raise ValueError(f"{name} must be > 0, got {value}")
            setattr(self, name, value)
        if abs(self.v0) > self.v_max:
            raise ValueError(f"v0 = {self.v0} is beyond v_max = {self.v_max}")
        self.v_safe = self.v0
        if self.reset:
            self.law.reset(self.v0)

    def update(self, x: Sequence[float] | None, t_state: float = _NAN,
               age: float = 0.0, send: Callable[[float], object] | None = None
               ) -> StepOutput:
        """One step: the command for state ``x`` (None: no state yet).

        Parameters
        ----------
        x : sequence of float or None
            The newest state; a non-finite entry or one beyond ``state_bound`` makes the
            step ``rejected`` (a message that is no state is the caller's to drop and
            :meth:`count_rejected`).
        t_state : float
            Its stamp [s] (recorded in the row).
        age : float
            Seconds since it was received (0 for an event-driven step).
        send : callable, optional
            Called once with the command, as soon as it is decided: before the law's
            bookkeeping (its ``commit``, e.g. the working-point estimator) and before the
            diagnostics are built, so that a node's publish of v waits for neither.
            The outputs and the law's state are the same with or without it.
        """
        k = self.steps
        self.steps = k + 1
        n = len(self.retunes)
        if x is None:
            return self._held(send, "no_state", f"no state yet; holding v={self.v_safe:.6g}",
                              _NAN, None, t_state, None, k, n)
        why = self.implausible(x)
        if why:
            self.rejected += 1
            return self._held(send, "rejected",
                              rejection_message(why, self.v_safe, self.rejected), _NAN, None,
                              t_state, x, k, n)
        if age > self.stale_limit:
            return self._held(send, "stale", f"state is stale ({age * 1e3:.1f} ms old, "
                              f"limit {self.stale_limit * 1e3:.1f} ms); holding "
                              f"v={self.v_safe:.6g}", _NAN, None, t_state, x, k, n)
        law = self.law
        decide, commit = getattr(law, "decide", None), getattr(law, "commit", None)
        if decide is None or commit is None:  # a one-phase law: compute does both
            decide, commit = law.compute, None
        try:
            out = decide(x)
            v_raw = float(out.v)
        except Exception as err:  # never let a law failure stop the loop
            return self._held(send, "law_failed", f"law failed: {type(err).__name__}: {err}; "
                              f"holding v={self.v_safe:.6g}", _NAN, None, t_state, x, k, n)
        if not math.isfinite(v_raw):
            return self._held(send, "nonfinite",
                              f"law gave v={v_raw}; holding v={self.v_safe:.6g}", v_raw, out,
                              t_state, x, k, n)
        v, status, message = v_raw, "ok", ""
        if abs(v_raw) > self.v_max:
            v = math.copysign(self.v_max, v_raw)
            self.clipped += 1
            status, message = "clipped", (f"law gave v={v_raw:.6g}, beyond v_max="
                                          f"{self.v_max:.6g}; sending v={v:.6g} "
                                          f"({self.clipped} clipped so far)")
            out = replace(out, v=v)  # the law books the command that was sent
        self.v_safe = v
        if send is not None:
            send(v)
        if commit is not None:
            try:
                commit(out)
            except Exception as err:  # v is out: say so, and keep it as the safe command
                return StepOutput(v, v_raw, "law_failed",
                                  f"law failed after its command v={v:.6g} was sent: "
                                  f"{type(err).__name__}: {err}", None, t_state, x, k, n,
                                  self.rejected, self.clipped)
        return StepOutput(v, v_raw, status, message, out, t_state, x, k, n, self.rejected,
                          self.clipped)

    def implausible(self, x: Sequence[float]) -> str:
        """Why state ``x`` is not plausible ('' if it is): a non-finite entry, or one
        beyond ``state_bound``."""
        bound = self.state_bound
        for a in x:
            if not abs(a) <= bound:  # NaN compares False
                return (f"non-finite state x={_fmt(x)}" if not math.isfinite(a) else
                        f"state x={_fmt(x)} beyond state_bound={bound:.6g}")
        return ""

    def count_rejected(self) -> int:
        """Count a state dropped without a step (the next row shows it); the count."""
        self.rejected += 1
        return self.rejected

    def _held(self, send: Callable[[float], object] | None, status: str, message: str,
              v_raw: float, out: LawOutput | None, t_state: float,
              x: Sequence[float] | None, k: int, n: int) -> StepOutput:
        """A step that holds the last safe command (sent first, if there is ``send``)."""
        if send is not None:
            send(self.v_safe)
        return StepOutput(self.v_safe, v_raw, status, message, out, t_state, x, k, n,
                          self.rejected, self.clipped)

    def retune(self, new_law: Any, changes: Mapping[str, Any] | None = None) -> Retune:
        """Use ``new_law`` from the next step on, keeping what the old law knows.

        See :func:`carry_over`.  Returns (and keeps in :attr:`retunes`) the step index the change
        takes effect at.
        """
        carry_over(new_law, self.law)
        self.law = new_law
        event = Retune(self.steps, dict(changes or {}))
        self.retunes.append(event)
        return event


def rejection_message(why: str, v_safe: float, count: int) -> str:
    """The message of a ``rejected`` step (``why``: :meth:`ControlStep.implausible`)."""
    return f"rejected state: {why}; holding v={v_safe:.6g} ({count} rejected so far)"


def _fmt(x: Sequence[float]) -> str:
    return "(" + ", ".join(f"{float(a):.6g}" for a in x) + ")"


def carry_over(new: Any, old: Any) -> None:
    """Give law ``new`` what law ``old`` knows of the actuator (a live retune).

    ``new.carry_state_from(old)`` if the new law has it (``SlidingModeLaw``); otherwise
    ``new.reset(old.last_v)`` when the old law has a finite last command.
    """
    carry = getattr(new, "carry_state_from", None)
    if carry is not None:
        carry(old)
        return
    last = getattr(old, "last_v", None)
    if last is not None and math.isfinite(last):
        new.reset(last)
