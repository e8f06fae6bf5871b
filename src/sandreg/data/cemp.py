"""Reader of the CEMP dataset (RTPWDSDM/PPD, GPL-3.0) in its original folder layout.

A *split folder* (``TRAIN`` or ``TEST/SEEN``) holds, for case N, ``MAP [BINARY]/N.jpg``
(white free, black obstacle), ``COORDINATE [TARGET&GOAL]/N.txt`` (``x1 y1 x2 y2``, one number
per line), ``PATH [COST]/N.txt`` (the authors' RRT* path length) and optionally
``PATH [30PIXEL]/N.jpg`` (their region label).

Coordinates: CEMP's x is the image **row** and y the **column** (numpy ``image[x, y]``), as
the RRT* paths in ``PATH [2PIXEL]`` show; in sandreg's frame a CEMP goal is the pixel centre
``(y + 0.5, x + 0.5)``.

Conversion to a :class:`~sandreg.data.sample.Sample` of ``size`` x ``size`` (256): the map is
*resized* into the network frame of :class:`sandreg.maps.netframe.NetworkFrame` (the longer
side to ``size``, nearest neighbour when enlarging as for CEMP's 201 px maps; a non-square map
is padded with obstacles), and goal coordinates are scaled with it.  Resizing, not padding,
because the network is trained on maps that fill the frame; a 201 px map padded to 256 would
carry a 55 px black border that no generated map has.  Exact lengths and regions are
recomputed with the oracle on the resized map (``length``, in sample pixels); the exact
length on the original map is kept as ``source_length`` and the authors' RRT* cost as
``reference_cost`` (both in original pixels).
"""

from __future__ import annotations

import logging
import math
import os
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray
from PIL import Image, UnidentifiedImageError
from scipy import ndimage

from sandreg.data.sample import DEFAULT_BAND_PX, Sample
from sandreg.data.store import DataError
from sandreg.geometry.discs import band_mask
from sandreg.geometry.oracle import VisibilityGraph
from sandreg.maps.netframe import resize_to_network

log = logging.getLogger(__name__)

MAP_DIR = "MAP [BINARY]"
COORD_DIR = "COORDINATE [TARGET&GOAL]"
COST_DIR = "PATH [COST]"
LABEL_DIR = "PATH [30PIXEL]"
THRESHOLD = 128


class UnreachableCase(DataError):
    """A CEMP case whose goals lie in different free components under sandreg's rules."""


@dataclass(frozen=True)
class CempCase:
    """One CEMP case in its original frame."""

    case: int
    occupied: NDArray[np.bool_]
    start: NDArray[np.float64]
    goal: NDArray[np.float64]
    rrt_cost: float


