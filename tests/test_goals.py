from __future__ import annotations

import numpy as np
import pytest

from sandreg.errors import GoalError
from sandreg.goals import load_goals, parse_goals, validate_goals
from sandreg.maps import OccupancyMap


@pytest.fixture
def m() -> OccupancyMap:
    g = np.zeros((20, 20), bool)
    g[5:10, 5:10] = True
    g[:, 15] = True  # a wall: columns 16.. are cut off
    return OccupancyMap(g)


def test_parse_and_files(tmp_path) -> None:
    assert parse_goals("1,2; 3.5,4").tolist() == [[1, 2], [3.5, 4]]
    with pytest.raises(GoalError, match="goal 1"):
        parse_goals("1,2;3")
    (tmp_path / "g.json").write_text("[[1, 2], [3, 4]]")
    (tmp_path / "g.csv").write_text("x,y\n1,2\n3,4\n")
    (tmp_path / "h.csv").write_text("1,2\n3,4\n")
    for f in ("g.json", "g.csv", "h.csv"):
        assert load_goals(tmp_path / f).tolist() == [[1, 2], [3, 4]]
    (tmp_path / "bad.json").write_text("[[1, 2], [3]]")
    with pytest.raises(GoalError, match=r"bad\.json.*goal 1"):
        load_goals(tmp_path / "bad.json")


@pytest.mark.parametrize(
    ("goals", "pattern"),
    [
        ([[1.5, 1.5]], "at least 2"),
        ([[1.5, 1.5], [25.0, 3.0]], r"goal 1 at \(25, 3\) is outside"),
        ([[1.5, 1.5], [7.0, 7.0]], r"goal 1 at \(7, 7\) is inside an obstacle"),
        ([[1.5, 1.5], [3.0, 3.0], [1.5, 1.5]], r"goal 2 at \(1.5, 1.5\) duplicates goal 0"),
        ([[1.5, 1.5], [3.0, 3.0], [17.5, 3.0]], r"goal 2 at \(17.5, 3\) is unreachable"),
        ([[1.5, 1.5], [15.5, 3.0]], r"goal 1 .* inside an obstacle"),
    ],
)
def test_validation_errors_name_the_goal(m, goals, pattern) -> None:
    with pytest.raises(GoalError, match=pattern):
        validate_goals(m, goals)


@pytest.mark.parametrize(
    ("goals", "index", "point", "reason"),
    [
        ([[1.5, 1.5]], None, None, "need at least 2 goals, got 1"),
        ([1.5, 1.5, 3.0], None, None, "goals must be an (M, 2) array of (x, y), got shape (3,)"),
        ([[1.5, 1.5], [np.nan, 3.0]], 1, None, "has non-finite coordinates (nan, 3)"),
        (
            [[1.5, 1.5], [25.0, 3.0]],
            1,
            (25.0, 3.0),
            "is outside the map (x in [0, 20), y in [0, 20))",
        ),
        ([[1.5, 1.5], [7.0, 7.0]], 1, (7.0, 7.0), "is inside an obstacle"),
        ([[1.5, 1.5], [3.0, 3.0], [1.5, 1.5]], 2, (1.5, 1.5), "duplicates goal 0"),
        (
            [[1.5, 1.5], [3.0, 3.0], [17.5, 3.0]],
            2,
            (17.5, 3.0),
            "is unreachable from goal 0 at (1.5, 1.5): they lie in different connected "
            "components of free space",
        ),
    ],
)
def test_validation_errors_carry_their_parts(m, goals, index, point, reason) -> None:
    """``index``, ``point`` and ``reason`` say what the message says, and the message is
    ``goal <index> at (<x>, <y>) <reason>`` (``goal <index> <reason>`` without a point)."""
    with pytest.raises(GoalError) as info:
        validate_goals(m, goals)
    exc = info.value
    assert (exc.index, exc.point, exc.reason) == (index, point, reason)
    if index is None:
        assert str(exc) == reason
    elif point is None:
        assert str(exc) == f"goal {index} {reason}"
    else:
        assert str(exc) == f"goal {index} at ({point[0]:g}, {point[1]:g}) {reason}"
    assert all(type(v) is float for v in exc.point or ())


def test_goal_errors_keep_their_parts_when_pickled(m) -> None:
    import pickle

    with pytest.raises(GoalError) as info:
        validate_goals(m, [[1.5, 1.5], [7.0, 7.0]])
    again = pickle.loads(pickle.dumps(info.value))
    assert type(again) is GoalError and str(again) == str(info.value)
    assert (again.index, again.point, again.reason) == (1, (7.0, 7.0), "is inside an obstacle")
    plain = pickle.loads(pickle.dumps(GoalError("no goals")))
    assert (plain.index, plain.point, plain.reason) == (None, None, "no goals")
    assert str(plain) == "no goals"


