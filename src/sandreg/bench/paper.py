"""``sandreg bench paper``: the paper's experiments (Table I, Figs. 9-12) with the exact optimum.

Algorithms are built fresh for every run from factories (as OMPL's benchmark does), with the
paper's settings: at most 2,000 samples per planner query, k = 0.1, LKH tours.  The S&Reg
network is loaded once per worker process and its load time recorded apart.  ``oracle`` (the
exact any-angle optimum) is the reference of every cost ratio.

Scenarios (our maps modelled on the paper's Fig. 8, not its maps):

* ``simple``: 5 goals among four rectangular blocks.
* ``paper-complex``: 12 goals in nine rooms joined by 12-16 px gaps, with dense blocks: the
  paper's complex scenario has narrow passages that its baselines still cross; ours are wide
  enough for their 8 px steps.
* ``complex`` (extra, harder): the same layout with 5-7 px gaps, where 8 px steps rarely
  pass within 2,000 samples.
* the sweep (Fig. 12): the first N goals of ``paper-complex-24``, N in 4 ... 24.

Outputs (all in one folder, written whole or not at all): ``records.json`` and
``records.csv`` (one row per run), ``summary.md`` (Table I, the cost/time table, the sweep),
``fig9_paths.png``, ``fig10_cost.png``, ``fig11_time.png``, ``fig12_sweep.png``.
"""

from __future__ import annotations

import csv
import io
import json
import math
import os
import platform
import shutil
import tempfile
import time
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from sandreg._cpu import usable_cpus
from sandreg._json import strict
from sandreg._version import __version__
from sandreg.planners.base import MultiGoalPlanner, TourResult
from sandreg.scenarios import load_scenario

SCHEMA = "sandreg.bench-paper/1"
SCENARIOS = ("simple", "paper-complex", "complex")
SWEEP_SCENARIO = "paper-complex-24"
SWEEP_GOALS = (4, 6, 8, 10, 12, 16, 20, 24)
MAX_SAMPLES = 2000
K = 0.1


@dataclass(frozen=True)
class Algorithm:
    """A name, the paper's label, its options, and a factory building a fresh planner."""

    name: str
    label: str
    options: dict[str, Any]
    factory: Callable[..., MultiGoalPlanner]
    network: str = ""
    """The loaded predictor it plans with: ``sreg`` (the S&Reg network), ``field`` (the
    distance-field network) or none."""


def algorithms() -> list[Algorithm]:
    from sandreg.planners.baselines import AllPairsRRTStar, EuclideanRRTStar
    from sandreg.planners.sff import SpaceFillingForest
    from sandreg.planners.sreg import SRegFieldPlanner, SRegPlanner

    budget = {"max_samples": MAX_SAMPLES, "tour_method": "lkh"}
    return [
        Algorithm("rrt-star", "RRT*", budget, AllPairsRRTStar),
        Algorithm("euclidean-rrt-star", "Euclidean RRT*", budget, EuclideanRRTStar),
        Algorithm("sff", "SFF", budget, SpaceFillingForest),
        Algorithm(
            "sreg-raw",
            "S&Reg (paper: regression lengths, raw legs)",
            {**budget, "k": K, "refine": False, "lengths": "regression"},
            SRegPlanner,
            "sreg",
        ),
        Algorithm("sreg", "S&Reg (refined)", {**budget, "k": K}, SRegPlanner, "sreg"),
        Algorithm(
            "sreg-field",
            "S&Reg-field (a distance field per goal)",
            {**budget, "k": K},
            SRegFieldPlanner,
            "field",
        ),
    ]


def canonical_order(order: list[int]) -> list[int]:
    """Rotated to start at goal 0, read in the direction whose second goal is the lower."""
    if not order:
        return []
    cycle = order[:-1] if order[0] == order[-1] else list(order)
    k = cycle.index(0)
    cycle = cycle[k:] + cycle[:k]
    if len(cycle) > 2 and cycle[-1] < cycle[1]:
        cycle = [cycle[0], *reversed(cycle[1:])]
    return [*cycle, cycle[0]]


# --- runs ---------------------------------------------------------------------------------
_WORKER: dict[str, Any] = {}


def _init_worker(threads: int, field: bool, field_weights: str | None) -> None:
    """Load the networks once in this process (timed); other planners need nothing."""
    from sandreg.models.runtime import load_predictor

    t0 = time.perf_counter()
    _WORKER["sreg"] = load_predictor("sreg", threads=threads)
    _WORKER["load_s"] = time.perf_counter() - t0
    if field:
        _WORKER["field"] = load_predictor("field", weights=field_weights, threads=threads)
    _WORKER["pid"] = os.getpid()


