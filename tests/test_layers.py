"""The package's layers: every import (function-level ones included) points down a layer or
stays in its own, and no group of modules imports itself round in a cycle."""

from __future__ import annotations

import ast
import itertools
from pathlib import Path

import sandreg

PACKAGE = Path(sandreg.__file__).resolve().parent

# bottom to top: a unit may import units of its own layer or below
LAYERS = [
    {"errors", "_json", "_killpoint", "_native", "registry", "_atomic", "_extras", "_version"}
    | {"_cpu", "_files"},
    {"geometry"},
    {"encoding", "maps", "tsp"},
    {"prediction", "goals", "scenarios"},
    {"data"},
    {"models"},
    {"planners"},
    {"train", "plotting", "evaluation"},
    {"bench", "ros"},
    {"cli"},
    {"__init__", "__main__"},
]
LEVEL = {unit: k for k, layer in enumerate(LAYERS) for unit in layer}


def _modules() -> dict[str, Path]:
    out = {}
    for path in PACKAGE.rglob("*.py"):
        parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
        name = ".".join(parts[:-1] if parts[-1] == "__init__" else parts)
        out[name] = path
    return out


def _unit(module: str) -> str:
    """``sandreg.geometry.oracle`` -> ``geometry``; the package itself -> ``__init__``."""
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else "__init__"


def _imports(modules: dict[str, Path]) -> dict[str, set[str]]:
    """module -> the sandreg modules (or packages) it imports."""
    out: dict[str, set[str]] = {}
    for name, path in modules.items():
        found = set()
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom) and node.module and not node.level:
                if node.module == "sandreg" or node.module.startswith("sandreg."):
                    subs = {f"{node.module}.{a.name}" for a in node.names}
                    found |= (subs & modules.keys()) or {node.module}
            elif isinstance(node, ast.Import):
                found |= {a.name for a in node.names if a.name.split(".")[0] == "sandreg"}
        out[name] = found
    return out


def test_every_unit_has_a_layer() -> None:
    units = {_unit(m) for m in _modules()}
    assert units <= set(LEVEL), sorted(units - set(LEVEL))


def test_imports_point_down() -> None:
    upward = [
        f"{a} -> {b}"
        for a, targets in _imports(_modules()).items()
        for b in targets
        if LEVEL.get(_unit(b), -1) > LEVEL.get(_unit(a), -1)
    ]
    assert not upward, upward


def test_no_cycle_between_units() -> None:
    graph: dict[str, set[str]] = {}
    for a, targets in _imports(_modules()).items():
        graph.setdefault(_unit(a), set()).update(_unit(b) for b in targets if _unit(b) != _unit(a))
    # a cycle exists iff some unit reaches itself
    for start in graph:
        seen, todo = set(), list(graph[start])
        while todo:
            u = todo.pop()
            assert u != start, f"{start} imports itself through {sorted(seen)}"
            if u not in seen:
                seen.add(u)
                todo.extend(graph.get(u, ()))


def test_the_check_sees_an_upward_import(tmp_path) -> None:
    """The test itself can fail: a module of geometry importing planners is caught."""
    mods = {"sandreg.geometry.x": tmp_path / "x.py", "sandreg.planners.y": tmp_path / "y.py"}
    mods["sandreg.geometry.x"].write_text("from sandreg.planners.y import z\n")
    mods["sandreg.planners.y"].write_text("z = 1\n")
    imports = _imports(mods)
    assert imports["sandreg.geometry.x"] == {"sandreg.planners.y"}
    pairs = itertools.product(imports.items(), repeat=1)
    assert any(LEVEL[_unit(b)] > LEVEL[_unit(a)] for ((a, ts),) in pairs for b in ts)
