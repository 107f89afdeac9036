"""The control laws of N independent loops evaluated in one pass, per sample.

:class:`BatchLaws` takes the scalar law objects as built by
:func:`hyst_vsc_ros.experiment.make_law` (kinds may differ from run to run) and
computes, for states x (N, 2), what each law's ``compute`` would return: v, s, the
segment code (:data:`~hyst_vsc_ros.core.laws.SEGMENT_CODES`), Θ, feasibility, v_r^max
and v_l^min.  Theorem 3.1 / Lemma 3.1 laws run the law's own compiled kernel over N
(:func:`~hyst_vsc_ros.core.laws.decide_all`), their estimators by their class's batch
form (``type(law.estimator).batch(estimators)``); the baselines
(:mod:`~hyst_vsc_ros.core.baseline`) by element-wise forms with the scalar operations;
any other law run by run through :class:`ControlStep`.  Each run gives the scalar
numbers (tested).  Nominal plants: any registered 2-state model, by its
``batch_terms`` (or run by run with the scalar arithmetic), with the surface
s = x2 + λ (x1 - x_ref).  The reason strings of the scalar laws are not produced.
"""

from __future__ import annotations

import copy
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from .baseline import ClassicSMC, PDController
from .control_step import ControlStep
from .laws import SEGMENT_CODES, SlidingModeLaw, SlidingSurface, decide_all, law_table

__all__ = ["BatchLawOutput", "BatchLaws"]

_HOLD = SEGMENT_CODES["hold"]
_NAN = float("nan")


@dataclass
class BatchLawOutput:
    """One sample of N laws; every field has shape (N,)."""

    v: np.ndarray
    s: np.ndarray
    segment: np.ndarray  # int codes, SEGMENT_CODES
    theta: np.ndarray
    feasible: np.ndarray
    v_r_max: np.ndarray
    v_l_min: np.ndarray


def _scalar_terms(plants: Sequence[Any], rho: Sequence[Mapping[str, float]],
                  lam: np.ndarray) -> Callable[..., tuple[np.ndarray, ...]]:
    """(w, r, ρ) of plants whose model has no batch form: each run with the scalar
    law's own arithmetic (``hg2``, :meth:`Plant.delta_bound`; the same numbers)."""
    lams = [float(v) for v in lam]
    bounds = [dict(b) for b in rho]

    def terms(x1: np.ndarray, x2: np.ndarray) -> tuple[np.ndarray, ...]:
        n = len(x1)
        w, r, q = np.full(n, _NAN), np.full(n, _NAN), np.full(n, _NAN)
        for i, plant in enumerate(plants):
            a, b = float(x1[i]), float(x2[i])
            if not (math.isfinite(a) and math.isfinite(b)):
                continue
            h1, h2, g1, g2 = plant.hg2(a, b)
            lm = lams[i]
            w[i], r[i] = lm * h1 + 1.0 * h2, lm * g1 + 1.0 * g2
            q[i] = plant.delta_bound((a, b), (lm, 1.0), bounds[i])
        return w, r, q

    return terms


class _Nominal:
    """w = ds/dx h(x), r = ds/dx g(x) and ρ(x) of the nominal plants (batch form),
    grouped by model: each group by its model's ``batch_terms``, if it has one."""

    def __init__(self, plants: Sequence[Any], rho: Sequence[Mapping[str, float]],
                 lam: np.ndarray) -> None:
        groups: dict[type, list[int]] = {}
        for i, p in enumerate(plants):
            groups.setdefault(type(p), []).append(i)
        self.groups = []
        for cls, idx in groups.items():
            members = [plants[i] for i in idx]
            bounds = [rho[i] for i in idx]
            batch = getattr(cls, "batch_terms", None)
            fn = (batch if batch is not None else _scalar_terms)(members, bounds, lam[idx])
            self.groups.append((np.array(idx, dtype=np.intp), fn))

    def terms(self, x1: np.ndarray, x2: np.ndarray) -> tuple[np.ndarray, ...]:
        """(w, r, ρ) per run; same operations as Plant.h/g/delta_bound with ds = [λ, 1]."""
        if len(self.groups) == 1:
            w, r, q = self.groups[0][1](x1, x2)
            return w, np.broadcast_to(r, np.shape(x1)), q
        out = np.empty((3, len(x1)))
        for idx, fn in self.groups:
            for row, part in zip(out, fn(x1[idx], x2[idx]), strict=True):
                row[idx] = part
        return out[0], out[1], out[2]


def _surface(laws: Sequence[Any], what: str) -> tuple[np.ndarray, np.ndarray]:
    lam, ref = [], []
    for law in laws:
        surf = law.surface
        if not isinstance(surf, SlidingSurface):
            raise TypeError(f"batch {what} needs a SlidingSurface, got {type(surf).__name__}")
        lam.append(surf.lam)
        ref.append(surf.x_ref)
    return np.array(lam, dtype=float), np.array(ref, dtype=float)


