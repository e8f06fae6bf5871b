"""``sandreg bench``: each benchmark in the test process with the smallest settings (its table,
its JSON or folder, checked against the schema), and the long ones as whole processes
(``-m slow``)."""

from __future__ import annotations

import dataclasses
import json
import time
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from clirun import sandreg, sandreg_process


def _first_goals(monkeypatch: pytest.MonkeyPatch, module: object, n: int) -> None:
    """``module``'s scenarios with their first ``n`` goals only (the smallest bench)."""
    real = module.load_scenario  # type: ignore[attr-defined]

    def load_scenario(name: str):
        sc = real(name)
        return dataclasses.replace(sc, goals=sc.goals[:n])

    monkeypatch.setattr(module, "load_scenario", load_scenario)


@pytest.fixture(scope="module")
def networks_loaded_once():
    """Each network loaded once for this module's in-process benches (each bench, and the
    check of ``--field-weights``, loads its own: seconds each): ``load_predictor`` on the
    CPU gives the one already loaded for the same kind, weights, runtime, batch size and
    options; the thread count asked for is not applied.  Other devices load as always."""
    from sandreg.models import runtime

    real_load = runtime.load_predictor
    loaded: dict[tuple[object, ...], object] = {}

    def load_predictor(kind="sreg", runtime="auto", weights=None, *, device="cpu", **kw):
        if device != "cpu":
            return real_load(kind, runtime, weights, device=device, **kw)
        kw.pop("threads", None)
        where = None if weights is None else str(Path(weights).resolve())
        key = (kind, runtime, where, *sorted(kw.items()))
        if key not in loaded:
            loaded[key] = real_load(kind, runtime, weights, device=device, **kw)
        return loaded[key]

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(runtime, "load_predictor", load_predictor)
        yield loaded


@pytest.fixture(scope="module")
def field_onnx() -> str:
    """A distance-field network for ``--field-weights``: the shipped one (a file; exporting
    the untrained ``tiny_field_onnx`` costs seconds, the slow tests use that)."""
    from sandreg.models.kinds import get_kind
    from sandreg.models.runtime import shipped_path

    path = shipped_path(get_kind("field"), "openvino")
    if not path.is_file():
        pytest.skip("no shipped field network")
    return str(path)


# --- bench planners ------------------------------------------------------------------------
def test_bench_planners_table_and_json(tmp_path) -> None:
    out = tmp_path / "b.json"
    r = sandreg(
        *("bench", "planners", "--scenarios", "simple", "--queries", "1", "--seeds", "2"),
        *("--json", str(out)),
    )
    assert r.returncode == 0, r.stderr[-2000:]
    assert "samples/s" in r.stdout
    doc = json.loads(out.read_text())
    rows = {row["planner"]: row for row in doc["rows"]}
    assert {"rrt", "rrt-star"} <= set(rows)
    assert rows["rrt-star"]["samples_per_s"] > 0 and rows["rrt-star"]["runs"] == 2
    assert rows["rrt-star"]["cost_ratio"] >= 1 - 1e-9
    assert len(doc["runs"]) >= 4
    try:
        import ompl  # noqa: F401
    except ImportError:
        pytest.skip("ompl not installed: no side-by-side rows")
    assert "ompl-rrt-star" in rows and "simple" in doc["rrt_star_speedup_over_ompl"]


# --- bench paper ---------------------------------------------------------------------------
def test_canonical_order() -> None:
    from sandreg.bench.paper import canonical_order

    assert canonical_order([2, 0, 3, 1, 2]) == [0, 2, 1, 3, 0]  # 0-3-1-2 read backwards
    assert canonical_order([0, 3, 2, 1, 0]) == [0, 1, 2, 3, 0]
    assert canonical_order([0, 1, 0]) == [0, 1, 0]
    assert canonical_order([]) == []


PAPER_FILES = [
    "fig10_cost.png",
    "fig11_time.png",
    "fig12_sweep.png",
    "fig9_paths.png",
    "records.csv",
    "records.json",
    "summary.md",
]


