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


def test_valid_goals_pass(m) -> None:
    out = validate_goals(m, [[1.5, 1.5], [12, 18], [5.0, 5.0]])  # (5, 5) is a corner: free
    assert out.shape == (3, 2)
