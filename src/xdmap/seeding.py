"""Named random streams derived from the master seed, independent of execution order."""

from __future__ import annotations

import zlib

import numpy as np


def rng(seed: int, *names: str | int) -> np.random.Generator:
    """A generator for the stream (seed, names...): the same names always give the same stream."""
    key = [zlib.crc32(str(n).encode()) for n in names]
    return np.random.default_rng(np.random.SeedSequence(entropy=seed, spawn_key=key))
