"""Pair the controller's commands with the actuator states that answered them.

A run log holds two streams recorded independently: ``controller/diagnostics`` (one
row per control step, with the command v it published) and ``actuator/state`` (one
row per command the actuator received: the v it applied, its output u, and the count
of rejected non-finite inputs).  The recorder may match the two publishers seconds
apart and lose the start or the end of either, and commands repeat (a saturated or
held command), so pairing by position or in a small window can give every row the
wrong u without noticing.  :func:`pair_commands` pairs by content at any offset: unique
command values as *anchors* (the longest chain increasing in both streams gives the
offset, piecewise), the log time stamps where there are none, and every pair
*verified* (the state's v equals the command exactly, or the command is non-finite and
the state counts one more rejected input), each state used once and in order.

A command that cannot be paired gets no u.  It is acceptable only *outside* the
actuator's recording (logged before its first or after its last state); one inside
it, or a median lag between paired log times above ``max_lag_s``, makes the pairing
fail (:attr:`Pairing.ok` False, with the reason), and callers must not report u from it.
"""

from __future__ import annotations

import bisect
from dataclasses import dataclass
from typing import Any

import numpy as np

__all__ = ["Pairing", "pair_commands"]

#: A median lag between a command and its paired state above this is not an answer.
MAX_LAG_S = 1.0


@dataclass(frozen=True)
class Pairing:
    """Result of :func:`pair_commands`.

    Attributes
    ----------
    index : numpy.ndarray
        (K,) int: the actuator state answering each command, -1 for none.
    method : str
        ``"content"`` (anchored on unique values), ``"stamp"`` (offset from log time)
        or ``"none"`` (nothing to pair with).
    unpaired_outside : int
        Commands logged outside the actuator's recording (no state can exist).
    unpaired_inside : int
        Commands inside it without a verified state: the pairing failed.
    reason : str
        Empty when :attr:`ok`, otherwise why the pairing cannot be trusted.
    """

    index: np.ndarray
    method: str
    unpaired_outside: int
    unpaired_inside: int
    reason: str = ""

    @property
    def ok(self) -> bool:
        return not self.reason

    @property
    def paired(self) -> np.ndarray:
        """(K,) bool: the commands with a verified state."""
        return self.index >= 0

    def take(self, values: np.ndarray) -> np.ndarray:
        """``values`` (one per state) per command; nan where unpaired."""
        out = np.full(len(self.index), np.nan)
        ok = self.paired
        out[ok] = np.asarray(values, dtype=float)[self.index[ok]]
        return out

    def as_dict(self) -> dict[str, Any]:
        return {"ok": self.ok, "method": self.method, "paired": int(self.paired.sum()),
                "unpaired_outside": self.unpaired_outside,
                "unpaired_inside": self.unpaired_inside, "reason": self.reason}


def _unique_positions(values: np.ndarray) -> dict[float, int]:
    """Finite value → its index, for the values that occur exactly once."""
    finite = np.flatnonzero(np.isfinite(values))
    uniq, first, counts = np.unique(values[finite], return_index=True, return_counts=True)
    once = counts == 1
    return dict(zip(uniq[once].tolist(), finite[first[once]].tolist(), strict=True))


def _increasing_chain(pairs: list[tuple[int, int]]) -> list[tuple[int, int]]:
    """The longest sub-list of ``pairs`` (sorted by the first index) increasing in the
    second index (patience sorting, O(n log n))."""
    tails: list[int] = []  # second index at the end of the best chain of each length
    tail_at: list[int] = []  # position in pairs of that end
    prev = [-1] * len(pairs)
    for p, (_, j) in enumerate(pairs):
        k = bisect.bisect_left(tails, j)
        if k == len(tails):
            tails.append(j)
            tail_at.append(p)
        else:
            tails[k], tail_at[k] = j, p
        prev[p] = tail_at[k - 1] if k else -1
    chain = []
    p = tail_at[-1] if tail_at else -1
    while p >= 0:
        chain.append(pairs[p])
        p = prev[p]
    return chain[::-1]


