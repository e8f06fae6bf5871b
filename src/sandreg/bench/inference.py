"""``sandreg bench inference``: the network's time per goal pair, as the planner pays it.

Every pair of a scenario's goals goes through ``predict_pairs`` (drawing the inputs, the
forward pass in batches, the regions kept as the planner keeps them), for each runtime
(``openvino``, ``onnx``), ONNX file, thread count and spin setting asked for (spinning is
ONNX Runtime's; each runtime's default file is its shipped one); the figure is the median
over repeats of the whole call's time divided by the pairs, less the region lengths' share
(the paths measured in the predicted regions, :func:`sandreg.planners.lengths.region_lengths`),
which is reported beside it (idle machine). Each setting runs on an idle machine and, with ``busy``,
again while a second process spins on one core (another job holding a core: the case where
a thread policy can collapse). The settings alternate within each repeat, so they share
whatever else the machine does, and ratios between them are side by side.
"""

from __future__ import annotations

import multiprocessing as mp
import platform
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from sandreg._cpu import usable_cpus


def _spin(stop: Any) -> None:  # pragma: no cover - runs in the busy process
    x = 0
    while not stop.is_set():
        x += 1


class _Busy:
    """A second process spinning on one core while the block runs."""

    def __enter__(self) -> _Busy:
        ctx = mp.get_context("spawn")
        self.stop = ctx.Event()
        self.proc = ctx.Process(target=_spin, args=(self.stop,), daemon=True)
        self.proc.start()
        time.sleep(0.3)
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop.set()
        self.proc.join(timeout=5)
        if self.proc.is_alive():  # pragma: no cover
            self.proc.kill()


def _policy_runs(predictor: Any) -> dict[str, int]:
    """Batches run so far by each thread count of an OpenVINO predictor ({} otherwise)."""
    graph = getattr(getattr(predictor, "backend", None), "graph", None)
    policy = getattr(graph, "policy", None)
    if policy is None or len(policy.requests) < 2:
        return {}
    return {str(n): runs for (n, _), runs in zip(policy.requests, policy.runs)}