class _SlidingGroup:
    """Theorem 3.1 / Lemma 3.1 laws (SlidingModeLaw), one estimator class: the law's
    own kernel over N (:func:`~hyst_vsc_ros.core.laws.decide_all`)."""

    def __init__(self, laws: Sequence[SlidingModeLaw]) -> None:
        lam, _ = _surface(laws, "sliding-mode law")
        self.nominal = _Nominal([law.plant for law in laws], [law.rho_plant for law in laws],
                                lam)
        self.table = law_table(laws)
        self.last_v = np.array([law.last_v for law in laws], dtype=float)
        est_cls = type(laws[0].estimator)
        if not callable(getattr(est_cls, "batch", None)):
            raise TypeError(f"{est_cls.__name__} has no batch(estimators) classmethod: the "
                            f"batch simulator needs its batch protocol (v_r_max, v_l_min, "
                            f"update, reset)")
        self.estimator = est_cls.batch([law.estimator for law in laws])

    def reset(self, v0: np.ndarray) -> None:
        self.last_v = np.asarray(v0, dtype=float).copy()
        self.estimator.reset(self.last_v)

    def compute(self, x1: np.ndarray, x2: np.ndarray) -> BatchLawOutput:
        """SlidingModeLaw.compute for every run (then the estimators are driven)."""
        v_r_max = np.ascontiguousarray(self.estimator.v_r_max(), dtype=float)
        v_l_min = np.ascontiguousarray(self.estimator.v_l_min(), dtype=float)
        n = len(x1)
        out = BatchLawOutput(v=np.empty(n), s=np.empty(n), segment=np.empty(n, np.intp),
                             theta=np.empty(n), feasible=np.empty(n, bool),
                             v_r_max=v_r_max, v_l_min=v_l_min)
        w, r, rho = (np.ascontiguousarray(np.broadcast_to(a, (n,)), dtype=float)
                     for a in self.nominal.terms(x1, x2))
        decide_all(self.table, np.ascontiguousarray(x1), np.ascontiguousarray(x2), w, r, rho,
                   v_r_max, v_l_min, self.last_v, out.v, out.s, out.segment, out.theta,
                   out.feasible)
        # a held run passes its last command, which is its estimator's input: no move
        self.estimator.update(out.v)
        return out


class _SMCGroup:
    """ClassicSMC baselines."""

    def __init__(self, laws: Sequence[ClassicSMC]) -> None:
        self.lam, self.x_ref = _surface(laws, "classic SMC")
        self.nominal = _Nominal([law.plant for law in laws], [law.rho_plant for law in laws],
                                self.lam)
        self.eps = np.array([law.epsilon for law in laws], dtype=float)
        self.eta = np.array([law.eta for law in laws], dtype=float)
        self.gain = np.array([law.actuator_gain for law in laws], dtype=float)
        self.v_max = np.array([np.inf if law.v_max is None else law.v_max for law in laws])
        self.last_v = np.array([law.last_v for law in laws], dtype=float)

    def reset(self, v0: np.ndarray) -> None:
        self.last_v = np.asarray(v0, dtype=float).copy()

    def compute(self, x1: np.ndarray, x2: np.ndarray) -> BatchLawOutput:
        s = x2 + self.lam * (x1 - self.x_ref)
        w, r, rho = self.nominal.terms(x1, x2)
        eps_pos = self.eps > 0
        sat = np.where(eps_pos, np.minimum(1.0, np.maximum(-1.0, s / np.where(
            eps_pos, self.eps, 1.0))), np.sign(s))
        v = -(w + (rho + self.eta) * sat) / (r * self.gain)
        v = np.where(np.isinf(self.v_max), v, np.minimum(self.v_max, np.maximum(-self.v_max, v)))
        hold = ~(np.isfinite(x1) & np.isfinite(x2) & np.isfinite(s)) | ~(
            np.isfinite(r) & (r > 0))
        v = np.where(hold, self.last_v, v)
        self.last_v = v
        nan = np.full_like(v, _NAN)
        return BatchLawOutput(v=v, s=s, segment=np.where(hold, _HOLD, SEGMENT_CODES["smc"]),
                              theta=nan, feasible=~hold, v_r_max=nan, v_l_min=nan.copy())


