"""``sandreg bench sreg``: the S&Reg planner end to end, against the exact optimum.

For each scenario and seed: the refined planner (the default, lengths from the regions),
the same with the regression head's lengths (``refined-regression``), and the paper's raw
variant (regression lengths, raw RRT legs) plan in this process with one loaded network
(stage timings, cost / oracle optimum, raw cost, fallback legs, and every path checked by
the exact checker); and the whole
``sandreg plan --scenario NAME --seed S`` command runs as a fresh process, timed from outside
(wall and CPU seconds, peak memory), which is what a user waits for.  ``many-goals`` is a
256 px generated map with 50 goals (1,225 pairs), run as a process for its peak memory.
Medians over seeds; nothing else runs meanwhile unless the caller says so.
"""

from __future__ import annotations

import json
import platform
import resource
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from sandreg._cpu import usable_cpus
from sandreg.scenarios import load_scenario

STAGES = ("render", "inference", "regions", "lengths", "tour", "paths", "refine", "total")


def many_goals_case(m: int = 50, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """A 256 px map of the ``gaps_and_blocks`` family and ``m`` free, distinct goals."""
    from sandreg.maps.families import generate_map

    rng = np.random.default_rng(seed)
    occ = generate_map("gaps_and_blocks", rng, 256)
    rows, cols = np.nonzero(~occ)
    pick = rng.choice(len(rows), m, replace=False)
    goals = np.stack([cols[pick] + 0.5, rows[pick] + 0.5], axis=1)
    return occ, goals


def _process(args: list[str], cwd: str) -> dict[str, float]:
    """Run ``sandreg ARGS`` as a fresh process: wall, CPU (user + system), peak RSS (MiB)."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    r = subprocess.run(
        [sys.executable, "-m", "sandreg", *args], capture_output=True, text=True, cwd=cwd
    )
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if r.returncode not in (0, 1):
        raise RuntimeError(f"sandreg {' '.join(args)} exited {r.returncode}: {r.stderr[-500:]}")
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return {"wall_s": wall, "cpu_s": cpu, "peak_rss_mib": after.ru_maxrss / 1024.0}


def bench_sreg(
    scenarios: list[str],
    *,
    seeds: int = 20,
    processes: bool = True,
    many_goals: int = 50,
    field: bool = False,
    field_weights: str | None = None,
    many_goals_runs: int = 3,
    progress: Callable[[str], None] | None = None,
) -> dict[str, Any]:
    """``field``: also the ``sreg-field`` planner (variant ``field``, with
    ``field_weights``, default the shipped field network), side by side.  The
    ``many_goals`` case runs ``many_goals_runs`` whole processes of each planner,
    interleaved; its figures are their medians (peak memory: the largest)."""
    from sandreg.planners import plan_tour
    from sandreg.planners.sreg import SRegFieldPlanner, SRegPlanner

    planner = SRegPlanner()
    load_s = planner.load()
    assert planner.predictor is not None
    network = planner.predictor
    variants: list[tuple[str, SRegPlanner]] = [
        ("refined", planner),
        ("refined-regression", SRegPlanner(predictor=network, lengths="regression")),
        ("raw", SRegPlanner(predictor=network, lengths="regression", refine=False)),
    ]
    field_args: list[str] = []
    if field:
        fp = SRegFieldPlanner(field_weights)
        fp.load()
        variants.append(("field", fp))
        field_args = ["--planner", "sreg-field"]
        if field_weights is not None:
            field_args += ["--weights", str(Path(field_weights).resolve())]
    runs: list[dict[str, Any]] = []
    with tempfile.TemporaryDirectory() as tmp:
        for name in scenarios:
            sc = load_scenario(name)
            optimum = plan_tour(sc.map, sc.goals, "oracle", tour_method="lkh").cost
            for seed in range(seeds):
                for variant, p in variants:
                    r = p.plan(sc.map, sc.goals, rng=np.random.default_rng(seed))
                    ok = bool(r.success and sc.map.path_free(r.path))
                    raw = sum(x.raw_cost for x in r.leg_records)
                    run = {
                        "scenario": name,
                        "variant": variant,
                        "seed": seed,
                        "goals": len(sc.goals),
                        "success": ok,
                        "cost_ratio": r.cost / optimum if ok else None,
                        "raw_cost_ratio": raw / optimum if ok else None,
                        "legs": len(r.leg_records),
                        "fallback_legs": len(r.fallback_legs),
                        "fallbacks": [f"{x.start}-{x.end}:{x.fallback}" for x in r.fallback_legs],
                        "samples": r.samples,
                        "timings": {k: r.timings.get(k, 0.0) for k in STAGES},
                    }
                    if processes and variant in ("refined", "field"):
                        out = str(Path(tmp) / "o.json")
                        args = ["plan", "--scenario", name, "--seed", str(seed), "--json", out]
                        run["process"] = _process(
                            args + (field_args if variant == "field" else []), tmp
                        )
                    runs.append(run)
                if progress:
                    progress(f"{name} seed {seed}")
        extra: dict[str, Any] = {}
        if processes and many_goals:
            from PIL import Image

            occ, goals = many_goals_case(many_goals)
            Image.fromarray(np.where(occ, 0, 255).astype(np.uint8)).save(Path(tmp) / "m.png")
            spec = ";".join(f"{x},{y}" for x, y in goals)
            out = str(Path(tmp) / "many.json")
            cases: list[tuple[str, list[str]]] = [("many_goals", [])] + (
                [("many_goals_field", field_args)] if field else []
            )
            done: dict[str, list[dict[str, Any]]] = {key: [] for key, _ in cases}
            for _ in range(many_goals_runs):  # interleaved: load drifts hit both alike
                for key, more in cases:
                    args = ["plan", "--map", "m.png", "--goals", spec, "--json", out, *more]
                    proc = _process(args, tmp)
                    doc = json.loads(Path(out).read_text())
                    done[key].append(
                        {
                            "success": doc["success"],
                            "timings": doc["timings"],
                            "fallback_legs": sum(1 for x in doc["leg_records"] if x["fallback"]),
                            **proc,
                        }
                    )
                if progress:
                    progress(f"{many_goals} goals, run {len(done['many_goals'])}")
            for key, runs_ in done.items():
                extra[key] = {
                    "goals": many_goals,
                    "pairs": many_goals * (many_goals - 1) // 2,
                    "runs": len(runs_),
                    "success": all(r["success"] for r in runs_),
                    "timings": {
                        k: _median([r["timings"].get(k) for r in runs_])
                        for k in runs_[0]["timings"]
                    },
                    "fallback_legs": max(r["fallback_legs"] for r in runs_),
                    **{k: _median([r[k] for r in runs_]) for k in ("wall_s", "cpu_s")},
                    "peak_rss_mib": max(r["peak_rss_mib"] for r in runs_),
                    "each": runs_,
                }
    return {
        "benchmark": "sreg",
        "settings": {
            "scenarios": scenarios,
            "seeds": seeds,
            "processes": processes,
            "many_goals_runs": many_goals_runs,
        },
        "machine": {
            "python": platform.python_version(),
            "processor": platform.processor() or platform.machine(),
            "cpus": usable_cpus(),
            "predictor": getattr(planner.predictor, "name", "?"),
        },
        "load_s": load_s,
        "rows": summarise(runs),
        **extra,
        "runs": runs,
    }


def _median(values: list[float]) -> float | None:
    v = [x for x in values if x is not None]
    return float(np.median(v)) if v else None


def _iqr(values: list[float]) -> list[float] | None:
    v = [x for x in values if x is not None]
    return [float(np.percentile(v, 25)), float(np.percentile(v, 75))] if v else None


def summarise(runs: list[dict[str, Any]]) -> list[dict[str, Any]]:
    rows = []
    keys = sorted(
        {(r["scenario"], r["variant"]) for r in runs},
        key=lambda k: (k[0], ("refined", "refined-regression", "raw", "field").index(k[1])),
    )
    for scenario, variant in keys:
        rs = [r for r in runs if r["scenario"] == scenario and r["variant"] == variant]
        procs = [r["process"] for r in rs if "process" in r]
        legs = sum(r["legs"] for r in rs)
        rows.append(
            {
                "scenario": scenario,
                "variant": variant,
                "runs": len(rs),
                "success": sum(r["success"] for r in rs),
                "cost_ratio": _median([r["cost_ratio"] for r in rs]),
                "cost_ratio_iqr": _iqr([r["cost_ratio"] for r in rs]),
                "raw_cost_ratio": _median([r["raw_cost_ratio"] for r in rs]),
                "fallback_leg_rate": sum(r["fallback_legs"] for r in rs) / legs if legs else 0.0,
                "runs_with_fallback": sum(r["fallback_legs"] > 0 for r in rs),
                "timings": {k: _median([r["timings"][k] for r in rs]) for k in STAGES},
                "process_wall_s": _median([p["wall_s"] for p in procs]),
                "process_cpu_s": _median([p["cpu_s"] for p in procs]),
            }
        )
    return rows


def format_table(doc: dict[str, Any]) -> str:
    head = (
        f"{'scenario':11s} {'variant':18s} {'ok':>5s} {'cost/opt':>8s} {'raw/opt':>8s} "
        f"{'fallback':>8s} " + " ".join(f"{s[:6]:>6s}" for s in STAGES) + f" {'process':>8s}"
    )
    lines = [head, "-" * len(head)]

    def ms(v: float | None) -> str:
        return f"{v * 1e3:6.0f}" if v is not None else f"{'-':>6s}"

    for r in doc["rows"]:
        cost = f"{r['cost_ratio']:8.3f}" if r["cost_ratio"] is not None else f"{'-':>8s}"
        raw = f"{r['raw_cost_ratio']:8.3f}" if r["raw_cost_ratio"] is not None else f"{'-':>8s}"
        wall = r["process_wall_s"]
        lines.append(
            f"{r['scenario']:11s} {r['variant']:18s} {r['success']:2d}/{r['runs']:<2d} "
            f"{cost} {raw} "
            f"{r['fallback_leg_rate']:8.1%} "
            + " ".join(ms(r["timings"][s]) for s in STAGES)
            + (f" {wall:7.2f}s" if wall is not None else f" {'-':>8s}")
        )
    lines.append("(stage timings in ms, medians over seeds; process = whole `sandreg plan` wall)")
    for key, who in (("many_goals", "sreg"), ("many_goals_field", "sreg-field")):
        mg = doc.get(key)
        if mg:
            lines.append(
                f"{who}: {mg['goals']} goals ({mg['pairs']} pairs) on a 256 px map: success "
                f"{mg['success']}, process {mg['wall_s']:.2f} s wall, peak RSS "
                f"{mg['peak_rss_mib']:.0f} MiB, inference {mg['timings']['inference']:.2f} s"
                f" (medians of {mg.get('runs', 1)} processes)"
            )
    rows = {(r["scenario"], r["variant"]): r for r in doc["rows"]}
    for (scenario, variant), r in rows.items():
        base = rows.get((scenario, "refined"))
        if variant == "field" and base and r["timings"]["inference"]:
            lines.append(f"{scenario}: sreg-field's {_speedup(base['timings'], r['timings'])}")
    mg, mf = doc.get("many_goals"), doc.get("many_goals_field")
    if mg and mf and mf["timings"]["inference"]:
        lines.append(f"{mg['goals']} goals: sreg-field's {_speedup(mg['timings'], mf['timings'])}")
    return "\n".join(lines)


def _speedup(base: dict[str, float], field: dict[str, float]) -> str:
    """sreg's inference over sreg-field's, alone and with the stages each needs to have
    its regions (render, inference and sreg-field's bands, ``regions``)."""

    def upto(t: dict[str, float]) -> float:
        return sum(t.get(k) or 0.0 for k in ("render", "inference", "regions"))

    alone = base["inference"] / field["inference"]
    return (
        f"inference is {alone:.1f}x faster than sreg's; with the bands "
        f"({(field.get('regions') or 0.0) * 1e3:.0f} ms) {upto(base) / upto(field):.1f}x"
    )
