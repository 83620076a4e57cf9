"""Independent work items in worker processes, with the same results as one process.

A stage whose items are independent (the elements of a map) maps a module-level function over
them in spawned processes. Spawned, not forked: a fork copies the parent's BLAS and OpenMP
thread pools mid-state, and the children would each run as many BLAS threads as the parent,
which only slows small problems down. Each child starts with one BLAS / OpenMP thread.

A spawned child normally re-imports the parent's main script. A Snakemake ``script:`` has no
``if __name__ == "__main__"`` guard, so its children would run the whole job again. The
pool is therefore started while ``__main__`` is an empty module, and the children import only
what the function they are given needs.
"""

from __future__ import annotations

import multiprocessing
import os
import sys
import types
from collections.abc import Callable, Iterable
from contextlib import contextmanager

import numpy as np

ONE_THREAD = {k: "1" for k in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")}


@contextmanager
def _bare_start():
    """The environment and ``__main__`` that spawned children start from; restored after."""
    saved_env = {k: os.environ.get(k) for k in ONE_THREAD}
    saved_main = sys.modules["__main__"]
    os.environ.update(ONE_THREAD)
    sys.modules["__main__"] = types.ModuleType("__main__")
    try:
        yield
    finally:
        sys.modules["__main__"] = saved_main
        for k, v in saved_env.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


def starmap(fn: Callable, items: Iterable[tuple], workers: int, chunks_per_worker: int = 8) -> list:
    """``[fn(*item) for item in items]``, in order. With workers > 1 in that many spawned processes
    (see the module doc); fn must be a module-level function. The items go out in chunks,
    ``chunks_per_worker`` per process, so that a few slow items do not leave the others idle."""
    items = list(items)
    workers = min(int(workers), len(items))
    if workers <= 1:
        return [fn(*item) for item in items]
    with _bare_start():
        pool = multiprocessing.get_context("spawn").Pool(workers)
    with pool:
        return pool.starmap(fn, items, chunksize=max(1, len(items) // (chunks_per_worker * workers)))


def even_part(items, chunk: int, chunks: int) -> np.ndarray:
    """Part ``chunk`` (0-based) of ``chunks`` even, ordered parts of ``items`` (a simulation's or a
    label render's frames): each item in exactly one part, the sizes differing by at most one."""
    return np.array_split(np.asarray(items), chunks)[chunk]


def parse_scatter_item(name: str) -> tuple[int, int]:
    """(chunk, chunks), 0-based, of a Snakemake scatter item "i-of-n" (1-based i)."""
    try:
        i, n = (int(x) for x in name.split("-of-"))
    except ValueError:
        raise ValueError(f"scatter item '{name}': expected i-of-n") from None
    if not 1 <= i <= n:
        raise ValueError(f"scatter item '{name}': expected 1 <= i <= n")
    return i - 1, n