class _PDGroup:
    """PDController baselines."""

    def __init__(self, laws: Sequence[PDController]) -> None:
        self.kp = np.array([law.kp for law in laws], dtype=float)
        self.kd = np.array([law.kd for law in laws], dtype=float)
        self.x_ref = np.array([law.x_ref for law in laws], dtype=float)
        self.v_bias = np.array([law.v_bias for law in laws], dtype=float)
        self.v_max = np.array([np.inf if law.v_max is None else law.v_max for law in laws])
        has = [law.surface is not None for law in laws]
        self.has_surface = np.array(has)
        surf = [law if h else None for law, h in zip(laws, has, strict=True)]
        self.s_lam = np.array([s.surface.lam if s else 0.0 for s in surf], dtype=float)
        self.s_ref = np.array([s.surface.x_ref if s else 0.0 for s in surf], dtype=float)
        for law in laws:
            if law.surface is not None and not isinstance(law.surface, SlidingSurface):
                raise TypeError("batch PD reports s only for a SlidingSurface")

    def reset(self, v0: np.ndarray) -> None:
        pass

    def compute(self, x1: np.ndarray, x2: np.ndarray) -> BatchLawOutput:
        v = self.v_bias - self.kp * (x1 - self.x_ref) - self.kd * x2
        v = np.where(np.isinf(self.v_max), v, np.minimum(self.v_max, np.maximum(-self.v_max, v)))
        s = np.where(self.has_surface, x2 + self.s_lam * (x1 - self.s_ref), _NAN)
        nan = np.full_like(v, _NAN)
        return BatchLawOutput(v=v, s=s, segment=np.full(len(v), SEGMENT_CODES["pd"]),
                              theta=nan, feasible=np.ones(len(v), dtype=bool), v_r_max=nan,
                              v_l_min=nan.copy())


class _ScalarGroup:
    """Laws without a batch form: each run by a copy of its law, through
    :class:`~hyst_vsc_ros.core.control_step.ControlStep` as the scalar simulator runs it
    (the same numbers; a held or failed step gives v = nan, which the engine holds)."""

    def __init__(self, laws: Sequence[Any]) -> None:
        self.laws = laws
        self.steps: list[ControlStep] = []

    def reset(self, v0: np.ndarray) -> None:
        self.steps = [ControlStep(copy.deepcopy(law), float(v)) for law, v in
                      zip(self.laws, np.asarray(v0, dtype=float), strict=True)]

    def compute(self, x1: np.ndarray, x2: np.ndarray) -> BatchLawOutput:
        n = len(self.steps)
        rows = np.full((6, n), _NAN)
        seg, feas = np.full(n, _HOLD, dtype=np.intp), np.zeros(n, dtype=bool)
        for i, step in enumerate(self.steps):
            res = step.update(np.array([x1[i], x2[i]]))
            out = res.out
            rows[0, i] = res.v_raw if res.status == "ok" else _NAN
            if out is not None:
                rows[1:, i] = out.s, out.theta, out.v_r_max, out.v_l_min, 0.0
                seg[i], feas[i] = SEGMENT_CODES.get(out.segment, _HOLD), bool(out.feasible)
        return BatchLawOutput(v=rows[0], s=rows[1], segment=seg, theta=rows[2],
                              feasible=feas, v_r_max=rows[3], v_l_min=rows[4])


#: The batch form of each law class; a law of another class runs by :class:`_ScalarGroup`.
BATCH_FORMS: dict[type, Callable[[Sequence[Any]], Any]] = {
    SlidingModeLaw: _SlidingGroup, ClassicSMC: _SMCGroup, PDController: _PDGroup}


class BatchLaws:
    """N scalar laws evaluated together (module docstring); grouped by kind internally.

    Parameters
    ----------
    laws : sequence
        Scalar laws (read, not modified): those of :data:`BATCH_FORMS` in one pass,
        any other ``Controller`` run by run with its own ``compute``.
    """

    def __init__(self, laws: Sequence[Any]) -> None:
        keys: dict[tuple[type, type], list[int]] = {}
        for i, law in enumerate(laws):
            keys.setdefault((type(law), type(getattr(law, "estimator", None))), []).append(i)
        self.n = len(laws)
        self.groups = []
        for (kind, _), idx in keys.items():
            members = [laws[i] for i in idx]
            form = BATCH_FORMS.get(kind)
            group = form(members) if form is not None else _ScalarGroup(members)
            self.groups.append((np.array(idx, dtype=np.intp), group))
        self.single = len(self.groups) == 1

    def reset(self, v0: np.ndarray) -> None:
        """``law.reset(v0[i])`` for every law (the simulator's start)."""
        v0 = np.asarray(v0, dtype=float)
        for idx, group in self.groups:
            group.reset(v0 if self.single else v0[idx])

    def compute(self, x1: np.ndarray, x2: np.ndarray) -> BatchLawOutput:
        """``law.compute(x[i])`` for every law."""
        if self.single:
            return self.groups[0][1].compute(x1, x2)
        n = self.n
        out = BatchLawOutput(v=np.empty(n), s=np.empty(n), segment=np.empty(n, np.intp),
                             theta=np.empty(n), feasible=np.empty(n, bool),
                             v_r_max=np.empty(n), v_l_min=np.empty(n))
        for idx, group in self.groups:
            part = group.compute(x1[idx], x2[idx])
            for name in ("v", "s", "segment", "theta", "feasible", "v_r_max", "v_l_min"):
                getattr(out, name)[idx] = getattr(part, name)
        return out
