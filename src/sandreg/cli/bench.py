"""``sandreg bench``: benchmarks that print a table and write JSON."""

from __future__ import annotations

import argparse
import sys

from sandreg import _json as strict_json
from sandreg.cli.types import bounded, int_range, name_list, workers_int
from sandreg.errors import OptionError

HELP = "benchmarks (medians, side-by-side ratios) as tables and JSON"
COUNT = int_range(1, 10_000)


def _scenario_names() -> list[str]:
    from sandreg.scenarios import list_scenarios

    return list_scenarios()


SCENARIOS = name_list("scenario", _scenario_names)


def add_arguments(p: argparse.ArgumentParser) -> None:
    sub = p.add_subparsers(dest="bench_command", metavar="BENCH", required=True)
    pl = sub.add_parser("planners", help="single-query planners (and OMPL's RRT* if installed)")
    pl.add_argument("--scenarios", type=SCENARIOS, default="simple,complex")
    pl.add_argument("--queries", type=COUNT, default=5, help="goal pairs per scenario")
    pl.add_argument("--seeds", type=COUNT, default=5)
    pl.add_argument(
        "--budget",
        type=bounded(int, "an integer from 1 to 5,000,000", low=1, high=5_000_000),
        default=2000,
        help="samples per run",
    )
    pl.add_argument(
        "--step-size",
        type=bounded(
            float, "a number > 0 and at most 4096 (px)", low=0, high=4096, strict_low=True
        ),
        default=8.0,
    )
    pl.add_argument("--no-ompl", action="store_true", help="skip OMPL even if installed")
    pl.add_argument("--json", default="bench-planners.json", metavar="OUT")
    pl.set_defaults(_action=_planners)
    sr = sub.add_parser("sreg", help="the S&Reg planner end to end: costs, stages, processes")
    sr.add_argument("--scenarios", type=SCENARIOS, default="simple,complex,complex-24")
    sr.add_argument("--seeds", type=COUNT, default=20)
    sr.add_argument("--no-processes", action="store_true", help="skip the whole-process timings")
    sr.add_argument(
        "--many-goals",
        type=bounded(int, "0 or an integer from 2 to 200", low=0, high=200),
        default=50,
        help="goals of the memory case (0: skip)",
    )
    sr.add_argument(
        "--many-goals-runs",
        type=COUNT,
        default=3,
        help="whole processes of each planner for that case, interleaved (medians; 3)",
    )
    sr.add_argument(
        "--field",
        action="store_true",
        help="also the sreg-field planner (a distance field per goal), side by side",
    )
    sr.add_argument(
        "--field-weights", default=None, metavar="FILE.onnx", help="its network (with --field)"
    )
    sr.add_argument("--json", default="bench-sreg.json", metavar="OUT")
    sr.set_defaults(_action=_sreg)
    pp = sub.add_parser(
        "paper", help="the paper's experiments: Table I, Figs. 9-12, with the optimum"
    )
    pp.add_argument("--runs", type=COUNT, default=20, help="runs per algorithm (20)")
    pp.add_argument("--out", default="bench-paper", metavar="DIR", help="output folder")
    pp.add_argument("--quick", action="store_true", help="2 runs, sweep of 4 and 8 goals")
    pp.add_argument(
        "--field-weights",
        default=None,
        metavar="FILE.onnx",
        help="the distance-field network sreg-field runs (default: the shipped one; "
        "without either, sreg-field is left out)",
    )
    pp.add_argument(
        "--workers", type=workers_int, default=None, help="processes (default: the CPUs)"
    )
    pp.set_defaults(_action=_paper)
    from sandreg.bench.oracle import MAPS  # the map makers are plain NumPy

    orc = sub.add_parser("oracle", help="the exact oracle on large cluttered maps, with peers")
    orc.add_argument(
        "--maps",
        type=name_list("map", lambda: list(MAPS)),
        default=",".join(MAPS),
        help=f"comma-separated, from: {', '.join(MAPS)}",
    )
    orc.add_argument(
        "--goals", type=bounded(int, "an integer from 2 to 50", low=2, high=50), default=12
    )
    orc.add_argument("--repeats", type=int_range(1, 100), default=3)
    orc.add_argument("--no-peers", action="store_true", help="the oracle only")
    orc.add_argument("--json", default="bench-oracle.json", metavar="OUT")
    orc.set_defaults(_action=_oracle)
    inf = sub.add_parser("inference", help="the network's ms per goal pair, idle and under load")
    inf.add_argument(
        "--weights",
        default=None,
        metavar="A.onnx[,B.onnx]",
        help="ONNX files to compare (default: each runtime's shipped one)",
    )
    inf.add_argument(
        "--runtime",
        choices=("openvino", "onnx", "both"),
        default="both",
        help="what runs the network: openvino (bf16 on the float file), onnx (ONNX Runtime "
        "on the int8 file) or both, side by side (default)",
    )
    inf.add_argument("--scenario", type=SCENARIOS, default="complex", help="its goals' pairs")
    inf.add_argument(
        "--threads",
        type=_int_list,
        default=None,
        help="e.g. auto,1,2 (default auto: the usable cores for ONNX Runtime; for OpenVINO "
        "those and one, the faster chosen batch by batch)",
    )
    inf.add_argument(
        "--spin",
        choices=("no", "yes", "both"),
        default="no",
        help="ONNX Runtime's idle threads spin",
    )
    inf.add_argument("--batch-size", type=int_range(1, 1024), default=8)
    inf.add_argument("--repeats", type=int_range(1, 1000), default=5)
    inf.add_argument("--no-busy", action="store_true", help="skip the one-core-busy run")
    inf.add_argument("--json", default="bench-inference.json", metavar="OUT")
    inf.set_defaults(_action=_inference)


