"""Best-of-n wall time of a call, after one warm-up call."""

from __future__ import annotations

import time

import numpy as np


def best_of(fn, repeats: int) -> tuple[float, object]:
    """(fastest of ``repeats`` timed calls in s, the last result)."""
    fn()  # warm-up
    best, out = np.inf, None
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t0)
    return best, out
