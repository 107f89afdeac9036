"""How the controller knows the actuator's working point without measuring u.

The laws of Section 3 need v_r^max (v_l^min): the largest (smallest) input at which a
rising (falling) input surely reaches the ascending (descending) boundary from the
current working point, with the worst parameters of the box.  ``working_point.method``
chooses the estimator:

``bound`` (:class:`WorkingPointBound`, the default) -- a guaranteed bound for EVERY
parameter set of the box and EVERY initial output in Sigma_B
(:mod:`.working_point_bound`; proof in docs/paper-and-code.md, section 4).

``bank`` (:class:`WorkingPointEstimator`) -- a bank of model actuators driven by the
controller's own commands: the nominal parameters plus ``bank_size - 1`` vertices of
the box, each started at the lowest and at the highest output possible at the initial
input.  v_r^max is the bank's largest ``rising_hit()`` + margin, v_l^min its smallest
``falling_hit()`` - margin: exact for the bank's members, NOT a bound over the box
(measured: 2.8 % of the steps of a Section 5 run hit later, by up to 0.056).  A live
change of the bounds rebuilds the bank at the current input with the whole loop
possible.
"""

from __future__ import annotations

import numpy as np

from .batch import BatchBank, BatchHysteresis, BatchParams
from .uncertainty import UncertaintyBox
from .working_point_bound import BatchWorkingPointBound, WorkingPointBound

__all__ = [
    "METHODS",
    "BatchWorkingPointBound",
    "WorkingPointBound",
    "WorkingPointEstimator",
    "make_estimator",
]

#: Estimator choices of ``working_point.method``.
METHODS: tuple[str, ...] = ("bound", "bank")


class WorkingPointEstimator:
    """Bank of model actuators giving v_r^max and v_l^min (see module docstring).

    Parameters
    ----------
    box : UncertaintyBox
        Nominal hysteresis and bounds (Assumption 2.1).
    bank_size : int
        Number of parameter sets (nominal + vertices); >= 1.
    seed : int
        Seed for choosing the vertices.
    margin : float
        Added to v_r^max and subtracted from v_l^min.
    v0 : float
        Input the actuator starts from.
    """

    def __init__(self, box: UncertaintyBox, bank_size: int = 32, seed: int = 0,
                 margin: float = 0.0, v0: float = 0.0) -> None:
        if bank_size < 1:
            raise ValueError(f"bank_size must be >= 1, got {bank_size}")
        if not margin >= 0:
            raise ValueError(f"margin must be >= 0, got {margin}")
        self.box = box
        self.margin = float(margin)
        sets = [box.nominal, *box.vertices(bank_size - 1, seed)]
        self._params = BatchParams(sets + sets)
        self._inv_rb = 1.0 / (self._params.m_r - self._params.m_b)
        self._inv_lt = 1.0 / (self._params.m_l - self._params.m_t)
        self._hits: tuple[float, float] | None = None
        self.bank = BatchHysteresis(self._params, v0)
        self.reset(v0)

    def reset(self, v0: float) -> None:
        """Start again at input ``v0`` with the output anywhere in Sigma_B."""
        v = np.full(len(self._params), float(v0))
        lo, hi = self._params.lower(v), self._params.upper(v)
        half = len(v) // 2
        u = np.concatenate([lo[:half], hi[half:]])
        self.bank.reset(v, u)
        self._hits = None

    @property
    def v(self) -> float:
        """The last input the bank was driven with."""
        return float(self.bank.v[0])

    def update(self, v: float) -> None:
        """Drive the bank with the command just sent to the actuator.

        Every member receives the same input (:meth:`BatchHysteresis.step`, the kernel
        :func:`~hyst_vsc_ros.core.kernels.move` of each member).
        """
        v = float(v)
        if not np.isfinite(v):
            raise ValueError(f"working-point estimator: non-finite command {v}")
        if v == float(self.bank.v[0]):
            return
        self.bank.step(np.full(len(self.bank), v))
        self._hits = None

    def _hit_extremes(self) -> tuple[float, float]:
        """(max rising hit, min falling hit) over the bank, one fused pass, cached per input.

        Same formulas as :meth:`BatchHysteresis.rising_hit` / ``falling_hit``.
        """
        if self._hits is None:
            p, v, u = self._params, self.bank.v, self.bank.u
            outside = (v >= p.v3) | (v <= p.v4)
            r_v = p.m_r * (v - p.c_r)
            l_v = p.m_l * (v - p.c_l)
            lo = np.maximum(p.m_b * v + p.c_b, r_v)
            hi = np.minimum(p.m_t * v + p.c_t, l_v)
            tol = 1e-9 * (1.0 + np.abs(u))
            rise = np.minimum(v + (u - r_v) * self._inv_rb, p.v3)
            fall = np.maximum(v - (l_v - u) * self._inv_lt, p.v4)
            rise = np.where(outside | (u <= lo + tol), v, rise)
            fall = np.where(outside | (u >= hi - tol), v, fall)
            self._hits = (float(rise.max()), float(fall.min()))
        return self._hits

    def v_r_max(self) -> float:
        """Worst-case input at which a rising v reaches the ascending boundary."""
        return self._hit_extremes()[0] + self.margin

    def v_l_min(self) -> float:
        """Worst-case input at which a falling v reaches the descending boundary."""
        return self._hit_extremes()[1] - self.margin

    # -------------------------------------------------- batch protocol (core.batch_sim)
    @classmethod
    def batch(cls, estimators: list[WorkingPointEstimator]) -> BatchBank:
        """The estimators of N controllers as one batch object (same numbers, see
        :class:`~hyst_vsc_ros.core.batch.BatchBank`): ``v_r_max()``, ``v_l_min()`` (N,),
        ``update(v)``, ``reset(v0)``.  Used by :func:`~hyst_vsc_ros.core.batch_sim.
        simulate_batch`; another estimator class provides its own ``batch``."""
        return BatchBank.from_estimators(estimators)



def make_estimator(method: str, box: UncertaintyBox, *, bank_size: int = 32,
                   bank_seed: int = 0, margin: float = 0.0, v0: float = 0.0
                   ) -> WorkingPointBound | WorkingPointEstimator:
    """The estimator of ``working_point.method``: ``bound`` (default) or ``bank``."""
    if method == "bound":
        return WorkingPointBound(box, margin, v0)
    if method == "bank":
        return WorkingPointEstimator(box, bank_size, bank_seed, margin, v0)
    raise ValueError(f"working_point.method must be one of {', '.join(METHODS)}; got {method!r}")