def _int_list(text: str) -> list[int | None]:
    """``auto`` or thread counts from 1 to 256, comma-separated (``auto`` is None)."""
    try:
        values = [None if v.strip() == "auto" else int(v) for v in text.split(",")]
    except ValueError:
        values = []
    if not values or not all(v is None or 1 <= v <= 256 for v in values):
        raise argparse.ArgumentTypeError(f"expected auto or integers from 1 to 256, got {text!r}")
    return values


def _inference(args: argparse.Namespace) -> int:
    from pathlib import Path

    from sandreg._atomic import check_writable
    from sandreg.bench.inference import bench_inference, format_table

    check_writable(args.json)
    weights: list[str | None] = [None]
    if args.weights is not None:
        given = [w.strip() for w in args.weights.split(",") if w.strip()]
        if not given:
            raise OptionError("--weights: give at least one .onnx file")
        for w in given:
            if not Path(w).is_file():
                raise OptionError(f"--weights: file not found: {w}")
            if not w.endswith(".onnx"):
                raise OptionError(f"--weights: {w} is not an .onnx file")
        weights = list(given)
    spin = {"no": [False], "yes": [True], "both": [False, True]}[args.spin]
    from sandreg.models.runtime import onnxruntime_available, openvino_available

    have = {"openvino": openvino_available(), "onnx": onnxruntime_available()}
    runtimes = [r for r in ("openvino", "onnx") if args.runtime in (r, "both") and have[r]]
    if args.runtime != "both" and not have[args.runtime]:
        package = "onnxruntime" if args.runtime == "onnx" else "openvino"
        raise OptionError(f"--runtime {args.runtime}: needs {package} (pip install {package})")
    if not runtimes:
        raise OptionError("--runtime both: neither openvino nor onnxruntime is installed")
    doc = bench_inference(
        weights,
        runtimes=runtimes,
        scenario=args.scenario.split(",")[0],
        threads=args.threads or [None],
        spin=spin,
        batch_size=args.batch_size,
        repeats=args.repeats,
        busy=not args.no_busy,
        progress=lambda s: print(f"  {s}", file=sys.stderr),
    )
    return _emit(format_table(doc), doc, args.json)


def _oracle(args: argparse.Namespace) -> int:
    from sandreg._atomic import check_writable
    from sandreg.bench.oracle import bench_oracle, format_table

    check_writable(args.json)
    names = args.maps.split(",")
    log = lambda line: print(line, file=sys.stderr)  # noqa: E731
    doc = bench_oracle(
        names, goals=args.goals, repeats=args.repeats, peers=not args.no_peers, log=log
    )
    return _emit(format_table(doc), doc, args.json)


def _sreg(args: argparse.Namespace) -> int:
    from sandreg._atomic import check_writable
    from sandreg.bench.sreg import bench_sreg, format_table
    from sandreg.scenarios import load_scenario

    check_writable(args.json)
    names = [s.strip() for s in args.scenarios.split(",") if s.strip()]
    if not names:
        raise OptionError("--scenarios: give at least one scenario")
    if args.many_goals == 1:
        raise OptionError("--many-goals: 0 (skip) or at least 2")
    for name in names:
        load_scenario(name)  # an unknown name: one line, exit 2, before any work
    if args.field_weights is not None:
        if not args.field:
            raise OptionError("--field-weights: give --field too")
        from sandreg.models.runtime import load_predictor

        load_predictor("field", weights=args.field_weights)  # not a field network: one line
    doc = bench_sreg(
        names,
        seeds=args.seeds,
        processes=not args.no_processes,
        many_goals=args.many_goals,
        many_goals_runs=args.many_goals_runs,
        field=args.field,
        field_weights=args.field_weights,
        progress=lambda s: print(f"  {s}", file=sys.stderr),
    )
    return _emit(format_table(doc), doc, args.json)


def _emit(table: str, doc: dict[str, object], path: str) -> int:
    """Print a benchmark's table and write its document as strict JSON."""
    from sandreg._atomic import atomic_open

    print(table)
    with atomic_open(path) as fh:
        strict_json.dump(doc, fh)
    print(f"wrote {path}")
    return 0


def run(args: argparse.Namespace) -> int:
    return int(args._action(args))


def _planners(args: argparse.Namespace) -> int:
    from sandreg._atomic import check_writable
    from sandreg.bench.planners import bench_planners, format_table

    check_writable(args.json)
    doc = bench_planners(
        [s.strip() for s in args.scenarios.split(",") if s.strip()],
        n_queries=args.queries,
        seeds=args.seeds,
        budget=args.budget,
        step_size=args.step_size,
        with_ompl=not args.no_ompl,
        progress=lambda s: print(f"  {s}", file=sys.stderr),
    )
    return _emit(format_table(doc), doc, args.json)


def _paper(args: argparse.Namespace) -> int:
    from pathlib import Path

    from sandreg._atomic import check_writable_folder
    from sandreg.bench.paper import run_paper, summary_markdown
    from sandreg.errors import OutputError

    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise OutputError(f"--out {out} exists and is not a folder")
    if not out.resolve().parent.is_dir():
        raise OutputError(f"--out {out}: folder {out.resolve().parent} does not exist")
    check_writable_folder(out, "--out")
    if args.field_weights is not None:
        from sandreg.models.runtime import load_predictor

        load_predictor("field", weights=args.field_weights)  # not a field network: one line
    doc = run_paper(
        out,
        runs=args.runs,
        quick=args.quick,
        workers=args.workers,
        field_weights=args.field_weights,
    )
    print(summary_markdown(doc))
    print(f"wrote {out}/ (records.json, records.csv, summary.md, fig9-fig12 PNGs)")
    return 0
