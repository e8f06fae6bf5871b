"""End-to-end tests of ``sandreg plan``: the command line run in the test process, and the
main job once as a real process."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from clirun import sandreg, sandreg_process
from independent import ShapelyChecker
from sandreg.scenarios import load_scenario
from sandreg.tsp import solve_tour


def test_plan_complex_oracle_end_to_end(tmp_path) -> None:
    """A real ``python -m sandreg`` process: exit code, stdout, JSON and picture."""
    out_json, out_png = tmp_path / "out.json", tmp_path / "out.png"
    r = sandreg_process(
        "plan",
        "--scenario",
        "complex",
        "--planner",
        "oracle",
        "--json",
        str(out_json),
        "--image",
        str(out_png),
    )
    assert r.returncode == 0, r.stderr
    doc = json.loads(out_json.read_text())
    for key in (
        "planner",
        "seed",
        "success",
        "goals",
        "order",
        "path",
        "cost",
        "weights",
        "timings",
    ):
        assert key in doc
    sc = load_scenario("complex")
    goals = np.array(doc["goals"])
    np.testing.assert_allclose(goals, sc.goals)
    path = np.array(doc["path"])
    np.testing.assert_allclose(path[0], path[-1])
    # the printed order is the JSON order, and the path visits the goals in that order
    printed = next(line for line in r.stdout.splitlines() if line.startswith("order"))
    assert [int(v) for v in printed.split()[1:]] == doc["order"]
    hits = [
        int(np.flatnonzero(np.all(np.isclose(goals, p), axis=1))[0])
        for p in path
        if np.any(np.all(np.isclose(goals, p), axis=1))
    ]
    dedup = [h for k, h in enumerate(hits) if k == 0 or h != hits[k - 1]]
    assert dedup == doc["order"]
    assert ShapelyChecker(sc.map.occupied).path_free(path)
    seglen = float(np.sum(np.hypot(*np.diff(path, axis=0).T)))
    assert doc["cost"] == pytest.approx(seglen)
    assert doc["cost"] == pytest.approx(solve_tour(np.array(doc["weights"]), "exact").cost)
    assert out_png.stat().st_size > 10_000
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out.json", "out.png"]


def test_plan_with_map_file_and_goals_file(tmp_path) -> None:
    from sandreg.maps import OccupancyMap, save_ros_yaml
    from sandreg.maps.occupancy import WorldFrame

    grid = np.zeros((50, 80), bool)
    grid[10:40, 30:35] = True
    save_ros_yaml(
        OccupancyMap(grid, frame=WorldFrame(0.1, (0.0, 0.0, 0.0), 50)), tmp_path / "m.yaml"
    )
    (tmp_path / "g.csv").write_text("x,y\n0.5,2.5\n7.5,2.5\n4.0,4.5\n")
    r = sandreg(
        "plan",
        "--map",
        str(tmp_path / "m.yaml"),
        "--goals-file",
        str(tmp_path / "g.csv"),
        "--goals-frame",
        "world",
        "--robot-radius-m",
        "0.2",
        "--json",
        str(tmp_path / "o.json"),
    )
    assert r.returncode == 0, r.stderr
    doc = json.loads((tmp_path / "o.json").read_text())
    np.testing.assert_allclose(doc["goals"][0], [5.0, 25.0])  # world (0.5, 2.5) -> pixels


BAD_GOALS = [
    ("10,10", "at least 2 goals"),
    ("10,10;300,20", "goal 1 at (300, 20) is outside"),
    ("10,10;10,10", "goal 1 at (10, 10) duplicates goal 0"),
]


@pytest.mark.parametrize(("goals", "message"), BAD_GOALS)
def test_bad_goals_exit_2_and_write_nothing(tmp_path, goals, message) -> None:
    r = sandreg(
        "plan",
        "--scenario",
        "simple",
        "--goals",
        goals,
        "--json",
        str(tmp_path / "o.json"),
        "--image",
        str(tmp_path / "o.png"),
    )
    assert r.returncode == 2
    assert message in r.stderr
    assert list(tmp_path.iterdir()) == []


def test_goal_in_obstacle_and_unreachable(tmp_path) -> None:
    grid = np.full((30, 30), 255, np.uint8)
    grid[:, 15] = 0
    grid[5:8, 3:6] = 0
    from PIL import Image

    Image.fromarray(grid).save(tmp_path / "m.png")
    out = tmp_path / "out"
    out.mkdir()
    for goals, message in [
        ("1.5,1.5;4.5,6.5", "goal 1 at (4.5, 6.5) is inside an obstacle"),
        ("1.5,1.5;3.5,20;25.5,3.5", "goal 2 at (25.5, 3.5) is unreachable"),
    ]:
        r = sandreg(
            "plan",
            "--map",
            str(tmp_path / "m.png"),
            "--goals",
            goals,
            "--json",
            str(out / "o.json"),
            "--image",
            str(out / "o.png"),
        )
        assert r.returncode == 2, r.stdout
        assert message in r.stderr
        assert list(out.iterdir()) == []


def test_corrupt_map_and_bad_output(tmp_path) -> None:
    (tmp_path / "broken.png").write_bytes(b"\x89PNG\r\n\x1a\n truncated")
    r = sandreg("plan", "--map", str(tmp_path / "broken.png"), "--goals", "1,1;2,2")
    assert r.returncode == 2 and "broken.png" in r.stderr
    r = sandreg("plan", "--scenario", "simple", "--json", str(tmp_path / "nodir" / "o.json"))
    assert r.returncode == 2 and "does not exist" in r.stderr
    r = sandreg("plan", "--scenario", "nope")
    assert r.returncode == 2 and "choose from" in r.stderr
    r = sandreg("plan", "--scenario", "simple", "--planner", "nope")
    assert r.returncode == 2 and "choose from" in r.stderr


def test_scenarios_command() -> None:
    r = sandreg("scenarios")
    assert r.returncode == 0
    names = [line.split()[0] for line in r.stdout.splitlines()]
    assert names == ["complex", "complex-24", "paper-complex", "paper-complex-24", "simple"]


def test_plan_default_is_sreg_end_to_end(tmp_path) -> None:
    """The README's main job: S&Reg on the bundled complex scenario, JSON and picture."""
    out_json, out_png = tmp_path / "out.json", tmp_path / "plan.png"
    r = sandreg("plan", "--scenario", "complex", "--json", str(out_json), "--image", str(out_png))
    assert r.returncode == 0, r.stderr
    doc = json.loads(out_json.read_text())
    assert doc["schema"] == "sandreg.tour/3"
    assert doc["planner"] == "sreg" and doc["variant"] == "refined" and doc["success"]
    sc = load_scenario("complex")
    path = np.array(doc["path"])
    assert ShapelyChecker(sc.map.occupied).path_free(path)
    assert len(doc["leg_records"]) == len(sc.goals)
    assert [[x["from"], x["to"]] for x in doc["leg_records"]] == [
        list(p) for p in zip(doc["order"][:-1], doc["order"][1:])
    ]
    assert sum(x["cost"] for x in doc["leg_records"]) == pytest.approx(doc["cost"])
    assert all(x["raw_cost"] >= x["cost"] - 1e-6 for x in doc["leg_records"])
    for stage in ("render", "inference", "tour", "paths", "refine", "total"):
        assert stage in doc["timings"]
    assert "raw" in r.stdout and "refined" in r.stdout
    assert out_png.stat().st_size > 10_000


