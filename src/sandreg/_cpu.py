"""How many cores this process may use, and work split over them on threads."""

from __future__ import annotations

import itertools
import os
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor

import numpy as np


def usable_cpus() -> int:
    """The cores this process may use (its affinity mask where the OS has one), at least 1."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - not Linux
        return max(1, os.cpu_count() or 1)


def in_chunks(
    run: Callable[[int, int], None],
    n: int,
    *,
    per_thread: int = 32,
    min_per_thread: int = 8,
    threads: int | None = None,
) -> None:
    """``run(lo, hi)`` over ``0 <= lo < hi <= n`` in contiguous chunks, on ``threads``
    threads (default :func:`usable_cpus`), about ``per_thread`` chunks each; serially when
    ``n`` is under ``min_per_thread`` items a thread (items of a millisecond or more pay
    from one each).

    For kernels that release the GIL (the C kernels of :mod:`sandreg._native`): ``run``
    must write disjoint parts of its outputs, and then the result does not depend on the
    number of threads.
    """
    threads = usable_cpus() if threads is None else max(1, int(threads))
    if threads == 1 or n < min_per_thread * threads:
        if n:
            run(0, n)
        return
    bounds = np.linspace(0, n, per_thread * threads + 1).astype(np.int64)
    with ThreadPoolExecutor(max_workers=threads) as pool:
        jobs = [
            pool.submit(run, int(lo), int(hi)) for lo, hi in itertools.pairwise(bounds) if hi > lo
        ]
        for job in jobs:
            job.result()
