"""Independent reference mathematics for the tests (no package code)."""

from __future__ import annotations

import math

import numpy as np


def expm(a: np.ndarray) -> np.ndarray:
    """Matrix exponential by scaling and squaring of a 30-term Taylor series."""
    norm = np.linalg.norm(a, 1)
    k = max(0, math.ceil(math.log2(norm)) + 1) if norm > 0 else 0
    m = a / 2.0**k
    out = np.eye(len(a))
    term = np.eye(len(a))
    for j in range(1, 30):
        term = term @ m / j
        out = out + term
    for _ in range(k):
        out = out @ out
    return out
