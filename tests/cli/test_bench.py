from __future__ import annotations

import json
import subprocess
import sys

import pytest


def test_bench_planners_table_and_json(tmp_path) -> None:
    out = tmp_path / "b.json"
    r = subprocess.run(
        [
            sys.executable,
            "-m",
            "sandreg",
            "bench",
            "planners",
            "--scenarios",
            "simple",
            "--queries",
            "1",
            "--seeds",
            "2",
            "--json",
            str(out),
        ],
        capture_output=True,
        text=True,
        timeout=600,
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