@pytest.mark.slow
def test_bench_paper_quick_writes_every_output_to_its_schema(tmp_path, tiny_field_onnx) -> None:
    from sandreg.bench.paper import SCHEMA, tasks, validate

    out = tmp_path / "bp"
    r = sandreg_process(
        "bench", "paper", "--quick", "--out", str(out), "--field-weights", str(tiny_field_onnx)
    )
    assert r.returncode == 0, r.stderr[-2000:]
    names = sorted(p.name for p in out.iterdir())
    assert names == sorted(PAPER_FILES)
    doc = json.loads((out / "records.json").read_text())
    assert doc["schema"] == SCHEMA and validate(doc) == []
    assert len(doc["records"]) == len(tasks(2, quick=True, names=doc["settings"]["algorithms"]))
    ok = [x for x in doc["records"] if x["scenario"] == "simple" and x["algorithm"] == "sreg"]
    assert ok and all(x["success"] and x["cost_ratio"] < 1.05 for x in ok)
    # sreg-field ran its row with the given field network (untrained here: no cost bound)
    assert "sreg-field" in doc["settings"]["algorithms"]
    field = [x for x in doc["records"] if x["algorithm"] == "sreg-field"]
    per_algorithm = len(doc["records"]) // len(doc["settings"]["algorithms"])
    assert len(field) == per_algorithm and all(x["success"] for x in field)
    assert all(t > 0 for t in doc["network_load_s"])
    csv_rows = (out / "records.csv").read_text().splitlines()
    assert len(csv_rows) == len(doc["records"]) + 1
    summary = (out / "summary.md").read_text()
    assert "Table I" in summary and "*" in summary and "Fig. 12" in summary
    for png in names:
        if png.endswith(".png"):
            assert (out / png).stat().st_size > 10_000
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]  # no temp folders


def test_bench_paper_in_process_writes_its_folder_to_the_schema(
    tmp_path, monkeypatch, networks_loaded_once, field_onnx
) -> None:
    """The smallest ``bench paper``: one run of every algorithm on ``simple`` (its first 3
    goals) and a sweep of 2 goals, one worker (a thread here); the figures are drawn by the
    slow test above, here only asked for.  Every record to the schema, the networks routed
    to their algorithms, the folder written whole."""
    import concurrent.futures

    from sandreg.bench import paper

    monkeypatch.setattr(paper, "SCENARIOS", ("simple",))
    monkeypatch.setattr(paper, "SWEEP_GOALS", (2,))
    _first_goals(monkeypatch, paper, 3)
    monkeypatch.setattr(paper, "_WORKER", {})
    monkeypatch.setattr(
        concurrent.futures, "ProcessPoolExecutor", concurrent.futures.ThreadPoolExecutor
    )
    drawn: list[tuple[Path, list[str]]] = []

    def plots(folder: Path, doc, records, optima) -> None:
        drawn.append((folder, sorted({r["algorithm"] for r in records})))
        for name in PAPER_FILES:
            if name.endswith(".png"):
                (folder / name).write_bytes(b"\x89PNG")

    monkeypatch.setattr(paper, "_plots", plots)
    out = tmp_path / "bp"
    out.mkdir()
    (out / "old.txt").write_text("replaced whole")
    args = ["bench", "paper", "--runs", "1", "--workers", "1", "--out", str(out)]
    r = sandreg(*args, "--field-weights", field_onnx)
    assert r.returncode == 0, r.stderr[-2000:]
    assert sorted(p.name for p in out.iterdir()) == sorted(PAPER_FILES)
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]  # no temp folders
    doc = json.loads((out / "records.json").read_text())
    assert doc["schema"] == paper.SCHEMA and paper.validate(doc) == []
    names = [a.name for a in paper.algorithms()]
    assert doc["settings"]["algorithms"] == names and "sreg-field" in names
    assert doc["settings"]["runs"] == 1 and doc["settings"]["workers"] == 1
    assert doc["settings"]["sweep"] == {"scenario": "paper-complex-24", "goals": [2]}
    assert len(doc["records"]) == len(paper.tasks(1, quick=False, names=names)) == 2 * len(names)
    assert {(x["scenario"], x["goals"]) for x in doc["records"]} == {
        ("simple", 3),
        ("paper-complex-24", 2),
    }
    assert set(doc["optima"]) == {"simple/3", "paper-complex-24/2"}
    for x in doc["records"]:
        if x["success"]:
            assert x["cost_ratio"] == pytest.approx(x["cost"] / x["optimum"])
            assert x["optimum"] == doc["optima"][f"{x['scenario']}/{x['goals']}"]["cost"]
    by = {x["algorithm"]: x for x in doc["records"] if x["scenario"] == "simple"}
    assert by["sreg"]["success"] and by["sreg"]["cost_ratio"] < 1.05
    # each network algorithm planned with its network: inference timed, none without one
    for name in ("sreg", "sreg-raw", "sreg-field"):
        assert by[name]["success"] and by[name]["timings"]["inference"] > 0, name
    assert "inference" not in by["rrt-star"]["timings"]
    # sreg's lengths in its regions, sreg-raw's from the regression head, sreg-field's bands
    assert by["sreg"]["timings"]["lengths"] > 0 and "lengths" not in by["sreg-raw"]["timings"]
    assert by["sreg-raw"]["options"]["lengths"] == "regression"
    assert by["sreg-field"]["timings"]["regions"] > 0 and "regions" not in by["sreg"]["timings"]
    assert len(doc["network_load_s"]) == 1
    csv_rows = (out / "records.csv").read_text().splitlines()
    assert len(csv_rows) == len(doc["records"]) + 1 and csv_rows[0].startswith("algorithm,")
    summary = (out / "summary.md").read_text()
    assert "Table I" in summary and "*" in summary and "Fig. 12" in summary
    assert summary in r.stdout
    # the figures were asked for in the temporary folder that became --out
    ((folder, algos),) = drawn
    assert folder.name.startswith(".bp.") and not folder.exists() and algos == sorted(names)


