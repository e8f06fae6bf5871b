from __future__ import annotations

import json
import subprocess
import sys

import pytest


def _sandreg(*args: str, timeout: float = 600) -> subprocess.CompletedProcess[str]:
    """``python -m sandreg ARGS`` in a fresh process, its output captured."""
    return subprocess.run(
        [sys.executable, "-m", "sandreg", *args], capture_output=True, text=True, timeout=timeout
    )


def test_bench_planners_table_and_json(tmp_path) -> None:
    out = tmp_path / "b.json"
    r = _sandreg(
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


def test_canonical_order() -> None:
    from sandreg.bench.paper import canonical_order

    assert canonical_order([2, 0, 3, 1, 2]) == [0, 2, 1, 3, 0]  # 0-3-1-2 read backwards
    assert canonical_order([0, 3, 2, 1, 0]) == [0, 1, 2, 3, 0]
    assert canonical_order([0, 1, 0]) == [0, 1, 0]
    assert canonical_order([]) == []


def test_bench_paper_quick_writes_every_output_to_its_schema(tmp_path, tiny_field_onnx) -> None:
    from sandreg.bench.paper import SCHEMA, tasks, validate

    out = tmp_path / "bp"
    r = _sandreg(
        "bench", "paper", "--quick", "--out", str(out), "--field-weights", str(tiny_field_onnx)
    )
    assert r.returncode == 0, r.stderr[-2000:]
    names = sorted(p.name for p in out.iterdir())
    assert names == sorted(
        [
            "fig10_cost.png",
            "fig11_time.png",
            "fig12_sweep.png",
            "fig9_paths.png",
            "records.csv",
            "records.json",
            "summary.md",
        ]
    )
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


def test_bench_paper_refuses_a_file_as_out(tmp_path) -> None:
    f = tmp_path / "file"
    f.write_text("x")
    r = _sandreg("bench", "paper", "--quick", "--out", str(f), timeout=120)
    assert r.returncode == 2 and "not a folder" in r.stderr and "Traceback" not in r.stderr
    assert f.read_text() == "x"


def test_bench_oracle_table_json_and_no_peer_beats_the_exact_lengths(tmp_path) -> None:
    """On the bundled map: the table, the JSON, and grid peers never shorter than exact."""
    out = tmp_path / "o.json"
    args = ["bench", "oracle", "--maps", "complex", "--repeats", "1", "--json", str(out)]
    r = _sandreg(*args)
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
    r = _sandreg("bench", "oracle", "--maps", "nowhere")
    assert r.returncode == 2 and "unknown map 'nowhere'" in r.stderr


def test_bench_inference_times_every_setting_idle_and_busy(tmp_path) -> None:
    out = tmp_path / "i.json"
    r = _sandreg(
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
