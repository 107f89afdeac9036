"""A record of a plant that excites every parameter: for tests, benchmarks and the docs.

The plant (TRUE parameters) is integrated by the package's ZOH RK4 (:func:`make_zoh`)
under u = a feedback linearisation of the NOMINAL model towards a random
piecewise-constant reference, plus a random piecewise-constant perturbation: the
loop keeps the plant in range while the reference and the perturbation move it
through states where every regressor acts.  The input is recorded, so data taken in
closed loop identify the plant as well as open-loop data (docs/identification.md).
"""

from __future__ import annotations

import numpy as np

from .plants import Plant, make_zoh

__all__ = ["plant_record"]


def plant_record(true: Plant, nominal: Plant, duration: float, seed: int, *,
                 rate_hz: float = 1000.0, dt: float = 1e-4, reference: float = 1.0,
                 kick: float = 5.0, x0: tuple[float, float] = (0.3, 0.0)
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(t (K,), x (K, 2), u (K - 1,)) of ``true`` over ``duration`` seconds (module doc).

    The reference is uniform in ±``reference`` and changes every 50 samples, the
    perturbation (in units of x2') uniform in ±``kick`` every 20; u_k is held from
    t_k to t_(k+1) with RK4 sub-steps of ``dt``.
    """
    rng = np.random.default_rng(seed)
    n = round(duration * rate_hz)
    ref = np.repeat(rng.uniform(-reference, reference, n // 50 + 1), 50)[:n]
    push = np.repeat(rng.uniform(-kick, kick, n // 20 + 1), 20)[:n]
    advance = make_zoh(true, 1.0 / rate_hz, dt)
    hg2 = nominal.hg2  # type: ignore[attr-defined]
    x = np.empty((n + 1, 2))
    u = np.empty(n)
    s = (float(x0[0]), float(x0[1]))
    x[0] = s
    for k in range(n):
        _, h2, _, g2 = hg2(s[0], s[1])
        u[k] = (-h2 - 60.0 * (s[0] - ref[k]) - 15.0 * s[1] + push[k]) / g2
        s = advance(s, float(u[k]))
        x[k + 1] = s
    return np.arange(n + 1) / rate_hz, x, u