def test_bench_paper_refuses_a_file_as_out(tmp_path) -> None:
    f = tmp_path / "file"
    f.write_text("x")
    r = sandreg("bench", "paper", "--quick", "--out", str(f))
    assert r.returncode == 2 and "not a folder" in r.stderr and "Traceback" not in r.stderr
    assert f.read_text() == "x"


# --- bench oracle --------------------------------------------------------------------------
def _check_oracle_doc(r, out: Path) -> None:
    assert r.returncode == 0, r.stderr
    assert "| complex | 256x256 | 237 | graph |" in r.stdout
    doc = json.loads(out.read_text())
    assert doc["schema"] == "sandreg.bench-oracle/1"
    (row,) = doc["rows"]
    assert row["oracle"]["process_wall_s"] > 0 and row["oracle"]["tour_cost"] > 0
    for name in ("grid-8", "grid-16"):
        peer = row["peers"][name]
        assert peer["missing"] == 0
        assert peer["min_rel_error"] >= -1e-9  # a grid path is never shorter than exact
        assert 0.005 < peer["median_rel_error"] < 0.15


@pytest.mark.slow
def test_bench_oracle_table_json_and_no_peer_beats_the_exact_lengths(tmp_path) -> None:
    """On the bundled map: the table, the JSON, and grid peers never shorter than exact."""
    out = tmp_path / "o.json"
    args = ["bench", "oracle", "--maps", "complex", "--repeats", "1", "--json", str(out)]
    r = sandreg_process(*args)
    _check_oracle_doc(r, out)
    r = sandreg_process("bench", "oracle", "--maps", "nowhere")
    assert r.returncode == 2 and "unknown map 'nowhere'" in r.stderr