def test_no_refine_gives_the_papers_raw_legs(tmp_path) -> None:
    r = sandreg("plan", "--scenario", "simple", "--no-refine", "--json", str(tmp_path / "o.json"))
    assert r.returncode == 0, r.stderr
    doc = json.loads((tmp_path / "o.json").read_text())
    assert doc["variant"] == "raw"
    assert all(x["cost"] == x["raw_cost"] for x in doc["leg_records"])


def test_a_baseline_with_unconnected_pairs_says_so(tmp_path) -> None:
    """Pairs RRT* never connected are null in the weights, counted, and warned about."""
    r = sandreg(
        "plan",
        "--scenario",
        "complex",
        "--planner",
        "all-pairs-rrt-star",
        "--max-samples",
        "300",
        "--json",
        str(tmp_path / "o.json"),
    )
    doc = json.loads((tmp_path / "o.json").read_text())
    missing = {tuple(p) for p in doc["missing_pairs"]}
    assert missing and doc["complete_weights"] is False
    for i, j in missing:
        assert doc["weights"][i][j] is None and doc["weights"][j][i] is None
    assert f"warning: {len(missing)} of 66 goal pairs were never connected" in r.stderr
    assert r.returncode == (0 if doc["success"] else 1)


BAD_OPTIONS = [
    (["--k", "2"], "--k"),
    (["--k", "nan"], "--k"),
    (["--max-samples", "0"], "--max-samples"),
    (["--seed", "-1"], "--seed"),
    (["--robot-radius", "nan"], "--robot-radius"),
    (["--robot-radius", "-3"], "--robot-radius"),
    (["--step-size", "0"], "--step-size"),
    (["--set", "bogus=1"], "bogus"),
    (["--set", "k"], "--set"),
    (["--set", "threshold=nan"], "threshold"),
    (["--set", "threshold=2"], "threshold"),
    (["--planner", "oracle", "--k", "0.2"], "--k"),
    (["--weights", "/nonexistent/model.onnx"], "model.onnx"),
    (["--device", "cuda"], "cuda"),
    (["--runtime", "onnx", "--weights", "x.pt"], "onnx"),
    (["--set", "predictor=x"], "predictor"),
    (["--set", "refine=maybe"], "refine"),
    (["--set", "max_samples=2.5"], "max_samples"),
    (["--set", "max_samples=1e12"], "max_samples"),
    (["--max-samples", "1000000000000"], "--max-samples"),
    (["--set", "fallback_samples=0"], "fallback_samples"),
    (["--set", "threshold=abc"], "threshold"),
    (["--set", "weights=5"], "weights"),
    (["--planner", "oracle", "--no-refine"], "--no-refine"),
    (["--planner", "sff", "--set", "min_spacing=-1"], "min_spacing"),
    (["--planner", "sff", "--set", "max_failures=0"], "max_failures"),
    (["--image", "out.jpg"], "--image"),
]


