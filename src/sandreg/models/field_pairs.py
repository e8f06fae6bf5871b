"""Pair predictions from learned distance fields: one network pass per goal.

A field network (:class:`sandreg.models.field.FieldNet`) gives, for goal ``i``, the
predicted shortest-path distance ``f_i(x)`` to every pixel ``x``.  For a pair ``(i, j)``:

* the **length** is ``d_ij = (f_i(g_j) + f_j(g_i)) / 2`` (the two fields' readings agree
  when the fields are right; :attr:`FieldPrediction.disagreement` keeps their gap);
* the **promising region** is the geodesic band ``{x : f_i(x) + f_j(x) <= d_ij + w}`` with
  slack ``w = band_rel * d_ij + band_px``: the points through which a path at most ``w``
  longer than the predicted one passes.  It holds the goals, and it is joined whenever the
  fields are right to within ``w / 2`` along the shortest path.  Where the fields are
  further off than that, the band is cut at a door or a turn; so by default (``join``) the
  band's level is raised, for that pair only, to the same slack above the lowest level
  ``t`` at which the band joins the goals, ``t (1 + band_rel) + band_px``
  (:class:`sandreg.geometry.regions.BandLevels`): every band then joins its goals whenever
  the map does.  (Such fields are off along the shortest path, so its band gets the slack
  again above the route they favour: ``t + band_px`` alone left the shortest path outside
  more often, for lower length errors at the cost of somewhat wider bands:
  docs/experiments/2026-12-14-field-band-slack.md.)

The lengths returned are the fields' readings ``d_ij`` (raised to the straight line); as
for the S&Reg network, a planner may measure real paths kept to the regions instead
(:mod:`sandreg.planners.lengths`).  M goals cost M network passes instead of M(M-1)/2.

Torch-free: a backend (:mod:`sandreg.models.backends`) supplies the batch forward pass.
"""

from __future__ import annotations

import math
import time
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from sandreg.data.sample import Sample
from sandreg.geometry.discs import GOAL_RADIUS_PX, disc_window
from sandreg.geometry.regions import BandLevels, band_masks
from sandreg.maps.netframe import NetworkFrame
from sandreg.maps.occupancy import OccupancyMap
from sandreg.models.pairs import network_prediction, pairs_array
from sandreg.prediction import PairPrediction

BAND_REL = 0.1
"""Default relative slack of the geodesic band (a share of the predicted length)."""
BAND_PX = 12.0
"""Default absolute slack of the geodesic band, in network pixels (of 256)."""


