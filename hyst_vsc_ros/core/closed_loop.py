"""The whole closed-loop run compiled: N runs of :func:`~.simulate.simulate`'s loop.

:func:`run_loop` runs samples k0 .. k1-1 of every run as the scalar loop does them:
:class:`~.control_step.ControlStep`'s policy (a state beyond ``state_bound`` is
rejected and the last safe command held; a non-finite command is held; one beyond
``v_max`` is clipped), the law (Theorem / Lemma 3.1 with its working-point bound or
bank, classic SMC, PD), the hysteresis move, one RK4 (ZOH) period of the plant and the
stop when the state leaves ``max_state``.  It calls the formulas' own kernels (the
law's :func:`~.laws.decide`, :func:`~.kernels.move`, the bound's and the bank's steps,
the baselines' commands, the model's ``rhs``, ``hg``, ``rho`` and the one
:func:`~.plants.integrate.rk4`), so each run equals the Python loop bit for bit.
Each plant model compiles it with its kernels (``loop`` in its file).

:func:`prepare` reads the scalar objects into named records (:class:`Setup`,
:class:`State`, :class:`Record`); :func:`supported` says why a configuration is not
(then the simulators run it in Python); :func:`write_back` leaves the objects in the
state the Python loop leaves them in.  docs/batch-and-dask.md describes the layout.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any, NamedTuple

import numpy as np

from . import kernels
from .baseline import ClassicSMC, PDController, pd_command, smc_command
from .batch import bank_row
from .control_step import STATUS_CODES
from .hysteresis import ExtendedHysteresis
from .kernels import geometry_table, jit, move
from .laws import LAW_DTYPE, SEGMENT_CODES, SlidingModeLaw, SlidingSurface, decide, law_table
from .plants.integrate import plan, rk4, substeps
from .working_point import WorkingPointEstimator
from .working_point_bound import BOUND_DTYPE, WorkingPointBound, bound_limits, bound_move

__all__ = ["RECORDED", "Record", "Setup", "State", "prepare", "run_loop", "supported",
           "write_back"]

#: Law kinds and estimator kinds of :attr:`Setup.kind` and :attr:`Setup.est`.
SLIDING, SMC, PD = 0, 1, 2
BOUND, BANK = 0, 1
_HOLD, _SMC, _PD = SEGMENT_CODES["hold"], SEGMENT_CODES["smc"], SEGMENT_CODES["pd"]
_OK, _NONFINITE = STATUS_CODES["ok"], STATUS_CODES["nonfinite"]
_REJECTED, _CLIPPED = STATUS_CODES["rejected"], STATUS_CODES["clipped"]

#: A classic SMC's parameters (v_max inf: none).
SMC_DTYPE = np.dtype([(n, np.float64) for n in ("lam", "x_ref", "eta", "epsilon", "gain",
                                                 "v_max")])
#: A PD law's parameters (s_lam nan: no surface reported).
PD_DTYPE = np.dtype([(n, np.float64) for n in ("kp", "kd", "x_ref", "v_bias", "v_max",
                                                "s_lam", "s_ref")])


class Setup(NamedTuple):
    """What the runs are (read only); (N,) arrays are per run."""

    steps: np.ndarray        # (S, 3) RK4 sub-steps, rows (h, h/2, h/6)
    n_steps: int             # samples 0 .. n_steps
    max_state: float
    plant: np.ndarray        # (N,) TRUE plants' kernel records
    nominal: np.ndarray      # (N,) the laws' nominal plants' kernel records
    bounds: np.ndarray       # (N, P) the laws' bounds ρ_p, in param_names order
    lam: np.ndarray          # (N,) the law's λ (ds/dx = (λ, 1))
    geometry: np.ndarray     # (N,) TRUE actuators' geometries
    kind: np.ndarray         # (N,) SLIDING, SMC or PD
    row: np.ndarray          # (N,) row of the run's law in its kind's table
    sliding: np.ndarray      # laws.LAW_DTYPE records
    smc: np.ndarray          # SMC_DTYPE records
    pd: np.ndarray           # PD_DTYPE records
    est: np.ndarray          # (N,) BOUND, BANK (-1: none)
    est_row: np.ndarray      # (N,) row of its estimator
    bound_lines: np.ndarray  # (Nb, E, W, 2) the bounds' envelopes
    bank_geo: np.ndarray     # (R, M) the banks' members (R = 1: shared)
    bank_inv_rb: np.ndarray  # (R, M)
    bank_inv_lt: np.ndarray  # (R, M)
    bank_margin: np.ndarray  # (Nk,)
    v_max: np.ndarray        # (N,) ControlStep.v_max
    state_bound: np.ndarray  # (N,) ControlStep.state_bound
    s_lam: np.ndarray        # (N,) surface recorded as s (nan: the law's s)
    s_ref: np.ndarray        # (N,)


class State(NamedTuple):
    """What a sample changes (read and written)."""

    x1: np.ndarray           # (N,) the state
    x2: np.ndarray
    act_v: np.ndarray        # (N,) the actuators' state
    act_u: np.ndarray
    last_v: np.ndarray       # (N,) the laws' last command
    v_safe: np.ndarray       # (N,) ControlStep's last safe command
    active: np.ndarray       # (N,) bool: not finished, not diverged
    bound: np.ndarray        # (Nb,) working_point_bound.BOUND_DTYPE records
    bank_v: np.ndarray       # (Nk,) the banks' input
    bank_u: np.ndarray       # (Nk, M) their members' outputs
    bank_rise: np.ndarray    # (Nk,) max rising hit
    bank_fall: np.ndarray    # (Nk,) min falling hit
    why: np.ndarray          # (2, 6, 3) scratch of decide


#: The float quantities recorded per sample (N, K), beside ``x`` (N, K, 2).
RECORDED: tuple[str, ...] = ("v", "u", "s", "v_raw", "theta", "v_r_max", "v_l_min")
#: One row per sample of each run: ``x`` (N, K, 2), the :data:`RECORDED` floats (N, K),
#: ``segment`` and ``status`` (N, K) int8 codes of SEGMENT_CODES and STATUS_CODES,
#: ``feasible`` (N, K) bool, ``last`` (N,) the index of the last sample, ``diverged`` (N,).
Record = NamedTuple("Record", [("x", np.ndarray), *((n, np.ndarray) for n in RECORDED),
                               *((n, np.ndarray) for n in ("segment", "feasible", "status",
                                                           "last", "diverged"))])


@jit
def limits(setup: Setup, state: State, i: int) -> tuple[float, float]:
    """(v_r^max, v_l^min) of run i's working-point estimator."""
    j = setup.est_row[i]
    if setup.est[i] == BOUND:
        p = state.bound[j]
        return bound_limits(p.h_hi, p.g_lo, p.margin)
    return state.bank_rise[j] + setup.bank_margin[j], state.bank_fall[j] - setup.bank_margin[j]


