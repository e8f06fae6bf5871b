"""The network's frame: a map of any size and aspect seen as the network's square input.

A learned model sees maps at a fixed ``size`` x ``size`` (256).  :class:`NetworkFrame` is the one
place where a map, its points, lengths and per-pixel outputs move between the map's pixel
frame and the network's; the data importer, the network's predictors and the planners all
call it.

The rule: the map's longer side is scaled to ``size`` (scale ``s = size / max(H, W)`` network
pixels per map pixel), the content sits in the top-left corner, and the rest of a non-square
map is padded with obstacles.  Points scale by ``s`` (the frames share their origin), lengths
by ``1 / s`` on the way back.

Resampling the occupancy grid:

* **Enlarging** (``s >= 1``, e.g. CEMP's 201 px maps): nearest neighbour on pixel centres.
* **Shrinking** (``s < 1``): a network pixel is occupied when *any* map pixel it overlaps is
  occupied (max pooling over exact pixel footprints).  Thin walls, which most real maps are
  made of, therefore always survive; the price is that a gap narrower than about
  ``1 / s + 1`` map pixels closes in the network's view.  The planner still plans at full
  resolution and falls back when a predicted region misses such a gap.

Regions (network-frame probabilities) come back to the map's grid by nearest-neighbour
sampling at map pixel centres.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray


@dataclass(frozen=True)
class NetworkFrame:
    """The placement of a ``(H, W)`` map in a ``size`` x ``size`` network input.

    Attributes:
        map_shape: ``(H, W)`` of the map.
        size: the network's side in pixels.
        scale: network pixels per map pixel.
        content_shape: ``(h, w)`` of the map's content inside the network frame.
    """

    map_shape: tuple[int, int]
    size: int
    scale: float
    content_shape: tuple[int, int]

    @classmethod
    def fit(cls, map_shape: tuple[int, int], size: int = 256) -> NetworkFrame:
        """The frame that fits a map of ``map_shape`` into ``size`` x ``size``."""
        h, w = (int(v) for v in map_shape)
        if h < 1 or w < 1 or size < 1:
            raise ValueError(f"cannot fit a map of shape {map_shape} into size {size}")
        scale = size / max(h, w)

        def side(n: int) -> int:
            # enlarging: rounded (as CEMP's import always did); shrinking: every map row and
            # column must fall under some network pixel, so round up
            v = n * scale
            k = round(v) if scale >= 1.0 else math.ceil(v - 1e-9)
            return min(size, max(1, k))

        return cls((h, w), int(size), scale, (side(h), side(w)))

    @property
    def identity(self) -> bool:
        """True when the map already is the network's frame."""
        return self.map_shape == (self.size, self.size)

    # --- occupancy --------------------------------------------------------------------
    def occupancy_to_net(self, occupied: NDArray[np.bool_]) -> NDArray[np.bool_]:
        """``(H, W)`` bool -> ``(size, size)`` bool, resampled as the module docstring says."""
        occ = np.asarray(occupied, dtype=bool)
        if occ.shape != self.map_shape:
            raise ValueError(f"map shape {occ.shape} differs from the frame's {self.map_shape}")
        if self.identity:
            return occ.copy()
        h, w = self.map_shape
        ch, cw = self.content_shape
        out = np.ones((self.size, self.size), dtype=bool)
        if self.scale >= 1.0:
            rows = np.minimum(((np.arange(ch) + 0.5) / self.scale).astype(int), h - 1)
            cols = np.minimum(((np.arange(cw) + 0.5) / self.scale).astype(int), w - 1)
            out[:ch, :cw] = occ[np.ix_(rows, cols)]
            return out
        # max pooling over footprints: network pixel i covers map [i / s, (i + 1) / s)
        r0, r1 = self._footprints(ch, h)
        c0, c1 = self._footprints(cw, w)
        integral = np.zeros((h + 1, w + 1), dtype=np.int64)
        integral[1:, 1:] = np.cumsum(np.cumsum(occ, axis=0, dtype=np.int64), axis=1)
        count = (
            integral[np.ix_(r1, c1)]
            - integral[np.ix_(r0, c1)]
            - integral[np.ix_(r1, c0)]
            + integral[np.ix_(r0, c0)]
        )
        out[:ch, :cw] = count > 0
        return out

    def _footprints(self, n: int, limit: int) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
        """Half-open map index ranges ``[lo, hi)`` covered by network pixels ``0..n-1``."""
        k = np.arange(n)
        eps = 1e-9  # a footprint that ends exactly on a pixel edge does not touch the next
        lo = np.floor(k / self.scale + eps).astype(np.int64)
        hi = np.ceil((k + 1) / self.scale - eps).astype(np.int64)
        return np.clip(lo, 0, limit - 1), np.clip(np.maximum(hi, lo + 1), 1, limit)

    # --- points and lengths -----------------------------------------------------------
    def points_to_net(self, points: ArrayLike) -> NDArray[np.float64]:
        """``(..., 2)`` map points ``(x, y)`` -> network points."""
        return np.asarray(points, dtype=np.float64) * self.scale

    def points_to_map(self, points: ArrayLike) -> NDArray[np.float64]:
        """``(..., 2)`` network points -> map points."""
        return np.asarray(points, dtype=np.float64) / self.scale

    def lengths_to_map(self, lengths: ArrayLike) -> NDArray[np.float64]:
        """Lengths in network pixels -> map pixels."""
        return np.asarray(lengths, dtype=np.float64) / self.scale

    def lengths_to_net(self, lengths: ArrayLike) -> NDArray[np.float64]:
        return np.asarray(lengths, dtype=np.float64) * self.scale

    # --- per-pixel outputs --------------------------------------------------------------
    def map_pixel_index(self) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
        """Network rows and columns sampled at the map's pixel centres (for :meth:`to_map`)."""
        h, w = self.map_shape
        rows = np.minimum(((np.arange(h) + 0.5) * self.scale).astype(np.int64), self.size - 1)
        cols = np.minimum(((np.arange(w) + 0.5) * self.scale).astype(np.int64), self.size - 1)
        return rows, cols

    def to_map(self, image: NDArray[np.generic]) -> NDArray[np.generic]:
        """A ``(size, size)`` network-frame image -> ``(H, W)`` on the map's grid (nearest)."""
        img = np.asarray(image)
        if img.shape[-2:] != (self.size, self.size):
            raise ValueError(f"expected a ({self.size}, {self.size}) image, got {img.shape}")
        if self.identity:
            return img
        rows, cols = self.map_pixel_index()
        return img[..., rows[:, None], cols[None, :]]


def resize_to_network(occupied: NDArray[np.bool_], size: int) -> tuple[NDArray[np.bool_], float]:
    """The map in the network frame of ``size`` (see :class:`NetworkFrame`) and its scale."""
    occ = np.asarray(occupied, dtype=bool)
    frame = NetworkFrame.fit((occ.shape[0], occ.shape[1]), size)
    return frame.occupancy_to_net(occ), frame.scale