class FieldPairPredictor:
    """A :class:`~sandreg.prediction.PairPredictor` for a distance-field network, on a
    backend.

    Args:
        backend: what runs the network's graph (:mod:`sandreg.models.backends`):
            ``(B, 2, S, S)`` uint8 inputs (:func:`sandreg.encoding.render_field_input`) ->
            ``field`` ``(B, 1, R, R)`` normalised by the input's diagonal ``S * sqrt(2)``
            (any square resolution ``R`` dividing ``S``).
        batch_size: goals per forward pass.
        band_rel, band_px: the band's slack (module docstring).
        join: raise a band that does not join its goals to the slack above its lowest
            joining level (module docstring); False keeps every band at the fixed slack.
    """

    kind = "field"

    def __init__(
        self,
        backend: Any,
        *,
        batch_size: int = 8,
        band_rel: float = BAND_REL,
        band_px: float = BAND_PX,
        join: bool = True,
    ) -> None:
        if batch_size < 1:
            raise ValueError(f"batch_size must be >= 1, got {batch_size}")
        if not (band_rel >= 0 and band_px >= 0 and math.isfinite(band_rel + band_px)):
            raise ValueError(f"band_rel and band_px must be >= 0, got {band_rel}, {band_px}")
        self.backend = backend
        self.input_size = int(backend.input_size)
        self.batch_size = int(batch_size)
        self.band_rel, self.band_px = float(band_rel), float(band_px)
        self.join = bool(join)

    @property
    def name(self) -> str:
        """The runtime the network runs in (``openvino``, ``onnx``, ``torch``)."""
        return str(self.backend.name)

    def forward_fields(self, x: NDArray[np.uint8]) -> NDArray[np.float32]:
        """Fields ``(B, R, R)`` (normalised) for drawn ``(B, 2, S, S)`` inputs."""
        return np.array(self.backend.forward(x)["field"][:, 0], dtype=np.float32)

    def _batches(self, n: int) -> Iterator[tuple[int, int]]:
        for i in range(0, n, self.batch_size):
            yield i, min(n, i + self.batch_size)

    def fields(
        self, net_occupied: NDArray[np.bool_], goals: NDArray[np.float64]
    ) -> NDArray[np.float32]:
        """``(G, R, R)`` predicted distances (network pixels) from each of ``goals``
        ``(G, 2)`` (network-frame points) on the network-frame map ``net_occupied``."""
        return self._fields([net_occupied] * len(goals), goals)

    def _fields(
        self, maps: Sequence[NDArray[np.bool_]], goals: NDArray[np.float64]
    ) -> NDArray[np.float32]:
        """As :meth:`fields`, goal ``g`` on map ``maps[g]`` (a map repeated is drawn once)."""
        size = self.input_size
        out: NDArray[np.float32] | None = None
        buf = np.zeros((min(self.batch_size, max(len(goals), 1)), 2, size, size), np.uint8)
        drawn: list[int | None] = [None] * len(buf)
        for i, j in self._batches(len(goals)):
            for b in range(j - i):
                if drawn[b] is None or maps[i + b] is not maps[drawn[b]]:  # type: ignore[index]
                    buf[b, 0] = np.where(maps[i + b], 0, 255)
                drawn[b] = i + b
                buf[b, 1] = 0
                rs, cs, disc = disc_window((size, size), goals[i + b], GOAL_RADIUS_PX)
                buf[b, 1, rs, cs][disc] = 255
            f = self.forward_fields(buf[: j - i])
            if out is None:
                out = np.empty((len(goals), *f.shape[-2:]), np.float32)
            out[i:j] = f
        if out is None:
            return np.empty((0, size, size), np.float32)
        return out * np.float32(size * math.sqrt(2.0))

    def predict_samples(
        self, samples: Sequence[Sample]
    ) -> tuple[NDArray[np.float32], NDArray[np.float64]]:
        """Regions ``(N, S, S)`` (0 or 1) and field lengths ``(N,)`` (input pixels) for
        samples drawn at the network's size (``sandreg evaluate``): two passes a sample."""
        maps = [s.occupied for s in samples for _ in (0, 1)]
        goals = np.array([g for s in samples for g in (s.start, s.goal)], np.float64)
        if len(goals) == 0:
            return np.empty((0, self.input_size, self.input_size), np.float32), np.zeros(0)
        fields = self._fields(maps, goals)
        n = len(samples)
        ia, ib = np.arange(n) * 2, np.arange(n) * 2 + 1
        cell = self.input_size / fields.shape[-1]
        d_ab = _sample(fields, ia, goals[ib], cell)
        d_ba = _sample(fields, ib, goals[ia], cell)
        lengths = (d_ab + d_ba) / 2.0
        f = self.input_size // fields.shape[-1]
        regions = np.empty((n, self.input_size, self.input_size), np.float32)
        one_a, one_b = np.zeros(1, np.intp), np.ones(1, np.intp)
        for k in range(n):
            levels = BandLevels(samples[k].occupied) if self.join else None
            pair = slice(2 * k, 2 * k + 2)
            band = self._bands(fields[pair], goals[pair], one_a, one_b, lengths[k : k + 1], levels)
            regions[k] = np.repeat(np.repeat(band[0], f, axis=0), f, axis=1) if f > 1 else band[0]
            regions[k] /= 255
        return regions, lengths

    def _bands(
        self,
        fields: NDArray[np.float32],
        points: NDArray[np.float64],
        ia: NDArray[np.intp],
        ib: NDArray[np.intp],
        lengths: NDArray[np.float64],
        levels: BandLevels | None,
    ) -> NDArray[np.uint8]:
        """The geodesic bands (uint8, 255 inside) of the pairs ``(ia[p], ib[p])`` of
        ``fields``, whose goals are the network-frame ``points`` (module docstring);
        ``levels`` on the network frame's map joins them (None: the fixed slack)."""
        level = lengths * (1.0 + self.band_rel) + self.band_px
        if levels is not None:
            # (a joining level up to the fixed one less band_px keeps the fixed one: -inf)
            floors = level - self.band_px
            lowest = levels.pair_levels(fields, points, ia, ib, floors=floors)
            raised = lowest * (1.0 + self.band_rel) + self.band_px
            level = np.where(np.isfinite(raised) & (raised > level), raised, level)
        return band_masks(fields, ia, ib, level)

    def predict_pairs(self, occupancy: OccupancyMap, pairs: NDArray[np.float64]) -> PairPrediction:
        """Lengths (map pixels) and regions (map grid) for ``(K, 2, 2)`` goal pairs, from one
        field per distinct goal."""
        pts = pairs_array(pairs)
        t0 = time.perf_counter()
        size = self.input_size
        frame = NetworkFrame.fit(occupancy.shape, size)
        net_occ = frame.occupancy_to_net(occupancy.occupied)
        net_pts = frame.points_to_net(pts)
        goals, inverse = np.unique(net_pts.reshape(-1, 2), axis=0, return_inverse=True)
        inverse = inverse.reshape(-1, 2)
        t1 = time.perf_counter()
        fields = self.fields(net_occ, goals)
        t2 = time.perf_counter()
        res = fields.shape[-1] if len(fields) else size
        cell = size / res
        ia, ib = inverse[:, 0], inverse[:, 1]
        d_ab = _sample(fields, ia, net_pts[:, 1], cell)
        d_ba = _sample(fields, ib, net_pts[:, 0], cell)
        lengths = (d_ab + d_ba) / 2.0
        levels = BandLevels(net_occ) if self.join else None
        regions = self._bands(fields, goals, ia, ib, lengths, levels)
        t3 = time.perf_counter()
        timings = {"render": t1 - t0, "inference": t2 - t1, "regions": t3 - t2}
        pred = network_prediction(occupancy, frame, net_pts, regions, lengths, timings)
        return FieldPrediction(
            lengths=pred.lengths,
            regions=pred.regions,
            timings=pred.timings,
            frame=frame,
            disagreement=frame.lengths_to_map(np.abs(d_ab - d_ba)),
            passes=len(goals),
        )