@pytest.mark.parametrize(("extra", "named"), BAD_OPTIONS)
def test_bad_planner_options_exit_2_with_one_line(tmp_path, extra, named) -> None:
    out = tmp_path / "o.json"
    r = sandreg("plan", "--scenario", "simple", *extra, "--json", str(out))
    assert r.returncode == 2, (r.stdout, r.stderr)
    lines = [line for line in r.stderr.splitlines() if line.strip()]
    assert len(lines) <= 2 and "Traceback" not in r.stderr  # argparse adds a usage line
    assert named in lines[-1]
    assert not out.exists()


def test_json_and_image_naming_one_file_is_refused(tmp_path) -> None:
    out = tmp_path / "o.png"
    r = sandreg("plan", "--scenario", "simple", "--json", str(out), "--image", str(out))
    assert r.returncode == 2 and "same file" in r.stderr
    assert list(tmp_path.iterdir()) == []


def test_weights_that_are_not_a_checkpoint_get_one_line(tmp_path) -> None:
    bad = tmp_path / "bad.pt"
    bad.write_text("not a checkpoint")
    r = sandreg("plan", "--scenario", "simple", "--weights", str(bad))
    lines = [line for line in r.stderr.splitlines() if line.strip()]
    assert r.returncode == 2 and len(lines) == 1 and "bad.pt" in lines[0]


