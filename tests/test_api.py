"""The public API: what ``sandreg`` exports, what importing it costs, one default planner, and
how planner options are checked against their factory's annotations."""

from __future__ import annotations

import inspect
import os
import subprocess
import sys
from pathlib import Path
from typing import Any, Literal

import pytest

import sandreg
from sandreg.errors import OptionError
from sandreg.planners import DEFAULT_PLANNER, plan_tour
from sandreg.planners.base import PLANNERS, check_options, planner_options


def test_every_exported_name_resolves() -> None:
    missing = [name for name in sandreg.__all__ if not hasattr(sandreg, name)]
    assert missing == []
    assert len(set(sandreg.__all__)) == len(sandreg.__all__)
    for name in (
        "shortest_paths",
        "shortest_path",
        "VisibilityGraph",
        "LegRecord",
        "OptionError",
        "RegistryError",
        "ScenarioError",
        "OutputError",
        "MissingExtra",
        "DEFAULT_PLANNER",
    ):
        assert name in sandreg.__all__, name


def test_import_sandreg_stays_light() -> None:
    heavy = ("torch", "onnxruntime", "openvino")
    code = f"import sys, sandreg; print(','.join(m for m in {heavy!r} if m in sys.modules))"
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == ""


def test_one_default_planner_for_plan_tour_and_the_cli() -> None:
    from sandreg.cli import plan as cli_plan

    assert DEFAULT_PLANNER == sandreg.DEFAULT_PLANNER == "sreg"
    assert inspect.signature(plan_tour).parameters["planner"].default == DEFAULT_PLANNER
    assert cli_plan.DEFAULT_PLANNER is DEFAULT_PLANNER
    assert DEFAULT_PLANNER in PLANNERS.names()


def _factory(
    count: int = 1,
    maybe_count: int | None = None,
    ratio: float = 0.5,
    maybe_ratio: float | None = None,
    flag: bool = True,
    name: str = "a",
    path: str | os.PathLike[str] | None = None,
    mode: Literal["x", "y"] = "x",
    anything: Any = 0,
    bare=0,  # an option without an annotation
) -> None:
    """A factory with one option of every annotated kind."""


WHAT = "planner 'fake'"

# (options, the converted options, or the message of the OptionError)
OPTION_CASES: list[tuple[dict[str, Any], dict[str, Any] | str]] = [
    ({"count": 3}, {"count": 3}),
    ({"count": 2000.0}, {"count": 2000}),
    ({"count": 2.5}, "planner 'fake': option 'count' must be an integer, got 2.5"),
    ({"count": True}, "planner 'fake': option 'count' must be an integer, got True"),
    ({"count": "3"}, "planner 'fake': option 'count' must be an integer, got '3'"),
    ({"count": None}, "planner 'fake': option 'count' cannot be none"),
    ({"maybe_count": None}, {"maybe_count": None}),
    ({"maybe_count": 4.0}, {"maybe_count": 4}),
    ({"ratio": 1}, {"ratio": 1}),
    ({"ratio": 0.25}, {"ratio": 0.25}),
    ({"ratio": False}, "planner 'fake': option 'ratio' must be a number, got False"),
    ({"ratio": "abc"}, "planner 'fake': option 'ratio' must be a number, got 'abc'"),
    ({"ratio": None}, "planner 'fake': option 'ratio' cannot be none"),
    ({"maybe_ratio": None}, {"maybe_ratio": None}),
    ({"flag": False}, {"flag": False}),
    ({"flag": 1}, "planner 'fake': option 'flag' must be true or false, got 1"),
    ({"flag": "maybe"}, "planner 'fake': option 'flag' must be true or false, got 'maybe'"),
    ({"name": "b"}, {"name": "b"}),
    ({"name": Path("p")}, {"name": Path("p")}),
    ({"name": 5}, "planner 'fake': option 'name' must be text, got 5"),
    ({"name": None}, "planner 'fake': option 'name' cannot be none"),
    ({"path": Path("w.onnx")}, {"path": Path("w.onnx")}),
    ({"path": "w.onnx"}, {"path": "w.onnx"}),
    ({"path": None}, {"path": None}),
    ({"path": 5}, "planner 'fake': option 'path' must be text, got 5"),
    ({"mode": "z"}, {"mode": "z"}),  # only bool, int, float and text are checked
    ({"anything": [1]}, {"anything": [1]}),
    ({"anything": None}, "planner 'fake': option 'anything' cannot be none"),
    ({"bare": "x"}, {"bare": "x"}),
    ({"bare": None}, "planner 'fake': option 'bare' cannot be none"),
    (
        {"bogus": 1},
        "planner 'fake' has no option 'bogus'; its options are: "
        "count, maybe_count, ratio, maybe_ratio, flag, name, path, mode, anything, bare",
    ),
]


@pytest.mark.parametrize(("options", "expected"), OPTION_CASES)
def test_options_are_checked_against_the_annotations(options, expected) -> None:
    if isinstance(expected, str):
        with pytest.raises(OptionError) as info:
            check_options(_factory, options, what=WHAT)
        assert str(info.value) == expected
    else:
        out = check_options(_factory, options, what=WHAT)
        assert out == expected
        assert [type(v) for v in out.values()] == [type(v) for v in expected.values()]


def test_planner_options_lists_the_keywords_and_defaults() -> None:
    opts = planner_options(_factory)
    assert list(opts) == [
        "count",
        "maybe_count",
        "ratio",
        "maybe_ratio",
        "flag",
        "name",
        "path",
        "mode",
        "anything",
        "bare",
    ]
    assert opts["count"] == 1 and opts["path"] is None


@pytest.mark.parametrize("name", ["oracle", "sff", "all-pairs-rrt-star", "euclidean-rrt-star"])
def test_every_light_planner_resolves_its_annotations(name) -> None:
    factory = PLANNERS.get(name)
    defaults = {k: v for k, v in planner_options(factory).items() if v is not None}
    assert check_options(factory, defaults, what=name) == defaults