@dataclass(frozen=True)
class FieldPrediction(PairPrediction):
    """A :class:`~sandreg.prediction.PairPrediction` with, per pair, the gap
    between its two fields' readings (map pixels; a confidence signal) and the number of
    network passes made."""

    disagreement: NDArray[np.float64] | None = None
    passes: int = 0


def _sample(
    fields: NDArray[np.float32], which: NDArray[np.intp], pts: NDArray[np.float64], cell: float
) -> NDArray[np.float64]:
    """``fields[which[k]]`` read bilinearly at network-frame points ``pts[k]`` (cell centres
    at ``(c + 0.5) * cell``)."""
    if len(pts) == 0:
        return np.zeros(0)
    res = fields.shape[-1]
    u = np.clip(pts[:, 0] / cell - 0.5, 0.0, res - 1.0)
    v = np.clip(pts[:, 1] / cell - 0.5, 0.0, res - 1.0)
    c0, r0 = np.floor(u).astype(np.intp), np.floor(v).astype(np.intp)
    c1, r1 = np.minimum(c0 + 1, res - 1), np.minimum(r0 + 1, res - 1)
    fu, fv = u - c0, v - r0
    f = fields
    top = f[which, r0, c0] * (1 - fu) + f[which, r0, c1] * fu
    bottom = f[which, r1, c0] * (1 - fu) + f[which, r1, c1] * fu
    out: NDArray[np.float64] = top * (1 - fv) + bottom * fv
    return out