@pytest.mark.parametrize(("out", "named"), [("", "--json"), ("/dev/full", "/dev/full")])
def test_empty_or_device_json_paths_are_refused(out, named) -> None:
    before = Path("/dev/full").stat().st_mode if Path("/dev/full").exists() else None
    r = sandreg("plan", "--scenario", "simple", "--json", out)
    assert r.returncode == 2 and named in r.stderr and "Traceback" not in r.stderr
    if before is not None:
        assert Path("/dev/full").stat().st_mode == before  # still the device, not a file


def test_world_goals_with_negative_coordinates_on_a_ros_map(tmp_path) -> None:
    """Most ROS maps have a negative origin, so world goals are often negative."""
    from sandreg.maps import OccupancyMap, save_ros_yaml
    from sandreg.maps.occupancy import WorldFrame

    grid = np.zeros((80, 120), bool)
    grid[20:60, 55:60] = True
    frame = WorldFrame(0.05, (-2.0, -1.5, 0.0), 80)
    save_ros_yaml(OccupancyMap(grid, frame=frame), tmp_path / "m.yaml")
    r = sandreg(
        "plan",
        "--map",
        str(tmp_path / "m.yaml"),
        "--goals",
        "-1.5,-1.0;1.5,-1.0;-0.5,1.5",
        "--goals-frame",
        "world",
        "--robot-radius-m",
        "0.1",
        "--json",
        str(tmp_path / "o.json"),
    )
    assert r.returncode == 0, r.stderr
    doc = json.loads((tmp_path / "o.json").read_text())
    assert doc["success"] and doc["planner"] == "sreg"
    np.testing.assert_allclose(doc["goals"][0], [10.0, 70.0])  # (-1.5, -1.0) m -> pixels
    np.testing.assert_allclose(doc["goals_world"][0], [-1.5, -1.0])
    assert doc["frame"] == {"resolution": 0.05, "origin": [-2.0, -1.5, 0.0]}
    assert doc["cost_m"] == pytest.approx(doc["cost"] * 0.05)
    np.testing.assert_allclose(doc["path_world"][0], doc["goals_world"][0], atol=1e-6)
    assert len(doc["path_world"]) == len(doc["path"])


@pytest.mark.slow
def test_every_readme_plan_command_runs_as_written(tmp_path) -> None:
    """The README's `sandreg plan` lines, run from a folder holding the examples."""
    import shlex

    repo = Path(__file__).resolve().parents[2]
    (tmp_path / "examples").symlink_to(repo / "examples")
    lines = [
        line.split("#")[0].strip()
        for line in (repo / "README.md").read_text().splitlines()
        if line.startswith("sandreg plan ")
    ]
    assert len(lines) >= 8
    for line in lines:
        r = sandreg(*shlex.split(line)[1:], cwd=tmp_path)
        assert r.returncode == 0, (line, r.stderr[-500:])
        assert "Traceback" not in r.stderr


def test_goal_messages_name_unknown_space_and_the_inflation_in_world_units() -> None:
    repo = Path(__file__).resolve().parents[2]
    office = str(repo / "examples" / "office.yaml")
    cases = [
        ("-9.8,0;5,0", [], "is in unknown space"),  # the grey band around the building
        (
            "-8.8,0;5,0",
            ["--robot-radius-m", "0.2"],
            "inside the inflated obstacles (robot radius 0.2 m)",
        ),
    ]
    for goals, extra, message in cases:
        r = sandreg("plan", "--map", office, "--goals", goals, "--goals-frame", "world", *extra)
        assert r.returncode == 2 and message in r.stderr, r.stderr
        assert "goal 0 at world (" in r.stderr and "Traceback" not in r.stderr