class CempSplit:
    """A CEMP split folder (``TRAIN``, ``TEST/SEEN``, ...), any number of cases, any map size."""

    def __init__(self, folder: str | os.PathLike[str]) -> None:
        self.folder = Path(folder)
        if not self.folder.is_dir():
            raise DataError(f"CEMP split folder not found: {self.folder}")
        for sub in (MAP_DIR, COORD_DIR, COST_DIR):
            if not (self.folder / sub).is_dir():
                raise DataError(
                    f"CEMP split folder {self.folder} lacks the folder {sub!r} "
                    f"(expected {MAP_DIR!r}, {COORD_DIR!r}, {COST_DIR!r})"
                )
        cases = []
        for p in (self.folder / MAP_DIR).iterdir():
            if p.suffix.lower() == ".jpg" and p.stem.isdigit():
                cases.append(int(p.stem))
        if not cases:
            raise DataError(f"CEMP split folder {self.folder}: no maps in {MAP_DIR!r}")
        self.cases = sorted(cases)

    def __len__(self) -> int:
        return len(self.cases)

    def _file(self, sub: str, case: int, suffix: str) -> Path:
        p = self.folder / sub / f"{case}{suffix}"
        if not p.is_file():
            raise DataError(f"CEMP case {case}: missing file {p}")
        return p

    def read(self, case: int) -> CempCase:
        """Read case ``case`` (its file number) in the original frame."""
        map_path = self._file(MAP_DIR, case, ".jpg")
        try:
            with Image.open(map_path) as im:
                grey = np.asarray(im.convert("L"))
        except (UnidentifiedImageError, OSError) as exc:
            raise DataError(f"CEMP case {case}: cannot read {map_path}: {exc}") from None
        coord_path = self._file(COORD_DIR, case, ".txt")
        cost_path = self._file(COST_DIR, case, ".txt")
        try:
            x1, y1, x2, y2 = (float(v) for v in coord_path.read_text().split())
        except ValueError:
            raise DataError(f"CEMP case {case}: {coord_path} must hold four numbers") from None
        h, w = grey.shape
        for row, col in ((x1, y1), (x2, y2)):
            if not (math.isfinite(row) and math.isfinite(col) and 0 <= row < h and 0 <= col < w):
                raise DataError(
                    f"CEMP case {case}: {coord_path}: ({row:g}, {col:g}) is not a pixel of the "
                    f"{w}x{h} map (x1 y1 x2 y2 are row and column indices)"
                )
        try:
            cost = float(cost_path.read_text().split()[0])
        except (ValueError, IndexError):
            raise DataError(f"CEMP case {case}: {cost_path} must hold a number") from None
        return CempCase(
            case=case,
            occupied=grey < THRESHOLD,
            start=np.array([y1 + 0.5, x1 + 0.5]),
            goal=np.array([y2 + 0.5, x2 + 0.5]),
            rrt_cost=cost,
        )

    def label(self, case: int) -> NDArray[np.bool_] | None:
        """The authors' 30 px region label in the original frame, if present."""
        p = self.folder / LABEL_DIR / f"{case}.jpg"
        if not p.is_file():
            return None
        with Image.open(p) as im:
            return np.asarray(im.convert("L")) >= THRESHOLD

    def sample(self, case: int, *, size: int = 256, band_px: float = DEFAULT_BAND_PX) -> Sample:
        """Case ``case`` as a ``size`` x ``size`` sample with exact labels."""
        c = self.read(case)
        return to_sample(c, size=size, band_px=band_px)

    def samples(self, *, size: int = 256, band_px: float = DEFAULT_BAND_PX) -> Iterator[Sample]:
        for case in self.cases:
            yield self.sample(case, size=size, band_px=band_px)


def _nearest_free_centre(occ: NDArray[np.bool_], p: NDArray[np.float64]) -> NDArray[np.float64]:
    """``p`` itself when it lies in a free pixel, else the nearest free pixel centre."""
    c, r = int(p[0]), int(p[1])
    if 0 <= r < occ.shape[0] and 0 <= c < occ.shape[1] and not occ[r, c]:
        return p
    _, (rr, cc) = ndimage.distance_transform_edt(occ, return_indices=True)
    r2, c2 = (
        int(rr[min(max(r, 0), occ.shape[0] - 1), min(max(c, 0), occ.shape[1] - 1)]),
        int(cc[min(max(r, 0), occ.shape[0] - 1), min(max(c, 0), occ.shape[1] - 1)]),
    )
    return np.array([c2 + 0.5, r2 + 0.5])


def to_sample(c: CempCase, *, size: int = 256, band_px: float = DEFAULT_BAND_PX) -> Sample:
    """Convert a CEMP case to a sample (see the module docstring)."""
    src = VisibilityGraph.build(c.occupied).shortest_paths(np.stack([c.start, c.goal]))
    source_length = float(src.lengths[0, 1])
    if not np.isfinite(source_length):
        labels8, _ = ndimage.label(~c.occupied, structure=np.ones((3, 3)))
        r0, c0 = int(c.start[1]), int(c.start[0])
        r1, c1 = int(c.goal[1]), int(c.goal[0])
        how = (
            "they meet only through points where obstacle pixels touch diagonally, "
            "which sandreg's collision rules forbid"
            if labels8[r0, c0] == labels8[r1, c1] > 0
            else "not even 8-connected"
        )
        raise UnreachableCase(f"CEMP case {c.case}: the goals are not connected: {how}")
    occ, scale = resize_to_network(c.occupied, size)
    start = _nearest_free_centre(occ, c.start * scale)
    goal = _nearest_free_centre(occ, c.goal * scale)
    sp = VisibilityGraph.build(occ).shortest_paths(np.stack([start, goal]))
    length = float(sp.lengths[0, 1])
    if not np.isfinite(length):
        raise UnreachableCase(f"CEMP case {c.case}: goals disconnected after resizing to {size}")
    path = sp.path(0, 1)
    return Sample(
        occupied=occ,
        start=start,
        goal=goal,
        region=band_mask(occ.shape, path, band_px),
        length=length,
        path=path,
        family="cemp",
        seed=-1,
        case=c.case,
        scale=scale,
        source_length=source_length,
        reference_cost=c.rrt_cost,
    )
