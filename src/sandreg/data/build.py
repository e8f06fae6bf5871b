"""Building a dataset folder: shards in parallel (processes or Ray), resumable, atomic."""

from __future__ import annotations

import collections
import logging
import os
import signal
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np

from sandreg._atomic import signals_deferred
from sandreg._cpu import usable_cpus
from sandreg._files import sha256_file
from sandreg._killpoint import kill_point
from sandreg.data._reaper import start_reaper
from sandreg.data.generate import GENERATOR_VERSION, GeneratorConfig, make_sample
from sandreg.data.sample import DEFAULT_BAND_PX, Sample
from sandreg.data.store import (
    FORMAT,
    SPLIT_RULE,
    SPLITS,
    DataError,
    Dataset,
    Shard,
    read_manifest,
    shard_name,
    split_codes,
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
        # Ctrl-C or SIGTERM while the pool forks its workers and takes the tasks is held
        # until it has: an interrupt inside the executor's own bookkeeping can leave it
        # unable to shut down
        with signals_deferred():
            futures = [pool.submit(fn, t) for t in tasks]
        for f in as_completed(futures):
            yield f.result()
    except BaseException:  # Ctrl-C, SIGTERM, an error, or the caller stopped: stop them now
        procs = list(getattr(pool, "_processes", {}).values())
        for proc in procs:
            proc.terminate()
        pool.shutdown(wait=False, cancel_futures=True)
        for proc in procs:  # gone before the caller removes their temporary files
            proc.join(2.0)
            if proc.is_alive():  # pragma: no cover - SIGTERM is not caught in workers
                proc.kill()
                proc.join(1.0)
        raise
    pool.shutdown(wait=True)


def _worker_init() -> None:
    """In each worker: die with the parent (Linux), leave Ctrl-C to the parent, which stops
    the workers itself (finished shards are on disk; a resume rebuilds the rest), and die at
    once on SIGTERM (the parent's handler, inherited by a forked worker, is reset)."""
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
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
    reaper = None
    try:
        if not ray.is_initialized():
            # Joins the cluster named by RAY_ADDRESS when set, else starts a one-node local
            # one, whose processes the reaper kills when this process ends in any way (Ray
            # leaves its agents running after a killed driver).
            local = not os.environ.get("RAY_ADDRESS")
            if local:
                reaper = start_reaper()
            handler = _sigterm_handler()
            ray.init(
                num_cpus=workers if local else None,
                include_dashboard=False,
                log_to_driver=False,
            )
            started = True
            if handler is not None:  # ray.init installs its own (sys.exit(15))
                signal.signal(signal.SIGTERM, handler)
        remote = ray.remote(fn)
        pending = [remote.remote(t) for t in tasks]
        while pending:
            done, pending = ray.wait(pending, num_returns=1)
            yield ray.get(done[0])
    finally:
        try:
            if started:
                ray.shutdown()
        finally:
            if reaper is not None:
                reaper.stop()


def _sigterm_handler() -> Any:
    """The SIGTERM handler in place, None where it cannot be read or set (not the main
    thread)."""
    import threading

    if threading.current_thread() is not threading.main_thread():
        return None
    return signal.getsignal(signal.SIGTERM)


def _samples_of(
    kind: str, first: int, count: int, spec: dict[str, Any]
) -> tuple[list[Sample], list[dict[str, Any]]]:
    from sandreg.data.cemp import CempSplit, UnreachableCase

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
    if kind == "fields":
        return _with_fields(Dataset.open(spec["source"]), first, count), []
    raise ValueError(f"unknown task kind {kind!r}")  # pragma: no cover


def _with_fields(source: Dataset, first: int, count: int) -> list[Sample]:
    """Samples ``first:first + count`` of ``source``, each with the exact distance field
    from its start; the visibility graph is built once per map."""
    import dataclasses

    from sandreg.geometry.fields import geodesic_field
    from sandreg.geometry.oracle import VisibilityGraph

    out: list[Sample] = []
    graph: VisibilityGraph | None = None
    for k in range(first, first + count):
        s = source[k]
        if graph is None or not np.array_equal(graph.occupied, s.occupied):
            graph = VisibilityGraph.build(s.occupied)
        field = geodesic_field(s.occupied, s.start, graph=graph).astype(np.float32)
        out.append(dataclasses.replace(s, distance_field=field))
    return out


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
    kill_point("shard-written", i)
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
    from sandreg.data.cemp import CempSplit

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


FIELDS_VERSION = 1
"""Bumped when :func:`sandreg.geometry.fields.geodesic_field` changes its output."""


def derive_fields(
    source: str | os.PathLike[str],
    out: str | os.PathLike[str],
    *,
    n: int | None = None,
    shard_size: int = DEFAULT_SHARD_SIZE,
    workers: int | None = None,
    executor: str = "process",
    progress: Callable[[int], None] | None = None,
) -> Dataset:
    """A copy of the dataset ``source`` (its first ``n`` samples, default all) in which every
    sample also holds the exact distance field from its start
    (:func:`sandreg.geometry.fields.geodesic_field`), for training distance-field models;
    resumable like :func:`generate_dataset`.  Sample k is the source's sample k, so the
    splits (by map identity) are the source's."""
    src = Dataset.open(source)
    if n is not None and n < 1:
        raise ValueError(f"n must be >= 1, got {n}")
    n = len(src) if n is None else min(int(n), len(src))
    params = {
        "fields_version": FIELDS_VERSION,
        "n": n,
        "shard_size": int(shard_size),
        "source": {"dataset": str(src.root.resolve()), "checksum": src.checksum},
    }
    spec = {"source": str(src.root.resolve())}
    seed = int(src.manifest.get("seed", -1))
    return _build(
        Path(out), "fields", params, spec, seed, n, shard_size, executor, workers, progress
    )


def _remove_temporaries(root: Path) -> None:
    for stale in root.glob(".shard-*"):
        stale.unlink(missing_ok=True)
    for stale in root.glob(".manifest.json.*"):
        stale.unlink(missing_ok=True)


def _recorded_shards(manifest: dict[str, Any]) -> dict[int, str]:
    """The shard checksums an earlier run recorded: all of them in a complete manifest,
    those finished so far in an incomplete one."""
    out: dict[int, str] = {}
    try:
        if manifest.get("status") == "complete":
            for info in manifest.get("shards", []):
                out[int(str(info["file"])[6:11])] = str(info["sha256"])
        else:
            for key, digest in dict(manifest.get("finished", {})).items():
                out[int(key)] = str(digest)
    except (KeyError, TypeError, ValueError):  # a hand-edited manifest: check every shard
        return {}
    return out


def _reuse_shard(
    path: Path, i: int, first: int, count: int, sha256: str | None
) -> ShardResult | None:
    """The result of shard ``i`` already on disk, or None when it must be (re)built: it is
    missing, fails the checksum an earlier run recorded, cannot be decoded (truncated,
    damaged) or covers other samples."""
    if not path.exists():
        return None
    try:
        digest = sha256_file(path)
        if sha256 is not None and digest != sha256:
            raise DataError(f"dataset shard is corrupted (checksum mismatch): {path}")
        shard = Shard.load(path)
    except (DataError, OSError) as exc:
        log.warning("rebuilding %s: %s", path, exc)
        return None
    if shard.span != (first, count):
        log.warning("rebuilding %s: it covers %s, expected %s", path, shard.span, (first, count))
        return None
    counts = collections.Counter(str(f) for f in shard.a["family"])
    skipped = [
        {"case": int(c), "reason": "skipped in an earlier run"} for c in shard.a.get("skipped", [])
    ]
    return i, digest, len(shard), dict(counts), skipped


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
    known: dict[int, str] = {}  # shard index -> SHA-256 recorded by an earlier run
    if manifest_path.exists():
        old = read_manifest(root)
        if old.get("params") != params or old.get("seed") != seed:
            shards_here = sorted(root.glob("shard-*.npz"))
            if old.get("status") == "complete" or shards_here:
                raise DataError(
                    f"output folder {root} holds a different dataset (seed {old.get('seed')}, "
                    f"{old.get('params', {}).get('n')} samples); choose another --out"
                )
            # an earlier run that stopped before its first shard: nothing to keep
            log.info("%s: replacing the manifest of a run that wrote no shard", root)
        else:
            known = _recorded_shards(old)
    else:
        others = [p.name for p in root.iterdir() if not p.name.startswith(".shard-")]
        if others:
            raise DataError(
                f"output folder {root} is not empty and is not a sandreg dataset "
                f"(found {others[0]})"
            )
    n_shards = (n + shard_size - 1) // shard_size
    ranges = [(i, i * shard_size, min(shard_size, n - i * shard_size)) for i in range(n_shards)]
    _remove_temporaries(root)  # of a killed run

    results: dict[int, ShardResult] = {}
    todo: list[Task] = []
    for i, first, count in ranges:
        res = _reuse_shard(root / shard_name(i), i, first, count, known.get(i))
        if res is not None:
            results[i] = res
        else:
            todo.append((kind, str(root), i, first, count, spec))
    doc: dict[str, Any] = {
        "format": FORMAT,
        "status": "incomplete",
        "seed": int(seed),
        "params": params,
        "n": int(n),
        "shards": [],
        "finished": {},
    }

    def record() -> None:
        doc["finished"] = {str(i): results[i][1] for i in sorted(results)}
        write_manifest(root, doc)

    record()
    kill_point("started")
    done = sum(ranges[i][2] for i in results)
    if progress:
        progress(done)
    t0 = time.perf_counter()
    try:
        finished = run_tasks(build_shard, todo, workers or usable_cpus())
        try:
            for res in finished:
                results[res[0]] = res
                with signals_deferred():
                    record()  # a resume trusts this shard by its checksum
                kill_point("shard-recorded", res[0])
                done += ranges[res[0]][2]
                if progress:
                    progress(done)
        finally:
            close = getattr(finished, "close", None)
            if close is not None:  # a generator: stop its workers now, not when collected
                close()
    except BaseException:
        # the workers are stopped: remove their temporary files, and a manifest that
        # would only block the folder when no shard was made
        _remove_temporaries(root)
        if not results and not any(root.glob("shard-*.npz")):
            manifest_path.unlink(missing_ok=True)
        raise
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
    codes = [0, 0, 0]  # split counts by map identity (SPLIT_CODES order)
    for info in shards:
        shard = Shard.load(root / info["file"], info["sha256"])
        for c in split_codes(shard.a["occupied"], shard.shape):
            codes[int(c)] += 1
    splits = dict(zip(SPLITS, codes))
    doc.pop("finished", None)
    doc.update(
        status="complete",
        n=n,
        skipped=sorted(skipped_all, key=lambda d: d["case"]),
        shards=shards,
        splits={"rule": SPLIT_RULE, "counts": splits},
        families=dict(sorted(families.items())),
        build={
            "seconds_last_run": round(elapsed, 3),
            "samples_last_run": sum(t[4] for t in todo),
            "workers": workers or usable_cpus(),
            "executor": executor,
        },
    )
    write_manifest(root, doc)
    return Dataset.open(root)