def test_goal_errors_of_validation_are_given_in_world_units(tmp_path) -> None:
    """plan_tour validates the goals; the command line says where in the frame they came in."""
    from sandreg.maps import OccupancyMap, save_ros_yaml
    from sandreg.maps.occupancy import WorldFrame

    grid = np.zeros((40, 60), bool)
    grid[:, 30] = True  # two rooms: x < 2.0 m and x > 2.1 m
    frame = WorldFrame(0.1, (-1.0, -2.0, 0.0), 40)
    save_ros_yaml(OccupancyMap(grid, frame=frame), tmp_path / "m.yaml")
    cases = [
        ("0,0;0,0", "goal 1 at world (0, 0) m (pixel (10, 20)) duplicates goal 0"),
        (
            "0,0;2.5,0",
            "goal 1 at world (2.5, 0) m (pixel (35, 20)) is unreachable from goal 0 at "
            "(10, 20): they lie in different connected components of free space",
        ),
        (
            "0,0;9,0",
            "goal 1 at world (9, 0) m (pixel (100, 20)) is outside the map "
            "(x in [0, 60), y in [0, 40))",
        ),
        ("0,0;2.05,0", "goal 1 at world (2.05, 0) m (pixel (30.5, 20)) is inside an obstacle"),
        ("0,0", "need at least 2 goals, got 1"),
    ]
    args = ["plan", "--map", str(tmp_path / "m.yaml"), "--goals-frame", "world"]
    for goals, message in cases:
        r = sandreg(*args, "--goals", goals, "--planner", "oracle")
        assert r.returncode == 2, r.stdout
        assert r.stderr.strip() == f"sandreg plan: error: {message}"


@pytest.mark.parametrize("suffix", [".yaml", ".map", ".npy"])
def test_threshold_is_refused_where_it_does_not_apply(tmp_path, suffix) -> None:
    from sandreg.maps import OccupancyMap, save_ros_yaml

    grid = np.zeros((20, 20), bool)
    path = tmp_path / f"m{suffix}"
    if suffix == ".yaml":
        save_ros_yaml(OccupancyMap(grid), path)
    elif suffix == ".map":
        path.write_text("type octile\nheight 20\nwidth 20\nmap\n" + ("." * 20 + "\n") * 20)
    else:
        np.save(path, grid)
    r = sandreg("plan", "--map", str(path), "--threshold", "100", "--goals", "1.5,1.5;15.5,15.5")
    lines = [line for line in r.stderr.splitlines() if line.strip()]
    assert r.returncode == 2 and len(lines) == 1 and "--threshold" in lines[0], r.stderr


def test_threshold_applies_to_images(tmp_path) -> None:
    from PIL import Image

    grey = np.full((20, 20), 255, np.uint8)
    grey[:, 10] = 100  # a dark-grey wall: occupied below 128, free below 90
    Image.fromarray(grey).save(tmp_path / "m.png")
    args = ("plan", "--map", str(tmp_path / "m.png"), "--goals", "2.5,2.5;17.5,2.5")
    a = sandreg(*args, "--planner", "oracle", "--json", str(tmp_path / "a.json"))
    b = sandreg(
        *args, "--planner", "oracle", "--threshold", "90", "--json", str(tmp_path / "b.json")
    )
    assert a.returncode == 2 and "unreachable" in a.stderr
    assert b.returncode == 0, b.stderr


def test_a_bare_pgm_with_unknown_grey_warns_and_unknown_decides(tmp_path) -> None:
    repo = Path(__file__).resolve().parents[2]
    pgm = str(repo / "examples" / "office.pgm")
    goals = ("--goals", "10.5,10.5;10.5,200.5", "--planner", "oracle")  # both in the grey band
    r = sandreg("plan", "--map", pgm, *goals)
    assert r.returncode == 0 and "unknown grey (205)" in r.stderr
    r = sandreg("plan", "--map", pgm, "--unknown", "occupied", *goals)
    assert r.returncode == 2 and "unknown space" in r.stderr and "205" not in r.stderr