def test_bench_oracle_in_process_table_json_and_peers(tmp_path, monkeypatch) -> None:
    """The same in this process, the whole ``sandreg plan`` run here too (timed as the
    process would be): the command it is given, the table, the JSON, the peers."""
    from sandreg.bench import oracle

    planned: list[list[str]] = []

    def process(path: Path, goals: np.ndarray) -> dict[str, float]:
        spec = ";".join(f"{x},{y}" for x, y in goals)
        args = ["plan", "--map", str(path), "--goals", spec, "--planner", "oracle"]
        planned.append(args)
        t0, c0 = time.perf_counter(), time.process_time()
        done = sandreg(*args)
        assert done.returncode == 0, done.stderr
        return {"wall_s": time.perf_counter() - t0, "cpu_s": time.process_time() - c0}

    monkeypatch.setattr(oracle, "_process", process)
    out = tmp_path / "o.json"
    r = sandreg("bench", "oracle", "--maps", "complex", "--repeats", "1", "--json", str(out))
    _check_oracle_doc(r, out)
    ((*_, spec, _, planner),) = planned
    assert planner == "oracle" and len(spec.split(";")) == 12
    r = sandreg("bench", "oracle", "--maps", "nowhere")
    assert r.returncode == 2 and "unknown map 'nowhere'" in r.stderr


# --- bench inference -----------------------------------------------------------------------
@pytest.mark.slow
def test_bench_inference_times_every_setting_idle_and_busy(tmp_path) -> None:
    out = tmp_path / "i.json"
    r = sandreg_process(
        *("bench", "inference", "--scenario", "simple", "--threads", "1,2", "--spin", "both"),
        *("--repeats", "2", "--json", str(out)),
    )
    assert r.returncode == 0, r.stderr[-2000:]
    assert "busy / idle" in r.stdout and "sreg-compact.onnx" in r.stdout
    assert "sreg-compact-fp32.onnx" in r.stdout and "region lengths ms/pair" in r.stdout
    doc = json.loads(out.read_text())
    assert doc["pairs"] == 10 and doc["batch_size"] == 8
    # both runtimes, each on its shipped file; spinning is ONNX Runtime's setting only
    assert {(row["runtime"], row["threads"], row["spin"]) for row in doc["rows"]} == {
        ("onnx", 1, False),
        ("onnx", 1, True),
        ("onnx", 2, False),
        ("onnx", 2, True),
        ("openvino", 1, None),
        ("openvino", 2, None),
    }
    for row in doc["rows"]:
        name = "sreg-compact-fp32.onnx" if row["runtime"] == "openvino" else "sreg-compact.onnx"
        assert row["weights"].endswith(name)
    for row in doc["rows"]:
        for load in ("idle", "one core busy"):
            assert len(row[load]["ms_per_pair"]) == 2
            assert row[load]["median_ms_per_pair"] > 0
            assert row[load]["region_lengths_median_ms_per_pair"] > 0
        assert row["busy_over_idle"] == pytest.approx(
            row["one core busy"]["median_ms_per_pair"] / row["idle"]["median_ms_per_pair"]
        )