@jit
def commit(setup: Setup, state: State, i: int, v: float) -> None:
    """SlidingModeLaw.commit of run i: the last command, the estimator driven with v."""
    state.last_v[i] = v
    j = setup.est_row[i]
    if setup.est[i] == BOUND:
        bound_move(state.bound[j], setup.bound_lines[j], v)
    elif v != state.bank_v[j]:
        r = 0 if setup.bank_geo.shape[0] == 1 else j
        state.bank_rise[j], state.bank_fall[j] = bank_row(
            setup.bank_geo[r], setup.bank_inv_rb[r], setup.bank_inv_lt[r], state.bank_v[j],
            state.bank_u[j], v)
        state.bank_v[j] = v


@jit
def law_step(setup: Setup, state: State, i: int, x1: float, x2: float, w: float, r: float,
             rho_x: float) -> tuple[float, float, int, float, bool, float, float]:
    """(v, s, segment code, Θ, feasible, v_r^max, v_l^min) of run i's law at x, as its
    ``decide`` (sliding) or ``compute`` (baselines) gives them; w, r, ρ of its nominal
    plant for ds/dx = (λ, 1)."""
    nan, row, kind = math.nan, setup.row[i], setup.kind[i]
    if kind == SLIDING:
        p = setup.sliding[row]
        vr, vl = limits(setup, state, i)
        s = x2 + p.lam * (x1 - p.x_ref)
        v, code, theta, feasible, _, _, _, held = decide(setup.sliding, row, s, w, r, rho_x,
                                                         1.0, vr, vl, state.why)
        if held:
            return state.last_v[i], s, _HOLD, nan, False, vr, vl
        return v, s, code, theta, feasible, vr, vl
    if kind == SMC:
        q = setup.smc[row]
        s = x2 + q.lam * (x1 - q.x_ref)
        if not (math.isfinite(s) and math.isfinite(r) and r > 0):
            return state.last_v[i], s, _HOLD, nan, False, nan, nan
        v = smc_command(q.eta, q.epsilon, q.gain, q.v_max, s, w, r, rho_x)
        state.last_v[i] = v
        return v, s, _SMC, nan, True, nan, nan
    d = setup.pd[row]
    v = pd_command(d.kp, d.kd, d.x_ref, d.v_bias, d.v_max, x1, x2)
    s = nan if math.isnan(d.s_lam) else x2 + d.s_lam * (x1 - d.s_ref)
    state.last_v[i] = v
    return v, s, _PD, nan, True, nan, nan


