"""Each formula of the numerical core written once, in scalar Python that numba compiles.

A kernel reads its parameters by name (``g.m_b``, ``g.v3``): from a
:class:`~hyst_vsc_ros.core.hysteresis.HysteresisParams` when the scalar classes call
its Python form (one sample, where a call costs more than the arithmetic), from a row
of a record array (:func:`geometry_table`) when a compiled loop calls it over N.  Both
run the same IEEE operations in the same order, so they give the same numbers.

* :func:`move` -- the exact hysteresis map for one monotone move (eqs. 4-6);
* :func:`move_all` -- :func:`move` for N actuators;
* :func:`edges` -- the boundaries L(v), U(v) of Sigma_B (:func:`inner_edges` between
  the corners), shared by the others (:func:`shared`); :func:`lower`, :func:`upper`
  one each, :func:`bounds_all` for N.

The other kernels stand beside the formula they are: the law's ``decide``
(:mod:`.laws`), the working-point bound (:mod:`.working_point_bound`), the bank
(:mod:`.batch`), each plant's ``rhs`` and the one RK4 (:mod:`.plants`).

numba compiles each kernel on first use and caches it on disk (numba's own
``__pycache__`` files, or its user-wide cache dir on a read-only install); without
numba the Python forms run, with the same numbers.  A kernel compiles others into
itself (the whole-run loop: nearly all of them), so its cache is stamped with every
file of core that holds kernels (and the status codes), not only its own.
"""

from __future__ import annotations

import functools
import hashlib
import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["GEOMETRY_FIELDS", "band", "bounds_all", "edges", "geometry_table", "jit", "lower",
           "inner_edges", "move", "move_all", "shared", "upper"]

try:
    import numba
except ImportError:  # pragma: no cover - depends on the installation
    numba = None

#: The named fields of one actuator's geometry, as the kernels read them.
GEOMETRY_FIELDS: tuple[str, ...] = (
    "m_r", "m_l", "m_t", "m_b", "m_s", "m_i", "c_r", "c_t", "c_l", "c_b",
    "v1", "v2", "v3", "v4", "u3", "u4", "c_s", "c_i")
_GEOMETRY = np.dtype([(name, np.float64) for name in GEOMETRY_FIELDS])


def _first_compilation_note() -> None:
    """One line on stderr when this process first compiles one of the kernels here (a
    numba cache miss: never on a warm cache)."""
    from numba.core import event

    class _Note(event.Listener):
        said = False

        def on_start(self, ev: Any) -> None:
            fn = getattr(ev.data.get("dispatcher"), "py_func", None)
            if not self.said and getattr(fn, "__module__", "").startswith("hyst_vsc_ros"):
                self.said = True
                print("hyst_vsc_ros: compiling the numerical kernels (first run only, "
                      "cached after)...", file=sys.stderr, flush=True)

        def on_end(self, ev: Any) -> None:
            pass

    event.register("numba:compile", _Note())


def _stamp_with_the_package() -> None:
    """Stamp the caches of this package's kernels with all of its files (numba stamps a
    cache with the file of the function alone, and would keep a kernel that compiled in
    an older version of another file)."""
    from numba.core import caching

    root = Path(__file__).resolve().parent

    @functools.cache
    def stamp() -> bytes:  # the files with kernels, and the codes the loop compiles in
        digest = hashlib.sha256()
        for path in sorted(root.rglob("*.py")):
            text = path.read_bytes()
            if b"@jit" in text or path.name in ("kernels.py", "control_step.py"):
                digest.update(path.relative_to(root).as_posix().encode() + text)
        return digest.digest()

    def ours(base: type) -> type:
        class Locator(base):  # type: ignore[misc, valid-type]
            @classmethod
            def from_function(cls, py_func: Any, py_file: str) -> Any:
                if not Path(py_file).resolve().is_relative_to(root):
                    return None
                return super().from_function(py_func, py_file)

            def get_source_stamp(self) -> bytes:
                return stamp()

        return Locator

    # numba's names (older releases prefix them with "_"); without them numba's own stamp
    impl = getattr(caching, "CacheImpl", None) or getattr(caching, "_CacheImpl", None)
    kinds = [getattr(caching, name, None) or getattr(caching, "_" + name, None) for name in
             ("UserProvidedCacheLocator", "InTreeCacheLocator", "UserWideCacheLocator")]
    if impl is not None and isinstance(getattr(impl, "_locator_classes", None), list) \
            and None not in kinds:
        impl._locator_classes[:0] = [ours(kind) for kind in kinds]


if numba is not None:
    _first_compilation_note()
    _stamp_with_the_package()