def test_bench_inference_settings_loads_and_table_with_stand_in_networks(
    tmp_path, monkeypatch
) -> None:
    """The bookkeeping of ``bench inference`` without a network: stand-ins for the two
    runtimes' predictors (taking a few ms a call) and for the busy process.  Every setting
    on its runtime's shipped file, spinning for ONNX Runtime only, both loads, the ratios,
    the table.  (The networks themselves: the slow test above and the next one.)"""
    from sandreg.bench import inference
    from sandreg.models import backends, pairs
    from sandreg.models.kinds import get_kind
    from sandreg.planners import lengths

    def shipped_onnx_path(runtime: str) -> Path:
        return backends.shipped_path(get_kind("sreg"), runtime)

    state = {"busy": 0, "calls_busy": 0}
    made: list[tuple[str, Path, int | None, bool]] = []

    class Busy:
        def __enter__(self):
            state["busy"] += 1
            return self

        def __exit__(self, *exc: object) -> None:
            state["busy"] += 10

    def stand_in(runtime: str):
        class Backend:
            precision = f"{runtime} stand-in"

            def __init__(self, path, kind, *, threads=None, spin=False, warm_batch=8):
                assert kind.name == "sreg" and warm_batch == 8
                made.append((runtime, Path(path), threads, spin))

        return Backend

    class Predictor:
        def __init__(self, backend, *, batch_size: int) -> None:
            assert batch_size == 8
            self.backend = backend

        def predict_pairs(self, occupancy, pairs):
            busy = state["busy"] == 1
            state["calls_busy"] += busy
            time.sleep(0.004 if busy else 0.002)
            return SimpleNamespace(timings={})

    class Lengths:
        def lengths(self, occupancy, pairs, prediction):
            return SimpleNamespace(seconds=0.0005)

    monkeypatch.setattr(backends, "OnnxBackend", stand_in("onnx"))
    monkeypatch.setattr(backends, "OpenVinoBackend", stand_in("openvino"))
    monkeypatch.setattr(pairs, "NetworkPairPredictor", Predictor)
    monkeypatch.setattr(lengths, "RegionLengths", Lengths)
    monkeypatch.setattr(inference, "_Busy", Busy)
    out = tmp_path / "i.json"
    r = sandreg(
        *("bench", "inference", "--scenario", "simple", "--threads", "1,2", "--spin", "both"),
        *("--repeats", "2", "--json", str(out)),
    )
    assert r.returncode == 0, r.stderr[-2000:]
    assert "busy / idle" in r.stdout and "sreg-compact.onnx" in r.stdout
    assert "sreg-compact-fp32.onnx" in r.stdout and "region lengths ms/pair" in r.stdout
    assert state["busy"] == 11 and state["calls_busy"] == 2 * 6  # one busy block, 2 repeats
    doc = json.loads(out.read_text())
    assert doc["pairs"] == 10 and doc["batch_size"] == 8 and doc["repeats"] == 2
    assert {(row["runtime"], row["threads"], row["spin"]) for row in doc["rows"]} == {
        ("onnx", 1, False),
        ("onnx", 1, True),
        ("onnx", 2, False),
        ("onnx", 2, True),
        ("openvino", 1, None),
        ("openvino", 2, None),
    }
    assert sorted(made) == sorted(
        [("openvino", shipped_onnx_path("openvino"), t, False) for t in (1, 2)]
        + [("onnx", shipped_onnx_path("onnx"), t, s) for t in (1, 2) for s in (False, True)]
    )
    for row in doc["rows"]:
        assert row["weights"] == str(shipped_onnx_path(row["runtime"]))
        assert row["precision"] == f"{row['runtime']} stand-in"
        for load in ("idle", "one core busy"):
            assert len(row[load]["ms_per_pair"]) == 2
            assert row[load]["median_ms_per_pair"] > 0
            assert row[load]["region_lengths_median_ms_per_pair"] == pytest.approx(0.05)
        assert row["busy_over_idle"] == pytest.approx(
            row["one core busy"]["median_ms_per_pair"] / row["idle"]["median_ms_per_pair"]
        )


def test_bench_inference_names_a_missing_runtime(monkeypatch, capsys, tmp_path) -> None:
    """Without OpenVINO: ``--runtime openvino`` is one line, exit 2; ``both`` runs the other."""
    from sandreg.cli.main import main
    from sandreg.models import runtime

    monkeypatch.setattr(runtime, "openvino_available", lambda: False)
    out = tmp_path / "i.json"
    assert main(["bench", "inference", "--runtime", "openvino", "--json", str(out)]) == 2
    err = capsys.readouterr().err
    assert "needs openvino" in err and len(err.strip().splitlines()) == 1 and not out.exists()
    args = ["bench", "inference", "--scenario", "simple", "--threads", "1", "--repeats", "1"]
    assert main([*args, "--no-busy", "--json", str(out)]) == 0
    rows = json.loads(out.read_text())["rows"]
    assert [r["runtime"] for r in rows] == ["onnx"]


