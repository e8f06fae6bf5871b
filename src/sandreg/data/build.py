"""Building a dataset folder: shards in parallel (processes or Ray), resumable, atomic."""

from __future__ import annotations

import collections
import logging
import os
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

from sandreg.data.cemp import CempSplit, UnreachableCase
from sandreg.data.generate import GENERATOR_VERSION, GeneratorConfig, make_sample
from sandreg.data.sample import DEFAULT_BAND_PX, Sample
from sandreg.data.store import (
    FORMAT,
    SPLIT_RULE,
    DataError,
    Dataset,
    Shard,
    read_manifest,
    sha256_file,
    shard_name,
    split_of,
    write_manifest,
    write_shard,
)
from sandreg.errors import OutputError
from sandreg.registry import Registry

log = logging.getLogger(__name__)

DEFAULT_SHARD_SIZE = 500

# A task names one shard: (kind, dataset folder, shard index, first sample, count, spec).
Task = tuple[str, str, int, int, int, dict[str, Any]]
# (shard index, sha256, samples written, family counts, cases skipped)
ShardResult = tuple[int, str, int, dict[str, int], list[dict[str, Any]]]
# An executor maps a shard-building function over tasks and yields results as they finish.
Executor = Callable[[Callable[[Task], ShardResult], list[Task], int], Iterator[ShardResult]]
EXECUTORS: Registry[Executor] = Registry("executor")
register_executor = EXECUTORS.register
list_executors = EXECUTORS.names


@register_executor("process")
def _process_executor(
    fn: Callable[[Task], ShardResult], tasks: list[Task], workers: int
) -> Iterator[ShardResult]:
    if workers <= 1 or len(tasks) <= 1:
        for t in tasks:
            yield fn(t)
        return
    from concurrent.futures import ProcessPoolExecutor, as_completed

    pool = ProcessPoolExecutor(max_workers=workers, initializer=_worker_init)
    try:
        futures = [pool.submit(fn, t) for t in tasks]
        for f in as_completed(futures):
            yield f.result()
    except BaseException:  # Ctrl-C, an error, or the caller stopped: stop the workers now
        for proc in list(getattr(pool, "_processes", {}).values()):
            proc.terminate()
        pool.shutdown(wait=False, cancel_futures=True)
        raise
    pool.shutdown(wait=True)


def _worker_init() -> None:
    """In each worker: die with the parent (Linux), and leave Ctrl-C to the parent, which
    stops the workers itself (finished shards are on disk; a resume rebuilds the rest)."""
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        import ctypes

        ctypes.CDLL(None, use_errno=True).prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):  # pragma: no cover - not Linux
        pass


@register_executor("ray")
def _ray_executor(
    fn: Callable[[Task], ShardResult], tasks: list[Task], workers: int
) -> Iterator[ShardResult]:
    try:
        import ray
    except ImportError:
        raise DataError("--executor ray needs Ray: pip install 'sandreg[cluster]'") from None
    started = False
    if not ray.is_initialized():
        # Joins the cluster named by RAY_ADDRESS when set, else starts a one-node local one.
        ray.init(
            num_cpus=None if os.environ.get("RAY_ADDRESS") else workers,
            include_dashboard=False,
            log_to_driver=False,
        )
        started = True
    try:
        remote = ray.remote(fn)
        pending = [remote.remote(t) for t in tasks]
        while pending:
            done, pending = ray.wait(pending, num_returns=1)
            yield ray.get(done[0])
    finally:
        if started:
            ray.shutdown()


def _samples_of(
    kind: str, first: int, count: int, spec: dict[str, Any]
) -> tuple[list[Sample], list[dict[str, Any]]]:
    if kind == "generate":
        config = GeneratorConfig.from_dict(spec["config"])
        return [make_sample(first + k, spec["seed"], config) for k in range(count)], []
    if kind == "cemp":
        split = CempSplit(spec["folder"])
        samples, skipped = [], []
        for case in split.cases[first : first + count]:
            try:
                samples.append(split.sample(case, size=spec["size"], band_px=spec["band_px"]))
            except UnreachableCase as exc:
                log.warning("%s", exc)
                skipped.append({"case": case, "reason": str(exc)})
        return samples, skipped
    raise ValueError(f"unknown task kind {kind!r}")  # pragma: no cover


def build_shard(task: Task) -> ShardResult:
    """Make and write one shard covering source positions [first, first + count)."""
    kind, root, i, first, count, spec = task
    samples, skipped = _samples_of(kind, first, count, spec)
    digest = write_shard(
        Path(root) / shard_name(i),
        samples,
        span=(first, count),
        skipped=[d["case"] for d in skipped],
    )
    fams = dict(collections.Counter(s.family for s in samples))
    return i, digest, len(samples), fams, skipped


def _prepare_folder(root: Path) -> None:
    try:
        root.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OutputError(f"cannot create output folder {root}: {exc.strerror}") from None
    if not os.access(root, os.W_OK | os.X_OK):
        raise OutputError(f"output folder {root} is not writable")