def field_network_available(field_weights: str | os.PathLike[str] | None) -> bool:
    """Whether ``sreg-field`` can run: weights given, or a field network shipped."""
    from sandreg.models.kinds import get_kind
    from sandreg.models.runtime import shipped_path

    return field_weights is not None or shipped_path(get_kind("field"), "openvino").is_file()


def _names(doc: dict[str, Any]) -> list[str]:
    """The algorithms a run holds records of, in the table's order."""
    present = {r["algorithm"] for r in doc["records"]}
    return [a.name for a in algorithms() if a.name in present]


Task = tuple[str, str, int, int]  # (algorithm, scenario, goals, seed)


def _run(task: Task) -> dict[str, Any]:
    name, scenario, m, seed = task
    algo = next(a for a in algorithms() if a.name == name)
    sc = load_scenario(scenario)
    goals = sc.goals[:m]
    options = dict(algo.options)
    if algo.network:  # the network loaded once in this process
        options["predictor"] = _WORKER[algo.network]
    planner = algo.factory(**options)
    t0 = time.perf_counter()
    r = planner.plan(sc.map, goals, rng=np.random.default_rng(seed))
    wall = time.perf_counter() - t0
    ok = bool(r.success and sc.map.path_free(r.path))
    return {
        "algorithm": name,
        "label": algo.label,
        "options": {k: v for k, v in algo.options.items()},
        "scenario": scenario,
        "goals": m,
        "seed": seed,
        "success": ok,
        "cost": r.cost if ok else None,
        "order": canonical_order(r.order) if ok else [],
        "time_s": wall,
        "timings": {k: float(v) for k, v in r.timings.items()},
        "samples": r.samples,
        "missing_pairs": len(r.missing_pairs),
        "complete_weights": r.complete_weights,
        "fallback_legs": len(r.fallback_legs),
        "worker": _WORKER.get("pid", os.getpid()),
        "message": r.message if not ok else "",
        "_path": r.path.tolist() if ok and seed == 0 else None,
    }


def _optimum(scenario: str, m: int) -> TourResult:
    from sandreg.planners import plan_tour

    sc = load_scenario(scenario)
    return plan_tour(sc.map, sc.goals[:m], "oracle", tour_method="exact" if m <= 13 else "lkh")


def tasks(runs: int, quick: bool, names: list[str] | None = None) -> list[Task]:
    """Every run: ``names`` (default: every algorithm) on each scenario, and the sweep."""
    names = names if names is not None else [a.name for a in algorithms()]
    sweep = (4, 8) if quick else SWEEP_GOALS
    out: list[Task] = []
    for scenario in SCENARIOS:
        m = len(load_scenario(scenario).goals)
        out += [(n, scenario, m, s) for n in names for s in range(runs)]
    out += [(n, SWEEP_SCENARIO, m, s) for m in sweep for n in names for s in range(runs)]
    return out