# --- bench sreg ----------------------------------------------------------------------------
@pytest.mark.slow
def test_bench_sreg_runs_region_and_regression_lengths_side_by_side() -> None:
    from sandreg.bench.sreg import bench_sreg, format_table

    doc = bench_sreg(["simple"], seeds=1, processes=False)
    rows = {r["variant"]: r for r in doc["rows"]}
    assert list(rows) == ["refined", "refined-regression", "raw"]
    for r in rows.values():
        assert r["success"] == r["runs"] == 1 and r["cost_ratio"] >= 1.0 - 1e-9
    # only the default measures lengths in the regions
    assert rows["refined"]["timings"]["lengths"] > 0
    assert rows["refined-regression"]["timings"]["lengths"] == 0
    assert rows["raw"]["timings"]["lengths"] == 0
    assert "refined-regression" in format_table(doc) and "length" in format_table(doc)


@pytest.mark.slow
def test_bench_sreg_runs_sreg_field_beside_sreg(tiny_field_onnx) -> None:
    from sandreg.bench.sreg import bench_sreg, format_table

    doc = bench_sreg(
        ["simple"], seeds=1, processes=False, field=True, field_weights=str(tiny_field_onnx)
    )
    rows = {r["variant"]: r for r in doc["rows"]}
    assert list(rows) == ["refined", "refined-regression", "raw", "field"]
    f = rows["field"]
    assert f["success"] == f["runs"] == 1  # an untrained field: legs fall back, still a tour
    assert f["timings"]["inference"] > 0 and f["timings"]["regions"] > 0
    assert rows["refined"]["timings"]["regions"] == 0
    assert "sreg-field's inference is" in format_table(doc)


@pytest.mark.slow
def test_bench_sreg_many_goals_runs_whole_processes_and_takes_medians(tiny_field_onnx) -> None:
    """The many-goals case: each planner as whole ``sandreg plan`` processes, interleaved,
    its figures the medians of the runs, each run kept."""
    from sandreg.bench.sreg import bench_sreg, format_table

    doc = bench_sreg(
        ["simple"],
        seeds=1,
        many_goals=4,
        many_goals_runs=2,
        field=True,
        field_weights=str(tiny_field_onnx),
    )
    assert doc["settings"]["many_goals_runs"] == 2
    for key in ("many_goals", "many_goals_field"):
        mg = doc[key]
        assert mg["runs"] == len(mg["each"]) == 2 and mg["pairs"] == 6 and mg["success"]
        walls = sorted(r["wall_s"] for r in mg["each"])
        assert mg["wall_s"] == pytest.approx(sum(walls) / 2)  # (the median of two)
        infer = [r["timings"]["inference"] for r in mg["each"]]
        assert mg["timings"]["inference"] == pytest.approx(sum(infer) / 2) and min(infer) > 0
    assert doc["many_goals_field"]["timings"]["regions"] > 0
    table = format_table(doc)
    assert "(medians of 2 processes)" in table and "4 goals: sreg-field's inference is" in table