def generate_dataset(
    out: str | os.PathLike[str],
    n: int,
    *,
    seed: int = 0,
    config: GeneratorConfig | None = None,
    shard_size: int = DEFAULT_SHARD_SIZE,
    workers: int | None = None,
    executor: str = "process",
    progress: Callable[[int], None] | None = None,
) -> Dataset:
    """Generate (or finish generating) ``n`` samples into the folder ``out``.

    Rerunning on a folder left by an interrupted run with the same arguments keeps the valid
    shards, rebuilds the rest and gives the same bytes as an uninterrupted run.

    Args:
        out: the dataset folder (created if needed).
        n: number of samples.
        seed: the dataset seed; sample k depends only on (seed, k) and the config.
        config: generation parameters.
        shard_size: samples per shard.
        workers: worker processes (default: all cores).
        executor: ``process`` (default) or ``ray``.
        progress: called with the number of samples finished, after each shard.

    Raises:
        OutputError: the folder cannot be created or written.
        DataError: the folder holds something else (another dataset, other files).
    """
    config = config or GeneratorConfig()
    params = {
        "generator_version": GENERATOR_VERSION,
        "n": int(n),
        "shard_size": int(shard_size),
        "config": config.to_dict(),
    }
    spec = {"config": config.to_dict(), "seed": int(seed)}
    return _build(
        Path(out), "generate", params, spec, int(seed), n, shard_size, executor, workers, progress
    )


def export_cemp(
    split_folder: str | os.PathLike[str],
    out: str | os.PathLike[str],
    *,
    size: int = 256,
    band_px: float = DEFAULT_BAND_PX,
    shard_size: int = DEFAULT_SHARD_SIZE,
    workers: int | None = None,
    executor: str = "process",
    progress: Callable[[int], None] | None = None,
) -> Dataset:
    """Convert a CEMP split folder to a sandreg dataset folder (exact labels recomputed).

    Sample k is the k-th case in file-number order; splits follow the usual index rule.
    """
    split = CempSplit(split_folder)
    n = len(split)
    params = {
        "generator_version": GENERATOR_VERSION,
        "n": n,
        "shard_size": int(shard_size),
        "source": {"cemp": str(Path(split_folder).resolve()), "size": size, "band_px": band_px},
    }
    spec = {"folder": str(split.folder), "size": int(size), "band_px": float(band_px)}
    return _build(Path(out), "cemp", params, spec, -1, n, shard_size, executor, workers, progress)


def _build(
    root: Path,
    kind: str,
    params: dict[str, Any],
    spec: dict[str, Any],
    seed: int,
    n: int,
    shard_size: int,
    executor: str,
    workers: int | None,
    progress: Callable[[int], None] | None,
) -> Dataset:
    if n < 1:
        raise ValueError(f"n must be >= 1, got {n}")
    if shard_size < 1:
        raise ValueError(f"shard_size must be >= 1, got {shard_size}")
    run_tasks = EXECUTORS.get(executor)  # an unknown name lists the valid ones
    _prepare_folder(root)
    manifest_path = root / "manifest.json"
    if manifest_path.exists():
        old = read_manifest(root)
        if old.get("params") != params or old.get("seed") != seed:
            raise DataError(
                f"output folder {root} holds a different dataset (seed {old.get('seed')}, "
                f"{old.get('params', {}).get('n')} samples); choose another --out"
            )
    else:
        others = [p.name for p in root.iterdir() if not p.name.startswith(".shard-")]
        if others:
            raise DataError(
                f"output folder {root} is not empty and is not a sandreg dataset "
                f"(found {others[0]})"
            )
    n_shards = (n + shard_size - 1) // shard_size
    ranges = [(i, i * shard_size, min(shard_size, n - i * shard_size)) for i in range(n_shards)]
    doc: dict[str, Any] = {
        "format": FORMAT,
        "status": "incomplete",
        "seed": int(seed),
        "params": params,
        "n": int(n),
        "shards": [],
    }
    write_manifest(root, doc)
    for stale in root.glob(".shard-*"):  # temporary files of a killed run
        stale.unlink()

    results: dict[int, ShardResult] = {}
    todo: list[Task] = []
    for i, first, count in ranges:
        path = root / shard_name(i)
        if path.exists():
            try:
                shard = Shard.load(path)
                if shard.span == (first, count):
                    counts = collections.Counter(str(f) for f in shard.a["family"])
                    skipped = [
                        {"case": int(c), "reason": "skipped in an earlier run"}
                        for c in shard.a.get("skipped", [])
                    ]
                    results[i] = (i, sha256_file(path), len(shard), dict(counts), skipped)
                    continue
                log.warning(
                    "rebuilding %s: it covers %s, expected %s", path, shard.span, (first, count)
                )
            except DataError as exc:
                log.warning("rebuilding %s: %s", path, exc)
        todo.append((kind, str(root), i, first, count, spec))
    done = sum(ranges[i][2] for i in results)
    if progress:
        progress(done)
    t0 = time.perf_counter()
    for res in run_tasks(build_shard, todo, workers or os.cpu_count() or 1):
        results[res[0]] = res
        done += ranges[res[0]][2]
        if progress:
            progress(done)
    elapsed = time.perf_counter() - t0

    families: collections.Counter[str] = collections.Counter()
    shards: list[dict[str, Any]] = []
    skipped_all: list[dict[str, Any]] = []
    position = 0
    for i, first, count in ranges:
        _, digest, written, fams, skipped = results[i]
        families.update(fams)
        skipped_all.extend(skipped)
        shards.append(
            {
                "file": shard_name(i),
                "first": position,
                "count": written,
                "span": [first, count],
                "sha256": digest,
            }
        )
        position += written
    n = position
    splits = collections.Counter(split_of(k) for k in range(n))
    doc.update(
        status="complete",
        n=n,
        skipped=sorted(skipped_all, key=lambda d: d["case"]),
        shards=shards,
        splits={"rule": SPLIT_RULE, "counts": {s: splits[s] for s in ("train", "val", "test")}},
        families=dict(sorted(families.items())),
        build={
            "seconds_last_run": round(elapsed, 3),
            "samples_last_run": sum(t[4] for t in todo),
            "workers": workers or os.cpu_count(),
            "executor": executor,
        },
    )
    write_manifest(root, doc)
    return Dataset.open(root)