def _stamp_offset(t_cmd: np.ndarray, t_state: np.ndarray) -> int:
    """Most frequent (first state logged at or after the command) - (command index)."""
    j = np.searchsorted(t_state, t_cmd, side="left")
    d = j - np.arange(len(t_cmd))
    values, counts = np.unique(d, return_counts=True)
    return int(values[np.argmax(counts)])


def pair_commands(v_cmd: Any, t_cmd: Any, v_state: Any, t_state: Any,
                  rejected: Any = None, *, max_lag_s: float = MAX_LAG_S) -> Pairing:
    """Pair each command with the actuator state that answered it (module docstring).

    Parameters
    ----------
    v_cmd, t_cmd : array_like
        (K,) commands of the controller's diagnostics and their log times [s].
    v_state, t_state : array_like
        (M,) input v of each actuator state and its log time [s] (non-decreasing).
    rejected : array_like, optional
        (M,) the actuator's count of rejected inputs; without it a non-finite command
        cannot be paired.
    max_lag_s : float
        Largest median |t_state - t_cmd| of the pairs that is still an answer.

    Returns
    -------
    Pairing
    """
    v_cmd, t_cmd = np.asarray(v_cmd, dtype=float), np.asarray(t_cmd, dtype=float)
    v_state, t_state = np.asarray(v_state, dtype=float), np.asarray(t_state, dtype=float)
    k, m = len(v_cmd), len(v_state)
    index = np.full(k, -1, dtype=np.int64)
    if m == 0 or k == 0:
        return Pairing(index, "none", k, 0, "" if k == 0 else "no actuator states")
    rej = np.zeros(m) if rejected is None else np.asarray(rejected, dtype=float)
    bumped = np.diff(rej, prepend=0.0) > 0  # state j answered a rejected input

    in_state = _unique_positions(v_state)
    pairs = sorted((i, in_state[v]) for v, i in _unique_positions(v_cmd).items()
                   if v in in_state)
    chain = _increasing_chain(pairs)
    if chain:
        method = "content"
        anchor_i = np.array([i for i, _ in chain])
        anchor_d = np.array([j - i for i, j in chain])
        pos = np.searchsorted(anchor_i, np.arange(k), side="right") - 1
        d_prev = anchor_d[np.clip(pos, 0, None)]
        d_next = anchor_d[np.clip(pos + 1, None, len(chain) - 1)]
    else:
        method = "stamp"
        d_prev = d_next = np.full(k, _stamp_offset(t_cmd, t_state))

    cmd, state, bump = v_cmd.tolist(), v_state.tolist(), bumped.tolist()
    finite = np.isfinite(v_cmd).tolist()
    last = -1
    for i, (a, b) in enumerate(zip(d_prev.tolist(), d_next.tolist(), strict=True)):
        for j in (i + a, i + b):
            if last < j < m and (state[j] == cmd[i] if finite[i] else bump[j]):
                index[i] = last = j
                break

    unpaired = index < 0
    outside = unpaired & ((t_cmd < t_state[0]) | (t_cmd > t_state[-1]))
    inside = int((unpaired & ~outside).sum())
    reason = ""
    if not (~unpaired).any():
        reason = "no command has a matching actuator state"
    elif inside:
        first = int(np.flatnonzero(unpaired & ~outside)[0])
        reason = (f"{inside} of {k} commands inside the actuator's recording have no "
                  f"matching actuator state (first: command {first} at "
                  f"t = {t_cmd[first] - t_cmd[0]:.3f} s)")
    else:
        lag = float(np.median(np.abs(t_state[index[~unpaired]] - t_cmd[~unpaired])))
        if lag > max_lag_s:
            reason = (f"paired actuator states lag their commands by {lag:.3g} s "
                      f"(median, > {max_lag_s:g} s): the values match but not the times")
    return Pairing(index, method, int(outside.sum()), inside, reason)