def bench_inference(
    weights: Sequence[str | None] = (None,),
    *,
    runtimes: Sequence[str] = ("openvino", "onnx"),
    scenario: str = "complex",
    threads: Sequence[int | None] = (None,),  # None: auto
    spin: Sequence[bool] = (False,),
    batch_size: int = 8,
    repeats: int = 5,
    busy: bool = True,
    progress: Callable[[str], None] | None = None,
) -> dict[str, Any]:
    """Time ``predict_pairs`` on every pair of ``scenario``'s goals for each setting."""
    from sandreg.models.backends import OnnxBackend, OpenVinoBackend, shipped_path
    from sandreg.models.kinds import get_kind
    from sandreg.models.pairs import NetworkPairPredictor
    from sandreg.planners.lengths import RegionLengths
    from sandreg.scenarios import load_scenario

    kind = get_kind("sreg")
    region_lengths = RegionLengths()

    sc = load_scenario(scenario)
    ia, ib = np.triu_indices(len(sc.goals), 1)
    pairs = np.stack([sc.goals[ia], sc.goals[ib]], axis=1)
    settings: list[dict[str, Any]] = []
    for runtime in runtimes:
        for w in weights:
            for t in threads:
                for s in spin if runtime == "onnx" else (None,):
                    path = Path(w) if w is not None else shipped_path(kind, runtime)
                    backend: OnnxBackend | OpenVinoBackend
                    if runtime == "onnx":
                        backend = OnnxBackend(path, kind, threads=t, spin=bool(s))
                    else:
                        backend = OpenVinoBackend(path, kind, threads=t, warm_batch=batch_size)
                    predictor = NetworkPairPredictor(backend, batch_size=batch_size)
                    predictor.predict_pairs(sc.map, pairs[: batch_size * 2])  # warm up
                    settings.append(
                        {
                            "runtime": runtime,
                            "precision": backend.precision,
                            "weights": str(path),
                            "threads": t if t else "auto",
                            "spin": s,
                            "predictor": predictor,
                        }
                    )
    loads = ("idle", "one core busy") if busy else ("idle",)
    for load in loads:
        times: list[list[float]] = [[] for _ in settings]
        geo: list[list[float]] = [[] for _ in settings]
        ctx = _Busy() if load != "idle" else None
        if ctx is not None:
            ctx.__enter__()
        before = [_policy_runs(st["predictor"]) for st in settings]
        try:
            for rep in range(repeats):
                for k, st in enumerate(settings):
                    t0 = time.perf_counter()
                    pred = st["predictor"].predict_pairs(sc.map, pairs)
                    spent = time.perf_counter() - t0
                    lengths_s = region_lengths.lengths(sc.map, pairs, pred).seconds
                    times[k].append(spent / len(pairs) * 1000.0)
                    geo[k].append(lengths_s / len(pairs) * 1000.0)
                if progress is not None:
                    progress(f"{load}: repeat {rep + 1}/{repeats}")
        finally:
            if ctx is not None:
                ctx.__exit__(None, None, None)
        for k, st in enumerate(settings):
            st[load] = {
                "median_ms_per_pair": float(np.median(times[k])),
                "ms_per_pair": [round(v, 4) for v in times[k]],
                "region_lengths_median_ms_per_pair": float(np.median(geo[k])),
            }
            runs = _policy_runs(st["predictor"])
            if runs:  # how many batches each thread count ran (OpenVINO's adaptive policy)
                st[load]["batches_by_threads"] = {n: runs[n] - before[k].get(n, 0) for n in runs}
    rows = []
    for st in settings:
        row = {k: v for k, v in st.items() if k != "predictor"}
        if busy:
            row["busy_over_idle"] = (
                row["one core busy"]["median_ms_per_pair"] / row["idle"]["median_ms_per_pair"]
            )
        rows.append(row)
    return {
        "scenario": scenario,
        "pairs": len(pairs),
        "batch_size": batch_size,
        "repeats": repeats,
        "machine": {
            "cpus": usable_cpus(),
            "processor": platform.processor() or platform.machine(),
            "python": platform.python_version(),
        },
        "rows": rows,
    }


def format_table(doc: dict[str, Any]) -> str:
    busy = any("one core busy" in r for r in doc["rows"])
    head = "| runtime | ONNX file | threads | spin | idle ms/pair | + region lengths ms/pair |"
    rule = "|---|---|---|---|---|---|"
    if busy:
        head += " one core busy ms/pair | busy / idle |"
        rule += "---|---|"
    lines = [
        f"{doc['scenario']}: {doc['pairs']} pairs, batches of {doc['batch_size']}, "
        f"median of {doc['repeats']} repeats; ms/pair: drawing the inputs and the network, "
        "then the region lengths",
        head,
        rule,
    ]
    for r in doc["rows"]:
        spin = {None: "-", True: "yes", False: "no"}[r["spin"]]
        line = (
            f"| {r['precision']} | {Path(r['weights']).name} | {r['threads']} | {spin} | "
            f"{r['idle']['median_ms_per_pair']:.2f} | "
            f"{r['idle']['region_lengths_median_ms_per_pair']:.2f} |"
        )
        if busy:
            line += (
                f" {r['one core busy']['median_ms_per_pair']:.2f} | {r['busy_over_idle']:.2f}x |"
            )
        lines.append(line)
    for r in doc["rows"]:
        counts = {
            load: r[load]["batches_by_threads"]
            for load in ("idle", "one core busy")
            if load in r and "batches_by_threads" in r[load]
        }
        if counts:
            said = "; ".join(
                f"{load}: " + ", ".join(f"{n} threads {c}" for n, c in by.items())
                for load, by in counts.items()
            )
            lines.append(f"{r['precision']}, threads auto: batches run by {said}")
    return "\n".join(lines)
