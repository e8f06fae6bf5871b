"""Torch datasets over sandreg dataset folders (all samples held packed in memory)."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
import torch
from numpy.typing import NDArray

from sandreg.data.store import Dataset
from sandreg.geometry.discs import GOAL_RADIUS_PX


def _disc_offsets(radius: float) -> NDArray[np.int64]:
    r = int(np.ceil(radius)) + 1
    dy, dx = np.mgrid[-r : r + 1, -r : r + 1]
    return np.stack([dy.ravel(), dx.ravel()], axis=1)


def _dataset_paths(ds: Dataset) -> tuple[NDArray[np.float64], NDArray[np.int64]]:
    """Every sample's exact path: points ``(P, 2)`` and offsets ``(N + 1,)`` over all shards."""
    points, offsets, base = [], [np.zeros(1, np.int64)], 0
    for i in range(len(ds.manifest["shards"])):
        a = ds.shard(i).a
        off = a["path_offsets"].astype(np.int64)
        points.append(a["path_points"][off[0] : off[-1]])
        offsets.append(off[1:] - off[0] + base)
        base += int(off[-1] - off[0])
    return np.concatenate(points), np.concatenate(offsets)


def path_pixels(points: NDArray[np.float64], height: int, width: int) -> NDArray[np.float32]:
    """A ``(height, width)`` mask of the pixels a polyline ``(x, y)`` passes through
    (sampled every 1/4 px along each segment)."""
    mask = np.zeros((height, width), np.float32)
    xy = np.asarray(points, np.float64).reshape(-1, 2)
    if len(xy) > 1:
        a, b = xy[:-1], xy[1:]
        steps = np.maximum(np.ceil(np.hypot(*(b - a).T) * 4).astype(np.int64), 1)
        seg = np.repeat(np.arange(len(a)), steps + 1)
        t = np.concatenate([np.linspace(0.0, 1.0, n + 1) for n in steps])
        xy = a[seg] + t[:, None] * (b[seg] - a[seg])
    cols = np.clip(np.floor(xy[:, 0]).astype(np.int64), 0, width - 1)
    rows = np.clip(np.floor(xy[:, 1]).astype(np.int64), 0, height - 1)
    mask[rows, cols] = 1.0
    return mask


def _gather(
    parts: Sequence[tuple[Dataset, NDArray[np.int64]]], names: Sequence[str]
) -> dict[str, NDArray[Any]]:
    """The named per-sample arrays of the samples ``idx`` of each dataset, concatenated, and
    ``index``: each sample's index in its own dataset."""
    got: dict[str, list[NDArray[Any]]] = {n: [] for n in (*names, "index")}
    for ds, idx in parts:
        a = ds.arrays(list(names))
        for n in names:
            got[n].append(a[n][idx])
        got["index"].append(np.asarray(idx))
    return {n: np.concatenate(v) for n, v in got.items()}


def _symmetry(key: tuple[int, int, int], *arrays: NDArray[np.float32]) -> list[NDArray[Any]]:
    """``(C, H, W)`` arrays under one of the 8 symmetries of the square, drawn from ``key``
    (seed, epoch, index), the same one for every array."""
    g = np.random.default_rng(list(key))
    rot, flip = int(g.integers(4)), bool(g.integers(2))
    out = [np.rot90(a, rot, axes=(1, 2)) for a in arrays]
    return [a[:, :, ::-1] for a in out] if flip else out


class _SampleTensors(torch.utils.data.Dataset):
    """What both tensor datasets share: the packed maps, their size, the epoch and seed that
    draw each item's symmetry."""

    def __init__(self, occupied: NDArray[np.uint8], *, augment: bool, seed: int) -> None:
        self.occupied = occupied
        self.width = self.occupied.shape[-1] * 8
        self.height = self.occupied.shape[1]
        self.diagonal = float(np.hypot(self.width, self.height))
        self.augment = augment
        self.seed = seed
        self.epoch = 0

    def set_epoch(self, epoch: int) -> None:
        self.epoch = int(epoch)

    def __len__(self) -> int:
        return len(self.occupied)

    def _augmented(self, k: int, *arrays: NDArray[np.float32]) -> list[NDArray[Any]]:
        """``arrays`` under item ``k``'s symmetry (as they are without ``augment``)."""
        if not self.augment:
            return list(arrays)
        return _symmetry((self.seed, self.epoch, int(k)), *arrays)