def run_paper(
    out: str | os.PathLike[str],
    *,
    runs: int = 20,
    quick: bool = False,
    workers: int | None = None,
    progress: bool = True,
    field_weights: str | os.PathLike[str] | None = None,
) -> dict[str, Any]:
    """Run everything and write the folder ``out`` (replaced whole, atomically);
    ``field_weights``: the distance-field network ``sreg-field`` runs (default: the shipped
    one; without either, ``sreg-field`` is left out)."""
    from concurrent.futures import ProcessPoolExecutor

    from tqdm import tqdm

    runs = 2 if quick else runs
    workers = max(1, workers or usable_cpus())
    threads = max(1, usable_cpus() // workers)
    with_field = field_network_available(field_weights)
    names = [a.name for a in algorithms() if with_field or a.network != "field"]
    todo = tasks(runs, quick, names)
    fw = None if field_weights is None else str(field_weights)
    t0 = time.perf_counter()
    optima: dict[str, dict[str, Any]] = {}
    for scenario, m in sorted({(t[1], t[2]) for t in todo}):
        o = _optimum(scenario, m)
        optima[f"{scenario}/{m}"] = {
            "cost": o.cost,
            "order": canonical_order(o.order),
            "path": o.path.tolist(),
            "time_s": o.timings["total"],
        }
    records: list[dict[str, Any]] = []
    loads: list[float] = []
    # the slowest runs first, so that the workers finish together
    todo.sort(key=lambda t: -(t[2] ** 2) * (3 if t[0] == "rrt-star" else 1))
    init = (threads, with_field, fw)
    with ProcessPoolExecutor(workers, initializer=_init_worker, initargs=init) as pool:
        loads = list(pool.map(_load_time, range(workers)))
        bar = tqdm(total=len(todo), desc="bench paper", unit="run", disable=not progress)
        for rec in pool.map(_run, todo, chunksize=1):
            key = f"{rec['scenario']}/{rec['goals']}"
            rec["optimum"] = optima[key]["cost"]
            rec["cost_ratio"] = rec["cost"] / rec["optimum"] if rec["success"] else None
            records.append(rec)
            bar.update()
        bar.close()
    doc = {
        "schema": SCHEMA,
        "sandreg": __version__,
        "settings": {
            "runs": runs,
            "quick": quick,
            "workers": workers,
            "threads_per_worker": threads,
            "max_samples": MAX_SAMPLES,
            "k": K,
            "algorithms": names,
            "scenarios": list(SCENARIOS),
            "sweep": {"scenario": SWEEP_SCENARIO, "goals": [4, 8] if quick else list(SWEEP_GOALS)},
        },
        "machine": {
            "python": platform.python_version(),
            "platform": platform.platform(),
            "processor": platform.processor() or platform.machine(),
            "cpus": usable_cpus(),
        },
        "network_load_s": loads,
        "optima": {k: {kk: vv for kk, vv in v.items() if kk != "path"} for k, v in optima.items()},
        "wall_s": time.perf_counter() - t0,
        "records": [{k: v for k, v in r.items() if not k.startswith("_")} for r in records],
    }
    _write_folder(Path(out), doc, records, optima)
    return doc


def _load_time(_: int) -> float:
    time.sleep(0.05)  # let each worker take one of these
    return float(_WORKER["load_s"])


# --- outputs ------------------------------------------------------------------------------
def _write_folder(
    out: Path, doc: dict[str, Any], records: list[dict[str, Any]], optima: dict[str, Any]
) -> None:
    out = out.resolve()
    parent = out.parent
    if not parent.is_dir():
        from sandreg.errors import OutputError

        raise OutputError(f"cannot write {out}: folder {parent} does not exist")
    tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.", dir=parent))
    umask = os.umask(0)  # mkdtemp makes a 0700 folder; give the result the usual permissions
    os.umask(umask)
    os.chmod(tmp, 0o777 & ~umask)
    try:
        (tmp / "records.json").write_text(json.dumps(strict(doc), indent=1, allow_nan=False) + "\n")
        _write_csv(tmp / "records.csv", doc["records"], doc["machine"])
        (tmp / "summary.md").write_text(summary_markdown(doc))
        _plots(tmp, doc, records, optima)
        if out.exists():
            old = Path(tempfile.mkdtemp(prefix=f".{out.name}.old.", dir=parent))
            os.replace(out, old / "x")
            os.replace(tmp, out)
            shutil.rmtree(old, ignore_errors=True)
        else:
            os.replace(tmp, out)
    finally:
        if tmp.exists():
            shutil.rmtree(tmp, ignore_errors=True)


CSV_FIELDS = (
    "algorithm",
    "scenario",
    "goals",
    "seed",
    "success",
    "cost",
    "optimum",
    "cost_ratio",
    "time_s",
    "samples",
    "missing_pairs",
    "fallback_legs",
    "order",
)


def _write_csv(path: Path, records: list[dict[str, Any]], machine: dict[str, Any]) -> None:
    buf = io.StringIO()
    w = csv.writer(buf)
    w.writerow([*CSV_FIELDS, "timings", "options", "sandreg", "machine"])
    where = json.dumps(machine, sort_keys=True)
    for r in records:
        row = [r[f] if f != "order" else " ".join(map(str, r["order"])) for f in CSV_FIELDS]
        w.writerow([*row, json.dumps(r["timings"]), json.dumps(r["options"]), __version__, where])
    path.write_text(buf.getvalue())


def _stats(values: list[float]) -> dict[str, float | None]:
    v = [x for x in values if x is not None and math.isfinite(x)]
    if not v:
        return {"median": None, "q1": None, "q3": None}
    q1, med, q3 = np.percentile(v, [25, 50, 75])
    return {"median": float(med), "q1": float(q1), "q3": float(q3)}


def group(
    records: list[dict[str, Any]], scenario: str, goals: int, algo: str
) -> list[dict[str, Any]]:
    return [
        r
        for r in records
        if r["scenario"] == scenario and r["goals"] == goals and r["algorithm"] == algo
    ]


def summary_rows(doc: dict[str, Any]) -> list[dict[str, Any]]:
    rows = []
    recs = doc["records"]
    names = _names(doc)
    for scenario in doc["settings"]["scenarios"]:
        m = next(r["goals"] for r in recs if r["scenario"] == scenario)
        for name in names:
            rs = group(recs, scenario, m, name)
            if not rs:
                continue
            stages = sorted({k for r in rs for k in r["timings"] if k not in ("total", "load")})
            rows.append(
                {
                    "scenario": scenario,
                    "goals": m,
                    "algorithm": name,
                    "runs": len(rs),
                    "success": sum(r["success"] for r in rs),
                    "cost": _stats([r["cost"] for r in rs if r["success"]]),
                    "cost_ratio": _stats([r["cost_ratio"] for r in rs if r["success"]]),
                    "time": _stats([r["time_s"] for r in rs]),
                    "stages": {
                        s: _stats([r["timings"].get(s, 0.0) for r in rs])["median"] for s in stages
                    },
                    "fallback_legs": sum(r["fallback_legs"] for r in rs),
                    "missing_pairs": _stats([float(r["missing_pairs"]) for r in rs])["median"],
                }
            )
    return rows


def _fmt(v: float | None, spec: str) -> str:
    return "-" if v is None else format(v, spec)


def summary_markdown(doc: dict[str, Any]) -> str:
    recs = doc["records"]
    lines = [
        "# `sandreg bench paper` summary",
        "",
        f"sandreg {doc['sandreg']}; {doc['settings']['runs']} runs per algorithm and scenario; "
        f"at most {MAX_SAMPLES} samples per planner query; k = {K}; "
        f"{doc['settings']['workers']} worker processes on {doc['machine']['cpus']} CPUs "
        f"({doc['machine']['processor']}); network load per worker: "
        + ", ".join(f"{x:.2f} s" for x in doc["network_load_s"])
        + f"; wall {doc['wall_s'] / 60:.1f} min.",
        "",
        "## Table I: visiting orders (canonical; * = the exact optimum's order)",
        "",
        "| algorithm | scenario | order | runs |",
        "|---|---|---|---|",
    ]
    names = _names(doc)
    for scenario in doc["settings"]["scenarios"]:
        m = next(r["goals"] for r in recs if r["scenario"] == scenario)
        best = doc["optima"][f"{scenario}/{m}"]["order"]
        lines.append(f"| oracle | {scenario} | {','.join(map(str, best))} * | exact |")
        for name in names:
            rs = group(recs, scenario, m, name)
            counts = Counter(tuple(r["order"]) for r in rs if r["success"])
            failed = sum(not r["success"] for r in rs)
            for order, n in counts.most_common():
                mark = " *" if list(order) == best else ""
                lines.append(f"| {name} | {scenario} | {','.join(map(str, order))}{mark} | {n} |")
            if failed:
                lines.append(f"| {name} | {scenario} | (failed: no tour) | {failed} |")
    lines += [
        "",
        "## Figs. 10 and 11: cost and time",
        "",
        "| scenario | algorithm | success | cost median [IQR] px | cost / optimum "
        "| time median [IQR] s | time by stage (median s) |",
        "|---|---|---|---|---|---|---|",
    ]
    for row in summary_rows(doc):
        c, cr, t = row["cost"], row["cost_ratio"], row["time"]
        stages = ", ".join(f"{k} {v:.3f}" for k, v in row["stages"].items() if v is not None)
        lines.append(
            f"| {row['scenario']} | {row['algorithm']} | {row['success']}/{row['runs']} | "
            f"{_fmt(c['median'], '.1f')} [{_fmt(c['q1'], '.1f')}, {_fmt(c['q3'], '.1f')}] | "
            f"{_fmt(cr['median'], '.3f')} | {_fmt(t['median'], '.3f')} "
            f"[{_fmt(t['q1'], '.3f')}, {_fmt(t['q3'], '.3f')}] | {stages} |"
        )
    sweep = doc["settings"]["sweep"]
    lines += [
        "",
        f"## Fig. 12: goals on `{sweep['scenario']}` "
        "(median cost / optimum, median time s, success)",
        "",
        "| goals | " + " | ".join(names) + " |",
        "|---|" + "---|" * len(names),
    ]
    for m in sweep["goals"]:
        cells = []
        for name in names:
            rs = group(recs, sweep["scenario"], m, name)
            cr = _stats([r["cost_ratio"] for r in rs if r["success"]])["median"]
            t = _stats([r["time_s"] for r in rs])["median"]
            ok = sum(r["success"] for r in rs)
            cells.append(f"{_fmt(cr, '.3f')} / {_fmt(t, '.2f')} s / {ok}/{len(rs)}")
        lines.append(f"| {m} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def _plots(
    folder: Path, doc: dict[str, Any], records: list[dict[str, Any]], optima: dict[str, Any]
) -> None:
    from sandreg.plotting import (
        save_bench_boxes,
        save_bench_paths,
        save_bench_sweep,
    )

    names = _names(doc)
    labels = {a.name: a.label for a in algorithms()}
    scen = doc["settings"]["scenarios"]
    recs = doc["records"]
    goals_of = {s: next(r["goals"] for r in recs if r["scenario"] == s) for s in scen}
    for key, fname, ylabel in (
        ("cost", "fig10_cost.png", "tour cost (px)"),
        ("time_s", "fig11_time.png", "time (s)"),
    ):
        data = {
            s: {
                labels[n]: [r[key] for r in group(recs, s, goals_of[s], n) if r[key] is not None]
                for n in names
            }
            for s in scen
        }
        fails = {
            s: {
                labels[n]: sum(not r["success"] for r in group(recs, s, goals_of[s], n))
                for n in names
            }
            for s in scen
        }
        ref = {s: optima[f"{s}/{goals_of[s]}"]["cost"] for s in scen} if key == "cost" else None
        save_bench_boxes(folder / fname, data, fails, ylabel=ylabel, reference=ref)
    sweep = doc["settings"]["sweep"]
    series = {}
    for n in names:
        pts = []
        for m in sweep["goals"]:
            rs = group(recs, sweep["scenario"], m, n)
            pts.append(
                {
                    "goals": m,
                    "cost": _stats([r["cost_ratio"] for r in rs if r["success"]]),
                    "time": _stats([r["time_s"] for r in rs]),
                    "failures": sum(not r["success"] for r in rs),
                    "runs": len(rs),
                }
            )
        series[labels[n]] = pts
    save_bench_sweep(folder / "fig12_sweep.png", series)
    paths: dict[str, Any] = {}
    for s in scen:
        sc = load_scenario(s)
        row: dict[str, Any] = {"optimum (oracle)": np.asarray(optima[f"{s}/{goals_of[s]}"]["path"])}
        for n in names:
            r0 = next(
                (
                    r
                    for r in records
                    if r["scenario"] == s and r["algorithm"] == n and r["seed"] == 0
                ),
                None,
            )
            row[labels[n]] = np.asarray(r0["_path"]) if r0 and r0["_path"] else None
        paths[s] = (sc.map, sc.goals, row)
    save_bench_paths(folder / "fig9_paths.png", paths)


def validate(doc: dict[str, Any]) -> list[str]:
    """Problems with a ``records.json`` document (empty when it matches the schema)."""
    problems = []
    if doc.get("schema") != SCHEMA:
        problems.append(f"schema is {doc.get('schema')!r}, expected {SCHEMA!r}")
    for key in ("sandreg", "settings", "machine", "network_load_s", "optima", "wall_s", "records"):
        if key not in doc:
            problems.append(f"missing key {key!r}")
    fields = {
        "algorithm": str,
        "scenario": str,
        "goals": int,
        "seed": int,
        "success": bool,
        "time_s": float,
        "timings": dict,
        "order": list,
        "options": dict,
    }
    for k, r in enumerate(doc.get("records", [])):
        for f, t in fields.items():
            if not isinstance(r.get(f), t):
                problems.append(f"record {k}: {f} is not {t.__name__}")
        if r.get("success"):
            if not (isinstance(r.get("cost"), float) and r["cost"] >= r["optimum"] - 1e-6):
                problems.append(f"record {k}: cost {r.get('cost')} below the optimum")
            order = r.get("order", [])
            if (
                order[:1] != [0]
                or order[-1:] != [0]
                or sorted(order[:-1]) != list(range(r["goals"]))
            ):
                problems.append(f"record {k}: order {order} is not a closed tour from 0")
        elif r.get("cost") is not None:
            problems.append(f"record {k}: a failed run has a cost")
    return problems


__all__ = ["canonical_order", "run_paper", "summary_markdown", "validate"]