@jit(inline=True)
def run_loop(rhs: Any, hg: Any, rho: Any, setup: Setup, state: State, rec: Record, k0: int,
             k1: int) -> None:
    """Samples k0 .. k1-1 of every active run (module docstring); ``rhs``, ``hg``,
    ``rho`` the plant model's kernels (its TRUE and nominal records of ``setup``)."""
    nan = math.nan
    for i in range(setup.kind.shape[0]):
        if not state.active[i]:
            continue
        x1, x2, v_safe = state.x1[i], state.x2[i], state.v_safe[i]
        act_v, act_u = state.act_v[i], state.act_u[i]
        bound, lam, nom = setup.state_bound[i], setup.lam[i], setup.nominal[i]
        for k in range(k0, k1):
            if not (abs(x1) <= bound and abs(x2) <= bound):  # ControlStep.implausible
                status, v, v_raw, s, code = _REJECTED, v_safe, nan, nan, _HOLD
                theta, feasible, vr, vl = nan, False, nan, nan
            else:
                h1, h2, g1, g2 = hg(nom, x1, x2)
                rho_x = rho(nom, setup.bounds[i], x1, x2, lam, 1.0)
                v_raw, s, code, theta, feasible, vr, vl = law_step(
                    setup, state, i, x1, x2, lam * h1 + 1.0 * h2, lam * g1 + 1.0 * g2, rho_x)
                if not math.isfinite(v_raw):
                    status, v = _NONFINITE, v_safe
                else:
                    status, v = _OK, v_raw
                    if abs(v_raw) > setup.v_max[i]:
                        status, v = _CLIPPED, math.copysign(setup.v_max[i], v_raw)
                    v_safe = v
                    if setup.kind[i] == SLIDING and code != _HOLD:
                        commit(setup, state, i, v)
            act_u = move(setup.geometry[i], act_v, act_u, v)
            act_v = v
            if not math.isnan(setup.s_lam[i]):
                s = x2 + setup.s_lam[i] * (x1 - setup.s_ref[i])
            rec.x[i, k, 0], rec.x[i, k, 1], rec.v[i, k], rec.u[i, k] = x1, x2, v, act_u
            rec.s[i, k], rec.v_raw[i, k], rec.theta[i, k] = s, v_raw, theta
            rec.v_r_max[i, k], rec.v_l_min[i, k], rec.segment[i, k] = vr, vl, code
            rec.feasible[i, k], rec.status[i, k], rec.last[i] = feasible, status, k
            if k == setup.n_steps:
                state.active[i] = False
                break
            x1, x2 = rk4(rhs, setup.plant[i], x1, x2, act_u, setup.steps)
            # nan compares False, so this also catches non-finite states
            if not (abs(x1) <= setup.max_state and abs(x2) <= setup.max_state):
                state.active[i], rec.diverged[i] = False, True
                break
        state.x1[i], state.x2[i], state.v_safe[i] = x1, x2, v_safe
        state.act_v[i], state.act_u[i] = act_v, act_u


