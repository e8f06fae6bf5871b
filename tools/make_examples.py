"""Regenerate the example maps in examples/ (deterministic; our own maps, no third-party data).

python tools/make_examples.py

- office.yaml + office.pgm: a ROS map_server map of an office floor, 0.05 m/px, origin
  (-10, -7.5) like most ROS maps (negative), 1-3 px walls, 0.8-1 m doors, a band of unknown
  space (grey 205) around the building; office-goals.csv: goals in metres.
- maze.png: a 256 px maze (sandreg's maze family); maze.map: the same maze in MovingAI's format.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import yaml
from PIL import Image

from sandreg.maps.families import generate_map

OUT = Path(__file__).resolve().parents[1] / "examples"


def office() -> np.ndarray:
    """0 = occupied, 254 = free, 205 = unknown (map_server trinary)."""
    h, w = 300, 400
    img = np.full((h, w), 205, np.uint8)
    img[20:280, 20:380] = 254  # the building
    wall = 0
    img[20:23, 20:380] = img[277:280, 20:380] = wall
    img[20:280, 20:23] = img[20:280, 377:380] = wall
    img[140:143, 23:377] = wall  # the corridor's walls
    img[160:163, 23:377] = wall
    for x in (110, 200, 290):  # rooms above and below the corridor
        img[23:140, x : x + 2] = wall
        img[163:277, x : x + 2] = wall
    for x0, x1 in ((23, 110), (112, 200), (202, 290), (292, 377)):
        door = (x0 + x1) // 2
        img[140:143, door - 9 : door + 9] = 254  # 0.9 m doors onto the corridor
        img[160:163, door - 8 : door + 8] = 254
    img[60:64, 240:262] = wall  # desks
    img[210:214, 60:90] = wall
    return img


def main() -> None:
    OUT.mkdir(exist_ok=True)
    Image.fromarray(office()).save(OUT / "office.pgm", format="PPM")
    meta = {
        "image": "office.pgm",
        "resolution": 0.05,
        "origin": [-10.0, -7.5, 0.0],
        "negate": 0,
        "occupied_thresh": 0.65,
        "free_thresh": 0.196,
        "mode": "trinary",
    }
    (OUT / "office.yaml").write_text(yaml.safe_dump(meta, sort_keys=False))
    # goals in metres: one per room and two in the corridor (world y up from the origin)
    goals = [
        (-7.5, 3.0),
        (-3.0, 4.5),
        (1.5, 3.0),
        (6.5, 4.5),
        (-7.0, -4.5),
        (4.0, -4.0),
        (-1.0, -0.05),
        (8.0, -0.05),
    ]
    lines = ["x,y"] + [f"{x},{y}" for x, y in goals]
    (OUT / "office-goals.csv").write_text("\n".join(lines) + "\n")
    maze = generate_map("maze", np.random.default_rng(7), 256)
    Image.fromarray(np.where(maze, 0, 255).astype(np.uint8)).save(OUT / "maze.png")
    rows = ["".join("@" if v else "." for v in row) for row in maze]
    header = ["type octile", f"height {maze.shape[0]}", f"width {maze.shape[1]}", "map"]
    (OUT / "maze.map").write_text("\n".join(header + rows) + "\n")


if __name__ == "__main__":
    main()
