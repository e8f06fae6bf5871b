"""Cores and work on threads (sandreg._cpu)."""

from __future__ import annotations

import os
import threading
import time

import pytest

from sandreg import _cpu
from sandreg._cpu import in_chunks, usable_cpus


def test_usable_cpus_are_the_affinity_mask() -> None:
    assert usable_cpus() == max(1, len(os.sched_getaffinity(0)))


@pytest.mark.parametrize("threads", [1, 2, 4])
@pytest.mark.parametrize("n", [0, 1, 7, 100, 1001])
def test_in_chunks_covers_every_item_once_in_contiguous_chunks(threads: int, n: int) -> None:
    seen: list[tuple[int, int]] = []
    lock = threading.Lock()

    def run(lo: int, hi: int) -> None:
        assert 0 <= lo < hi <= n
        with lock:
            seen.append((lo, hi))

    in_chunks(run, n, per_thread=4, min_per_thread=2, threads=threads)
    covered = [i for lo, hi in sorted(seen) for i in range(lo, hi)]
    assert covered == list(range(n))
    if threads == 1 or n < 2 * threads:
        assert seen == ([(0, n)] if n else [])  # serially, in one call


def test_in_chunks_defaults_to_the_usable_cpus_and_raises_what_run_raises(monkeypatch) -> None:
    names: set[str] = set()

    def run(lo: int, hi: int) -> None:
        names.add(threading.current_thread().name)
        time.sleep(0.002)  # (long enough that the pool's threads share the chunks)

    monkeypatch.setattr(_cpu, "usable_cpus", lambda: 3)
    in_chunks(run, 300)
    assert 1 < len(names) <= 3 and threading.current_thread().name not in names

    def fail(lo: int, hi: int) -> None:
        raise KeyError(lo)

    with pytest.raises(KeyError):
        in_chunks(fail, 300)