# ---------------------------------------------------------------- from the objects
def supported(plant: Any, actuator: Any, law: Any) -> str:
    """Why the compiled loop cannot run this configuration ('' if it can)."""
    if kernels.numba is None:
        return "numba is not installed"
    if type(actuator) is not ExtendedHysteresis:
        return f"the actuator is a {type(actuator).__name__}"
    model = type(plant)
    if model.__dict__.get("loop_kernel") is None or plant.n != 2:  # a subclass: its own
        return f"the plant model {model.__name__} declares no compiled loop"
    kind = type(law)
    if kind is PDController:
        surf = law.surface
        return "" if surf is None or type(surf) is SlidingSurface else "a custom surface"
    if kind not in (SlidingModeLaw, ClassicSMC):
        return f"the law is a {kind.__name__}"
    if type(law.surface) is not SlidingSurface or type(law.plant) is not model:
        return "the law has a custom surface or another plant model"
    if kind is SlidingModeLaw and type(law.estimator) not in (WorkingPointBound,
                                                                 WorkingPointEstimator):
        return f"the working-point estimator is a {type(law.estimator).__name__}"
    try:
        law.plant._bounds_vector(law.rho_plant)
    except ValueError as err:  # the Python law fails every step: it says so there
        return f"the law's bounds: {err}"
    return ""


def _records(dtype: np.dtype, rows: list[tuple]) -> np.ndarray:
    return np.array(rows, dtype=dtype) if rows else np.zeros(0, dtype=dtype)


def _law_rows(laws: Sequence[Any]) -> tuple[np.ndarray, np.ndarray, dict[str, np.ndarray]]:
    """(kind, row, tables): each law's kind, its row in its kind's table, the tables."""
    kind = np.array([SLIDING if type(law) is SlidingModeLaw else SMC
                     if type(law) is ClassicSMC else PD for law in laws], dtype=np.int64)
    rows: dict[int, list[Any]] = {SLIDING: [], SMC: [], PD: []}
    row = np.zeros(len(laws), np.int64)
    for i, law in enumerate(laws):
        members = rows[int(kind[i])]
        row[i] = len(members)
        if kind[i] == SLIDING:
            members.append(law)
        elif kind[i] == SMC:
            members.append((law.surface.lam, law.surface.x_ref, law.eta, law.epsilon,
                            law.actuator_gain, _inf(law.v_max)))
        else:
            surf = law.surface
            members.append((law.kp, law.kd, law.x_ref, law.v_bias, _inf(law.v_max),
                            math.nan if surf is None else surf.lam,
                            0.0 if surf is None else surf.x_ref))
    tables = {"sliding": law_table(rows[SLIDING]) if rows[SLIDING] else np.zeros(0, LAW_DTYPE),
              "smc": _records(SMC_DTYPE, rows[SMC]), "pd": _records(PD_DTYPE, rows[PD])}
    return kind, row, tables


def _inf(v_max: float | None) -> float:
    return math.inf if v_max is None else float(v_max)


def _estimators(laws: Sequence[Any], kind: np.ndarray, v0: np.ndarray, reset: bool
                ) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray]]:
    """The Setup and State fields of copies of the sliding laws' estimators (restarted
    at v0 if ``reset``)."""
    est, est_row = np.full(len(laws), -1, np.int64), np.zeros(len(laws), np.int64)
    groups: dict[type, list[int]] = {WorkingPointBound: [], WorkingPointEstimator: []}
    for i in np.flatnonzero(kind == SLIDING):
        members = groups[type(laws[i].estimator)]
        est[i] = BOUND if type(laws[i].estimator) is WorkingPointBound else BANK
        est_row[i] = len(members)
        members.append(i)
    fixed = {"est": est, "est_row": est_row, "bound_lines": np.zeros((0, 14, 4, 2)),
             "bank_geo": np.recarray((1, 0), dtype=geometry_table([]).dtype),
             "bank_inv_rb": np.zeros((1, 0)), "bank_inv_lt": np.zeros((1, 0)),
             "bank_margin": np.zeros(0)}
    moving = {"bound": np.zeros(0, BOUND_DTYPE), "bank_v": np.zeros(0),
              "bank_u": np.zeros((0, 0)), "bank_rise": np.zeros(0), "bank_fall": np.zeros(0)}
    idx = groups[WorkingPointBound]
    if idx:
        bound = WorkingPointBound.batch([laws[i].estimator for i in idx])
        if reset:
            bound.reset(v0[idx])
        fixed["bound_lines"], moving["bound"] = bound.lines, bound.table
    idx = groups[WorkingPointEstimator]
    if idx:
        bank = WorkingPointEstimator.batch([laws[i].estimator for i in idx])
        if reset:
            bank.reset(v0[idx])
        rise, fall = bank._hit_extremes()
        fixed.update(bank_geo=bank._geometry, bank_inv_rb=bank._inv_rb,
                     bank_inv_lt=bank._inv_lt, bank_margin=np.asarray(bank.margin, float))
        moving.update(bank_v=bank.v, bank_u=bank.u, bank_rise=rise.copy(),
                      bank_fall=fall.copy())
    return fixed, moving