def test_valid_goals_pass(m) -> None:
    out = validate_goals(m, [[1.5, 1.5], [12, 18], [5.0, 5.0]])  # (5, 5) is a corner: free
    assert out.shape == (3, 2)


@pytest.mark.parametrize(
    ("name", "text", "pattern"),
    [
        # JSON: only numbers are coordinates
        ("b.json", "[[true, false], [3, 4]]", r"b\.json: goal 0 is not a pair of finite numbers"),
        ("b.json", "[[1, 2], [3, true]]", r"goal 1 is not a pair.*\[3, true\]"),
        ("b.json", '[[1, 2], ["3", 4]]', r"goal 1 is not a pair"),
        ("b.json", '[[1, 2], {"x": 3, "y": 4}]', r"goal 1 is not a pair"),
        ("b.json", "[[1, 2], [1e400, 4]]", r"goal 1 is not a pair of finite"),
        ("b.json", f"[[1, 2], [{10**400}, 4]]", r"goal 1 is not a pair of finite"),
        ("b.json", "[[1, 2], [NaN, 4]]", r"goal 1 is not a pair of finite"),
        ("b.json", "[[1, 2], [3, 4, 5]]", r"goal 1 is not a pair"),
        ("b.json", '{"goals": [[1, 2], [3, 4]], "frame": "world"}', r"key\(s\) 'frame'"),
        ("b.json", '{"points": [[1, 2], [3, 4]]}', r"key\(s\) 'points'"),
        ("b.json", '{"goals": [[1, 2]], "goals": [[3, 4]]}', r"'goals' appears twice"),
        # CSV: a column more or less is refused with its line, never dropped
        ("b.csv", "1,2\n3,4,5\n", r"b\.csv line 2: 3 fields in '3,4,5', expected 2"),
        ("b.csv", "1,2,0\n3,4,0\n", r"b\.csv line 1: 3 fields"),
        ("b.csv", "1,2,\n3,4,\n", r"line 1: 3 fields"),
        ("b.csv", "1,2\n\n3\n", r"line 3: 1 fields in '3'"),
        ("b.csv", "x,y\n1,2\n3,4,5\n", r"line 3: 3 fields in '3,4,5', the header \(line 1\) has 2"),
        ("b.csv", "name,x,y\na,1,2\nb,3\n", r"line 3: 2 fields.*header \(line 1\) has 3"),
        ("b.csv", "x,x,y\n1,2,3\n", r"line 1: the CSV header must name column x once"),
        ("b.csv", "a,b\n1,2\n", r"line 1: the CSV header must name column x once"),
        ("b.csv", "x,y\n1,2\n3,four\n", r"line 3: goal 1 is not a pair of numbers"),
        ("b.csv", "x,y\n1,2\n3,inf\n", r"line 3: goal 1 has non-finite"),
        ("b.csv", '1,2\n"3,4\n', r"b\.csv line 2: 1 fields"),
    ],
)
def test_goal_files_are_never_misread(tmp_path, name, text, pattern) -> None:
    (tmp_path / name).write_text(text)
    with pytest.raises(GoalError, match=pattern):
        load_goals(tmp_path / name)


def test_goal_files_documented_forms(tmp_path) -> None:
    """The forms the docstring promises still read: named extra columns, a BOM, CRLF,
    spaces, {"goals": ...}, integers and floats."""
    files = {
        "a.csv": "name,x,y\nkitchen,1,2\nhall,3,4\n",
        "b.csv": "\ufeffx, y\r\n1, 2\r\n3 ,4\r\n",
        "c.csv": "\ufeff1,2\n\n3,4\n",
        "d.json": '{"goals": [[1, 2.0], [3, 4]]}',
        "e.json": "\ufeff[[1, 2], [3.0, 4]]",
    }
    for f, text in files.items():
        (tmp_path / f).write_text(text, encoding="utf-8")
        assert load_goals(tmp_path / f).tolist() == [[1, 2], [3, 4]], f


def test_goal_file_that_is_a_folder(tmp_path) -> None:
    (tmp_path / "g.csv").mkdir()
    with pytest.raises(GoalError, match=r"g\.csv is a folder"):
        load_goals(tmp_path / "g.csv")