class PairTensors(_SampleTensors):
    """Samples from one or more datasets (and index subsets) as network tensors.

    Items are ``(image (3, H, W) float in [0, 1], target (C, H, W) float, length_norm,
    index)``: the target's channel 0 is the region label and, with ``paths``, channel 1 the
    pixels of the exact path (:func:`path_pixels`, for the path recall loss);
    ``length_norm`` is the exact length divided by the map's diagonal.  With ``augment``,
    each item is flipped/rotated by one of the 8 symmetries of the square, drawn from
    ``(seed, epoch, index)`` so that runs (and resumed runs) are reproducible.
    """

    def __init__(
        self,
        parts: Sequence[tuple[Dataset, NDArray[np.int64]]],
        *,
        augment: bool = False,
        seed: int = 0,
        paths: bool = False,
    ) -> None:
        a = _gather(parts, ("occupied", "region", "start", "goal", "length"))
        super().__init__(a["occupied"], augment=augment, seed=seed)
        self.region = a["region"]
        self.start, self.goal, self.length = a["start"], a["goal"], a["length"]
        self.source_index = a["index"]
        self.paths = paths
        if paths:
            pts, offs = [], [np.zeros(1, np.int64)]
            for ds, idx in parts:
                points, offsets = _dataset_paths(ds)
                for k in np.asarray(idx):
                    pts.append(points[offsets[k] : offsets[k + 1]])
                    offs.append(np.array([offs[-1][-1] + len(pts[-1])]))
            self.path_points = np.concatenate(pts) if pts else np.zeros((0, 2))
            self.path_offsets = np.concatenate(offs)
        self._disc = _disc_offsets(GOAL_RADIUS_PX)

    def _image(self, k: int) -> NDArray[np.float32]:
        h, w = self.height, self.width
        occ = np.unpackbits(self.occupied[k], axis=-1, count=w).astype(bool)
        grey = np.where(occ, 0.0, 1.0).astype(np.float32)
        img = np.stack([grey, grey, grey])
        for centre, colour in ((self.start[k], (1.0, 0.0, 0.0)), (self.goal[k], (0.0, 0.0, 1.0))):
            cx, cy = centre
            rows = int(np.floor(cy)) + self._disc[:, 0]
            cols = int(np.floor(cx)) + self._disc[:, 1]
            inside = (rows >= 0) & (rows < h) & (cols >= 0) & (cols < w)
            rows, cols = rows[inside], cols[inside]
            near = np.hypot(cols + 0.5 - cx, rows + 0.5 - cy) <= GOAL_RADIUS_PX
            for ch in range(3):
                img[ch, rows[near], cols[near]] = colour[ch]
        return img

    def __getitem__(self, k: int) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, int]:
        img = self._image(k)
        region = np.unpackbits(self.region[k], axis=-1, count=self.width).astype(np.float32)
        region = region[None]
        if self.paths:
            pts = self.path_points[self.path_offsets[k] : self.path_offsets[k + 1]]
            region = np.stack([region[0], path_pixels(pts, self.height, self.width)])
        img, region = self._augmented(k, img, region)
        return (
            torch.from_numpy(np.ascontiguousarray(img)),
            torch.from_numpy(np.ascontiguousarray(region)),
            torch.tensor(self.length[k] / self.diagonal, dtype=torch.float32),
            int(k),
        )


class FieldTensors(_SampleTensors):
    """Samples with distance fields (``sandreg data fields``) as field-network tensors.

    Items are ``(image (2, H, W) float in [0, 1], target (1, H, W) float, 0, index)``: the
    image is :func:`sandreg.encoding.render_field_input` of the sample's start, the
    target its exact distance field divided by the map's diagonal (``inf`` where the start
    does not reach).  ``augment`` flips/rotates like :class:`PairTensors`.
    """

    def __init__(
        self,
        parts: Sequence[tuple[Dataset, NDArray[np.int64]]],
        *,
        augment: bool = False,
        seed: int = 0,
    ) -> None:
        for ds, _ in parts:
            if "field" not in ds.shard(0).a:
                raise ValueError(
                    f"dataset {ds.root} has no distance fields (make them with "
                    "'sandreg data fields')"
                )
        a = _gather(parts, ("occupied", "field", "start"))
        super().__init__(a["occupied"], augment=augment, seed=seed)
        self.field, self.start = a["field"], a["start"]
        self.source_index = a["index"]

    def __getitem__(self, k: int) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, int]:
        from sandreg.encoding import render_field_input

        occ = np.unpackbits(self.occupied[k], axis=-1, count=self.width).astype(bool)
        img = render_field_input(occ, self.start[k]).astype(np.float32) / np.float32(255.0)
        target = (self.field[k].astype(np.float32) / np.float32(self.diagonal))[None]
        img, target = self._augmented(k, img, target)
        return (
            torch.from_numpy(np.ascontiguousarray(img)),
            torch.from_numpy(np.ascontiguousarray(target)),
            torch.zeros((), dtype=torch.float32),
            int(k),
        )
