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

from .batch import BatchBank, BatchParams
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
    """Bank of model actuators giving v_r^max and v_l^min (see module docstring): the
    batch bank :class:`~hyst_vsc_ros.core.batch.BatchBank` (its compiled kernel) of one
    controller.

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
        sets = [box.nominal, *box.vertices(bank_size - 1, seed)]
        self._params = BatchParams(sets + sets)
        self._bank = BatchBank([self._params], [float(margin)], [float(v0)],
                               [np.zeros(len(self._params))])
        self.reset(v0)

    @property
    def margin(self) -> float:
        return float(self._bank.margin[0])

    @margin.setter
    def margin(self, value: float) -> None:
        self._bank.margin[0] = float(value)

    def reset(self, v0: float) -> None:
        """Start again at input ``v0`` with the output anywhere in Sigma_B."""
        self._bank.reset(float(v0))

    @property
    def v(self) -> float:
        """The last input the bank was driven with."""
        return float(self._bank.v[0])

    @property
    def u(self) -> np.ndarray:
        """The outputs of the bank's members."""
        return self._bank.u[0].copy()

    def update(self, v: float) -> None:
        """Drive the bank with the command just sent to the actuator (each member by the
        kernel :func:`~hyst_vsc_ros.core.kernels.move`)."""
        v = float(v)
        if not np.isfinite(v):
            raise ValueError(f"working-point estimator: non-finite command {v}")
        if v != self.v:
            self._bank.update(np.array([v]))

    def v_r_max(self) -> float:
        """Worst-case input at which a rising v reaches the ascending boundary."""
        return float(self._bank.v_r_max()[0])

    def v_l_min(self) -> float:
        """Worst-case input at which a falling v reaches the descending boundary."""
        return float(self._bank.v_l_min()[0])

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
