"""The per-step arrays every closed-loop run has, offline or read back from a log.

One row per control sample k: the time, the state the law used, the command and the
actuator's answer, and the law's own record of the step (Section 3).
:class:`~.simulate.SimResult` and the run log's ``RunData`` build on it.
"""

from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np

__all__ = ["STEP_FIELDS", "StepArrays"]


@dataclass
class StepArrays:
    """Per-step arrays, K = number of control samples.

    ``t`` (K,) time (s), ``x`` (K, n) the state the law used, ``v`` (K,) the applied
    command, ``u`` (K,) the actuator output, ``s`` (K,) the sliding variable,
    ``segment`` (K,) the law's segment name (str, object array), ``theta`` (K,) the
    parameter the law used, ``feasible`` (K,) bool.
    """

    t: np.ndarray
    x: np.ndarray
    v: np.ndarray
    u: np.ndarray
    s: np.ndarray
    segment: np.ndarray
    theta: np.ndarray
    feasible: np.ndarray


#: The names of :class:`StepArrays`' fields, in order.
STEP_FIELDS: tuple[str, ...] = tuple(f.name for f in fields(StepArrays))