def prepare(plants: Sequence[Any], actuators: Sequence[Any], laws: Sequence[Any],
            x0: np.ndarray, duration: float, control_period: float, dt: float, *,
            max_state: float, v_max: float = math.inf, state_bound: float = math.inf,
            surface: Any = None, reset: bool = True) -> tuple[Any, Setup, State, Record]:
    """(the model's loop kernel, Setup, State, Record) of N supported runs of one plant
    model.  Nothing of the objects is changed: the laws' states are copied (restarted at
    the actuators' inputs if ``reset``).  ``surface``: a SlidingSurface recorded as s."""
    n = len(plants)
    model = type(plants[0])
    n_steps = round(duration / control_period)
    v0 = np.array([a.state[0] for a in actuators], dtype=float)
    kind, row, tables = _law_rows(laws)
    baseline = kind == PD
    nominal = [plants[i] if baseline[i] else law.plant for i, law in enumerate(laws)]
    none = (0.0,) * len(model.parameters)
    bounds = np.array([none if baseline[i] else law.plant._bounds_vector(law.rho_plant)
                       for i, law in enumerate(laws)], dtype=float).reshape(n, len(none))
    lam = np.array([math.nan if baseline[i] else law.surface.lam
                    for i, law in enumerate(laws)], dtype=float)
    fixed, moving = _estimators(laws, kind, v0, reset)
    last_v = v0.copy() if reset else np.array([law.last_v for law in laws], dtype=float)
    setup = Setup(
        steps=plan(substeps(control_period, dt)), n_steps=n_steps, max_state=float(max_state),
        plant=model.kernel_table(plants), nominal=model.kernel_table(nominal), bounds=bounds,
        lam=lam, geometry=geometry_table([a.params for a in actuators]), kind=kind, row=row,
        **tables, **fixed, v_max=np.full(n, float(v_max)),
        state_bound=np.full(n, float(state_bound)),
        s_lam=np.full(n, math.nan if surface is None else float(surface.lam)),
        s_ref=np.full(n, 0.0 if surface is None else float(surface.x_ref)))
    x0 = np.asarray(x0, dtype=float).reshape(n, 2)
    why = laws[0]._why.copy() if n == 1 and kind[0] == SLIDING else np.zeros((2, 6, 3))
    state = State(x1=x0[:, 0].copy(), x2=x0[:, 1].copy(), act_v=v0.copy(),
                  act_u=np.array([a.state[1] for a in actuators], dtype=float),
                  last_v=last_v, v_safe=v0.copy(), active=np.ones(n, dtype=bool), **moving,
                  why=why)
    big = n_steps + 1
    rec = Record(x=np.empty((n, big, 2)), **{name: np.empty((n, big)) for name in RECORDED},
                 segment=np.empty((n, big), np.int8), feasible=np.empty((n, big), bool),
                 status=np.empty((n, big), np.int8), last=np.zeros(n, np.int64),
                 diverged=np.zeros(n, bool))
    return model.loop_kernel, setup, state, rec


def write_back(state: State, actuator: ExtendedHysteresis, law: Any) -> None:
    """Leave one run's actuator and law as the Python loop leaves them."""
    actuator.v, actuator.u = float(state.act_v[0]), float(state.act_u[0])
    if type(law) is not SlidingModeLaw:
        law.last_v = float(state.last_v[0])
        return
    law._last_v = float(state.last_v[0])
    law._why[...] = state.why
    est = law.estimator
    if type(est) is WorkingPointBound:
        est.table[...] = state.bound[:1]
        est._v[0] = est.table["v"][0]
        return
    bank = est._bank
    bank.v[...] = state.bank_v[:1]
    bank.u[...] = state.bank_u[:1, : bank.u.shape[1]]
    bank._hits = (state.bank_rise[:1].copy(), state.bank_fall[:1].copy())