def test_oracle_time_limit_fails_with_a_message_and_never_answers_inexactly(tmp_path) -> None:
    """A cluttered 512 px map (~78k corners) cannot be solved in 1 ms: exit 1, the reason."""
    from sandreg.bench.oracle import make_map, pick_goals

    occ = make_map("random-512")
    np.save(tmp_path / "m.npy", occ)
    goals = ";".join(f"{x},{y}" for x, y in pick_goals(occ, 4, 0))
    args = ["plan", "--map", str(tmp_path / "m.npy"), "--goals", goals, "--planner", "oracle"]
    r = sandreg(*args, "--time-limit", "0.001", "--json", str(tmp_path / "o.json"))
    assert r.returncode == 1, r.stderr
    assert "time limit of 0.001 s" in r.stdout + r.stderr
    doc = json.loads((tmp_path / "o.json").read_text())
    assert doc["success"] is False and doc["path"] == []
    r = sandreg(*args, "--time-limit", "60")  # the same map with time to spare
    assert r.returncode == 0, r.stderr


def test_a_route_with_fixed_ends_in_world_units_on_a_ros_map(tmp_path) -> None:
    """--start/--end in metres (--goals-frame world): the JSON's route fields, world views
    and a path from the start to the end through every goal; the terminal says so."""
    repo = Path(__file__).resolve().parents[2]
    out = tmp_path / "r.json"
    r = sandreg(
        *("plan", "--map", repo / "examples" / "office.yaml", "--goals-file"),
        *(repo / "examples" / "office-goals.csv", "--goals-frame", "world", "--planner"),
        *("oracle", "--start", "0.5,-0.3", "--end", "5.6,2.4", "--json", out),
        *("--image", tmp_path / "r.png"),
    )
    assert r.returncode == 0, r.stderr
    doc = json.loads(out.read_text())
    assert doc["schema"] == "sandreg.tour/3" and doc["closed"] is False
    n = len(doc["goals"])
    assert doc["order"][0] == n and doc["order"][-1] == n + 1
    np.testing.assert_allclose(doc["start_world"], [0.5, -0.3], atol=1e-9)
    np.testing.assert_allclose(doc["end_world"], [5.6, 2.4], atol=1e-9)
    np.testing.assert_allclose(doc["path_world"][0], [0.5, -0.3], atol=1e-6)
    np.testing.assert_allclose(doc["path_world"][-1], [5.6, 2.4], atol=1e-6)
    assert sorted(doc["order"][1:-1]) == list(range(n))
    assert f"route    from {n} " in r.stdout and f"ending at {n + 1}" in r.stdout
    assert (tmp_path / "r.png").stat().st_size > 5_000


def test_three_robots_from_a_depot_write_their_routes(tmp_path) -> None:
    pytest.importorskip("ortools")
    out = tmp_path / "f.json"
    r = sandreg(
        *("plan", "--scenario", "complex", "--planner", "oracle", "--start", "20.5,20.5"),
        *("--robots", "3", "--json", out, "--image", tmp_path / "f.png"),
    )
    assert r.returncode == 0, r.stderr
    doc = json.loads(out.read_text())
    assert doc["robots"] == 3 and doc["objective"] == "makespan" and doc["success"]
    visits = sorted(g for route in doc["routes"] for g in route["visits"])
    assert visits == list(range(len(doc["goals"])))
    costs = [route["cost"] for route in doc["routes"]]
    assert doc["makespan"] == pytest.approx(max(costs))
    assert doc["total_cost"] == pytest.approx(sum(costs))
    for route in doc["routes"]:
        assert route["path"][0] == route["path"][-1] == [20.5, 20.5]
    assert "makespan" in r.stdout and r.stdout.count("robot ") == 3
    assert (tmp_path / "f.png").stat().st_size > 10_000
