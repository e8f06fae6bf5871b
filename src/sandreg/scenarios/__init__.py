"""Bundled scenarios: a map and goals shipped inside the package (paper Fig. 8)."""

from __future__ import annotations

import json
from dataclasses import dataclass
from importlib import resources

import numpy as np
from numpy.typing import NDArray

from sandreg.errors import ScenarioError
from sandreg.maps.io import load_image
from sandreg.maps.occupancy import OccupancyMap

_DATA = resources.files("sandreg.scenarios") / "data"


@dataclass(frozen=True)
class Scenario:
    name: str
    description: str
    map: OccupancyMap
    goals: NDArray[np.float64]


def list_scenarios() -> list[str]:
    """Names of the bundled scenarios."""
    return sorted(p.name[: -len(".json")] for p in _DATA.iterdir() if p.name.endswith(".json"))


def load_scenario(name: str) -> Scenario:
    """Load a bundled scenario by name (see :func:`list_scenarios`)."""
    doc_file = _DATA / f"{name}.json"
    if not doc_file.is_file():
        raise ScenarioError(
            f"unknown scenario {name!r}; choose from: {', '.join(list_scenarios())}"
        )
    doc = json.loads(doc_file.read_text())
    with resources.as_file(_DATA / doc["map"]) as map_path:
        occupancy = load_image(map_path).with_name(name)
    return Scenario(
        name=name,
        description=str(doc.get("description", "")),
        map=occupancy,
        goals=np.asarray(doc["goals"], dtype=np.float64),
    )


__all__ = ["Scenario", "list_scenarios", "load_scenario"]