def jit(fn: Callable[..., Any] | None = None, *, inline: bool = False) -> Any:
    """``fn`` compiled by numba on first use (cached on disk; x/0 gives inf/nan as in
    numpy), or ``fn`` itself without numba.  The Python form is ``.py_func``.

    ``inline``: compiled into each caller (``@jit(inline=True)``).  A kernel that takes
    another kernel as an argument must be: numba's cache keeps no function that passes a
    kernel to a compiled call, so the caller names its kernel and the body is inlined.
    """
    if fn is None:
        return lambda f: jit(f, inline=inline)
    if numba is None:  # pragma: no cover - depends on the installation
        fn.py_func = fn  # type: ignore[attr-defined]
        return fn
    return numba.njit(cache=True, nogil=True, error_model="numpy",
                      inline="always" if inline else "never")(fn)


def geometry_table(params: Sequence[Any]) -> np.ndarray:
    """A record array (N,) of the :data:`GEOMETRY_FIELDS` of each parameter set (its
    rows read by name, compiled or not)."""
    table = np.empty(len(params), dtype=_GEOMETRY)
    for i, p in enumerate(params):
        table[i] = tuple(float(getattr(p, name)) for name in GEOMETRY_FIELDS)
    return table.view(np.recarray)


def shared(fn: Callable[..., Any]) -> Any:
    """A helper that kernels and their Python forms both call: compiled into the kernel
    that calls it (``numba.extending.register_jitable``), plain Python from Python (a
    kernel called from Python would refuse the parameters of a scalar class)."""
    if numba is None:  # pragma: no cover - depends on the installation
        return fn
    from numba.extending import register_jitable

    return register_jitable(fn)


@shared
def inner_edges(g: Any, v: float) -> tuple[float, float]:
    """L(v) = max(b, r), U(v) = min(t, l): the boundaries of Sigma_B between the corners
    v4 < v < v3 (eq. 3)."""
    return (max(g.m_b * v + g.c_b, g.m_r * (v - g.c_r)),
            min(g.m_t * v + g.c_t, g.m_l * (v - g.c_l)))


@shared
def edges(g: Any, v: float) -> tuple[float, float]:
    """L(v), U(v) at any v: beyond the corners only a half line is in Sigma_B (s for
    v >= v3, i for v <= v4), between them :func:`inner_edges`."""
    if v >= g.v3:
        u = g.m_s * v + g.c_s
        return u, u
    if v <= g.v4:
        u = g.m_i * v + g.c_i
        return u, u
    return inner_edges(g, v)


@jit
def lower(g: Any, v: float) -> float:
    """Ascending boundary L(v) of Sigma_B: i, b, r, s from left to right."""
    return edges(g, v)[0]


@jit
def upper(g: Any, v: float) -> float:
    """Descending boundary U(v) of Sigma_B: i, l, t, s from left to right."""
    return edges(g, v)[1]


@jit
def bounds_all(g: np.ndarray, v: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> None:
    """``lo[i], hi[i] = lower(g[i], v[i]), upper(g[i], v[i])`` for every actuator i; a
    table of one row serves every v[i]."""
    one = g.shape[0] == 1
    for i in range(v.shape[0]):
        lo[i], hi[i] = edges(g[0] if one else g[i], v[i])


def band(params: Any, v: Any) -> tuple[np.ndarray, np.ndarray]:
    """L(v) and U(v) of one actuator at every entry of ``v`` (:func:`lower`,
    :func:`upper` through :func:`bounds_all`), each with the shape of ``v``."""
    flat = np.array(v, dtype=float).ravel()
    lo, hi = np.empty_like(flat), np.empty_like(flat)
    bounds_all(geometry_table([params]), flat, lo, hi)
    return lo.reshape(np.shape(v)), hi.reshape(np.shape(v))


@jit
def move(g: Any, v0: float, u0: float, v: float) -> float:
    """Exact output of a monotone move from the state (v0, u0) to the input v (eqs. 4-6).

    Beyond the corners only a half line is in Sigma_B: s for v >= v3, i for v <= v4.
    Inside, the path enters the band at the corner P4 (rising from i) or P3 (falling
    from s), follows the inner line of slope m_b (rising) or m_t (falling) and is
    clipped to the boundaries L(v) = max(b, r), U(v) = min(t, l).
    """
    if v == v0:
        return u0
    if v >= g.v3:
        return g.m_s * v + g.c_s
    if v <= g.v4:
        return g.m_i * v + g.c_i
    if v > v0:
        if v0 <= g.v4:
            v0, u0 = g.v4, g.u4
        line = u0 + g.m_b * (v - v0)
    else:
        if v0 >= g.v3:
            v0, u0 = g.v3, g.u3
        line = u0 + g.m_t * (v - v0)
    lo, hi = inner_edges(g, v)
    return min(max(line, lo), hi)


@jit
def move_all(g: np.ndarray, v0: np.ndarray, u0: np.ndarray, v: np.ndarray,
             out: np.ndarray) -> None:
    """``out[i] = move(g[i], v0[i], u0[i], v[i])`` for every actuator i."""
    for i in range(v.shape[0]):
        out[i] = move(g[i], v0[i], u0[i], v[i])