def test_bench_sreg_in_process_every_variant_processes_and_many_goals(
    tmp_path, monkeypatch, networks_loaded_once, field_onnx
) -> None:
    """``sandreg bench sreg --field --many-goals 4 --many-goals-runs 2`` in this process on
    ``simple`` (its first 3 goals).  The variants plan here: side by side, lengths in the
    regions only for the default, sreg-field with the given network.  The whole ``sandreg
    plan`` processes are stand-ins that check the command they are given, write the plan's
    JSON and give made-up figures: the per-seed process columns and the many-goals case
    (interleaved runs, medians, each run kept, the largest peak memory) are theirs."""
    from sandreg.bench import sreg
    from sandreg.bench.sreg import format_table, summarise

    _first_goals(monkeypatch, sreg, 3)
    calls: list[list[str]] = []

    def process(args: list[str], cwd: str) -> dict[str, float]:
        k = len(calls)
        calls.append(list(args))
        field = "--planner" in args
        if field:
            assert args[args.index("--planner") + 1] == "sreg-field"
            assert args[args.index("--weights") + 1] == str(Path(field_onnx).resolve())
        if "--map" in args:  # the many-goals case: a map file, 4 goals
            assert (Path(cwd) / args[args.index("--map") + 1]).is_file()
            assert len(args[args.index("--goals") + 1].split(";")) == 4
            out = Path(args[args.index("--json") + 1])
            timings = {"inference": 0.1 * (k + 1), "regions": 0.01 * field * (k + 1)}
            legs = [{"fallback": j < k % 3} for j in range(4)]
            doc = {"success": True, "timings": timings, "leg_records": legs}
            out.write_text(json.dumps(doc))
        else:
            assert args[:3] == ["plan", "--scenario", "simple"] and "--seed" in args
        return {"wall_s": 1.0 + k, "cpu_s": 2.0 * (k + 1), "peak_rss_mib": 100.0 + 10 * k}

    monkeypatch.setattr(sreg, "_process", process)
    out = tmp_path / "s.json"
    r = sandreg(
        *("bench", "sreg", "--scenarios", "simple", "--seeds", "1", "--field"),
        *("--field-weights", field_onnx, "--many-goals", "4", "--many-goals-runs", "2"),
        *("--json", str(out)),
    )
    assert r.returncode == 0, r.stderr[-2000:]
    doc = json.loads(out.read_text())
    table = format_table(doc)
    assert table in r.stdout
    # the variants, side by side
    rows = {row["variant"]: row for row in doc["rows"]}
    assert list(rows) == ["refined", "refined-regression", "raw", "field"]
    for row in rows.values():
        assert row["success"] == row["runs"] == 1 and row["cost_ratio"] >= 1.0 - 1e-9
    assert rows["refined"]["timings"]["lengths"] > 0  # only the default: lengths in regions
    assert rows["refined-regression"]["timings"]["lengths"] == 0
    assert rows["raw"]["timings"]["lengths"] == 0
    assert rows["field"]["timings"]["inference"] > 0 and rows["field"]["timings"]["regions"] > 0
    assert rows["refined"]["timings"]["regions"] == 0
    assert "refined-regression" in table and "length" in table
    assert "simple: sreg-field's inference is" in table
    # without sreg-field's runs, the three sreg variants only
    plain = summarise([x for x in doc["runs"] if x["variant"] != "field"])
    assert [x["variant"] for x in plain] == ["refined", "refined-regression", "raw"]
    # the processes: one per seed for sreg and sreg-field, then the many-goals case
    assert len(calls) == 2 + 2 * 2
    assert ["--planner" in c for c in calls[2:]] == [False, True, False, True]  # interleaved
    procs = {x["variant"]: x.get("process") for x in doc["runs"]}
    assert procs["refined"]["wall_s"] == 1.0 and procs["field"]["wall_s"] == 2.0
    assert procs["raw"] is None and procs["refined-regression"] is None
    assert rows["refined"]["process_wall_s"] == 1.0 and rows["field"]["process_cpu_s"] == 4.0
    assert doc["settings"]["many_goals_runs"] == 2
    for key, ks in (("many_goals", (2, 4)), ("many_goals_field", (3, 5))):
        mg = doc[key]
        assert mg["runs"] == len(mg["each"]) == 2 and mg["pairs"] == 6 and mg["success"]
        assert [x["wall_s"] for x in mg["each"]] == [1.0 + k for k in ks]
        assert mg["wall_s"] == pytest.approx(sum(1.0 + k for k in ks) / 2)  # the median of two
        assert mg["cpu_s"] == pytest.approx(sum(2.0 * (k + 1) for k in ks) / 2)
        assert mg["peak_rss_mib"] == 100.0 + 10 * ks[1]  # the largest
        assert mg["timings"]["inference"] == pytest.approx(sum(0.1 * (k + 1) for k in ks) / 2)
        assert mg["fallback_legs"] == max(k % 3 for k in ks)  # the most
    assert doc["many_goals_field"]["timings"]["regions"] > 0
    assert doc["many_goals"]["timings"]["regions"] == 0
    assert "(medians of 2 processes)" in table and "4 goals: sreg-field's inference is" in table
