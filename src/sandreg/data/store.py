"""The on-disk dataset format: compressed ``.npz`` shards plus a JSON manifest.

Layout of a dataset folder::

    manifest.json          format, generator version and parameters, seed, shards, splits
    shard-00000.npz        samples [0, shard_size), then shard-00001.npz, ...

Each shard holds, for its N samples (H x W maps; bit arrays packed along the last axis
with ``numpy.packbits``):

| field | dtype, shape | meaning |
|---|---|---|
| ``occupied`` | uint8 (N, H, ceil(W/8)) | the map, True = occupied |
| ``region`` | uint8 (N, H, ceil(W/8)) | the region label |
| ``start``, ``goal`` | float64 (N, 2) | red and blue goal ``(x, y)`` in pixels |
| ``length`` | float64 (N,) | exact shortest-path length (sample pixels) |
| ``source_length`` | float64 (N,) | exact length on the source map (source pixels) |
| ``reference_cost`` | float64 (N,) | an external planner's cost (CEMP's RRT*), else NaN |
| ``scale`` | float64 (N,) | sample pixels per source pixel |
| ``seed``, ``case`` | int64 (N,) | generator seed (-1 external), sample index / CEMP number |
| ``family`` | str (N,) | map family or ``cemp/<category>`` |
| ``path_points`` | float64 (P, 2) | all exact paths, concatenated |
| ``path_offsets`` | int64 (N + 1,) | sample k's path is ``path_points[off[k]:off[k+1]]`` |
| ``shape`` | int64 (2,) | ``(H, W)`` |
| ``span`` | int64 (2,) | ``(first, count)``: the source positions this shard covers |
| ``skipped`` | int64 (K,) | source cases skipped (CEMP cases whose goals are not connected) |
| ``field`` | float16 (N, H, W) | optional: distances from ``start`` (``sandreg data fields``) |

The manifest lists every shard with its sample range and SHA-256; readers check it.
Shards are written atomically and depend only on (seed, parameters, shard index), so the same
seed gives byte-identical shards and an interrupted generation resumes where it stopped.
Splits (6:2:2) are by **map identity**: a sample's split is ``map_key % 10`` (0-5 train,
6-7 val, 8-9 test), where ``map_key`` is the first 8 bytes (little-endian) of the SHA-256 of
the map's shape and packed bits (:func:`map_key`). Samples drawn on the same map (CEMP reuses
its maps across cases) always share a split, and a sample's split depends on nothing but its
map, so it does not move when other samples are added, removed or skipped.
"""

from __future__ import annotations

import hashlib
import json
import os
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from sandreg._atomic import atomic_path
from sandreg._files import sha256_file
from sandreg._killpoint import kill_point
from sandreg.data.sample import Sample
from sandreg.errors import SandregError

FORMAT = "sandreg.dataset/1"
MANIFEST = "manifest.json"
SPLITS = ("train", "val", "test")
SPLIT_RULE = "map identity: sha256(map)[:8] little-endian % 10: 0-5 train, 6-7 val, 8-9 test"
SPLIT_CODES = {"train": 0, "val": 1, "test": 2}


class DataError(SandregError):
    """A dataset folder or file is missing, corrupt or inconsistent."""


def map_key(packed: NDArray[np.uint8], shape: tuple[int, int]) -> int:
    """The identity of one map: SHA-256 of its ``(H, W)`` and its packed bits, first 8 bytes."""
    h = hashlib.sha256(np.asarray(shape, dtype="<i8").tobytes())
    h.update(np.ascontiguousarray(packed, dtype=np.uint8).tobytes())
    return int.from_bytes(h.digest()[:8], "little")


def split_of_key(key: int) -> str:
    """The split of a map with identity ``key``: ``key % 10`` 0-5 train, 6-7 val, 8-9 test."""
    r = int(key) % 10
    return "train" if r < 6 else ("val" if r < 8 else "test")


def split_codes(packed: NDArray[np.uint8], shape: tuple[int, int]) -> NDArray[np.int8]:
    """:data:`SPLIT_CODES` of every map of a packed ``(N, H, ceil(W/8))`` stack."""
    return np.array([SPLIT_CODES[split_of_key(map_key(m, shape))] for m in packed], dtype=np.int8)


def _check_split(split: str) -> None:
    if split not in SPLITS:
        raise ValueError(f"unknown split {split!r}; choose from {', '.join(SPLITS)}")


def shard_name(i: int) -> str:
    return f"shard-{i:05d}.npz"


def encode_shard(samples: Sequence[Sample]) -> dict[str, NDArray[Any]]:
    if not samples:
        raise ValueError("a shard needs at least one sample")
    shape = samples[0].occupied.shape
    for s in samples:
        if s.occupied.shape != shape:
            raise ValueError("all samples of a shard must share one map size")
    offsets = np.cumsum([0] + [len(s.path) for s in samples]).astype(np.int64)
    with_field = [s.distance_field is not None for s in samples]
    if any(with_field) and not all(with_field):
        raise ValueError("either every sample of a shard has a field or none has")
    extra: dict[str, NDArray[Any]] = {}
    if all(with_field):
        extra["field"] = np.stack([np.asarray(s.distance_field) for s in samples]).astype(
            np.float16
        )
    return {
        **extra,
        "occupied": np.packbits(np.stack([s.occupied for s in samples]), axis=-1),
        "region": np.packbits(np.stack([s.region for s in samples]), axis=-1),
        "start": np.stack([s.start for s in samples]).astype(np.float64),
        "goal": np.stack([s.goal for s in samples]).astype(np.float64),
        "length": np.array([s.length for s in samples], dtype=np.float64),
        "source_length": np.array([s.source_length for s in samples], dtype=np.float64),
        "reference_cost": np.array([s.reference_cost for s in samples], dtype=np.float64),
        "scale": np.array([s.scale for s in samples], dtype=np.float64),
        "seed": np.array([s.seed for s in samples], dtype=np.int64),
        "case": np.array([s.case for s in samples], dtype=np.int64),
        "family": np.array([s.family for s in samples], dtype="<U32"),
        "path_points": np.vstack([s.path for s in samples]).astype(np.float64),
        "path_offsets": offsets,
        "shape": np.array(shape, dtype=np.int64),
    }


def write_shard(
    path: Path,
    samples: Sequence[Sample],
    span: tuple[int, int] | None = None,
    skipped: Sequence[int] = (),
) -> str:
    """Write one shard atomically; returns its SHA-256.

    ``span`` = (first, count) records which source positions the shard covers (its samples
    may be fewer when source cases were skipped).
    """
    arrays = encode_shard(samples)
    arrays["span"] = np.array(span if span is not None else (0, len(samples)), dtype=np.int64)
    arrays["skipped"] = np.array(list(skipped), dtype=np.int64)
    with atomic_path(path, suffix=".npz") as tmp:
        with open(tmp, "wb") as fh:
            np.savez_compressed(fh, **arrays)  # type: ignore[arg-type]  # fixed zip timestamps
        digest = sha256_file(tmp)
        kill_point("shard-temp")
    return digest


class Shard:
    """The decoded arrays of one shard."""

    def __init__(self, path: Path, arrays: dict[str, NDArray[Any]]) -> None:
        self.path = path
        self.a = arrays
        self.shape = (int(arrays["shape"][0]), int(arrays["shape"][1]))
        span = arrays.get("span")
        self.span = (int(span[0]), int(span[1])) if span is not None else (0, len(self))

    @classmethod
    def load(cls, path: Path, sha256: str | None = None) -> Shard:
        if not path.is_file():
            raise DataError(f"dataset shard missing: {path}")
        if sha256 is not None and sha256_file(path) != sha256:
            raise DataError(f"dataset shard is corrupted (checksum mismatch): {path}")
        try:  # reads every member whole, so zip's CRC-32 checks all of the data
            with np.load(path, allow_pickle=False) as z:
                arrays = {k: z[k] for k in z.files}
        except Exception as exc:  # BadZipFile, zlib.error, EOFError, ValueError, OSError...
            first = (str(exc).strip().splitlines() or [""])[0][:160]
            raise DataError(
                f"dataset shard is corrupted: {path}: {type(exc).__name__}: {first}"
            ) from None
        missing = {
            "occupied",
            "region",
            "start",
            "goal",
            "length",
            "path_points",
            "path_offsets",
            "shape",
        } - set(arrays)
        if missing:
            raise DataError(f"dataset shard {path} lacks fields: {', '.join(sorted(missing))}")
        return cls(path, arrays)

    def __len__(self) -> int:
        return len(self.a["length"])

    def unpack(self, field: str, k: int) -> NDArray[np.bool_]:
        h, w = self.shape
        return np.unpackbits(self.a[field][k], axis=-1, count=w).astype(bool).reshape(h, w)

    def sample(self, k: int) -> Sample:
        a = self.a
        off = a["path_offsets"]
        return Sample(
            occupied=self.unpack("occupied", k),
            start=a["start"][k].copy(),
            goal=a["goal"][k].copy(),
            region=self.unpack("region", k),
            length=float(a["length"][k]),
            path=a["path_points"][off[k] : off[k + 1]].copy(),
            family=str(a["family"][k]),
            seed=int(a["seed"][k]),
            case=int(a["case"][k]),
            scale=float(a["scale"][k]),
            source_length=float(a["source_length"][k]),
            reference_cost=float(a["reference_cost"][k]),
            distance_field=a["field"][k].astype(np.float32) if "field" in a else None,
        )


def read_manifest(root: Path) -> dict[str, Any]:
    path = root / MANIFEST
    if not root.is_dir():
        raise DataError(f"dataset folder not found: {root}")
    if not path.is_file():
        raise DataError(f"not a sandreg dataset (no {MANIFEST}): {root}")
    try:
        doc = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise DataError(f"dataset manifest is corrupted: {path}: {exc}") from None
    if not isinstance(doc, dict) or doc.get("format") != FORMAT:
        raise DataError(f"{path} is not a {FORMAT} manifest")
    return doc


def write_manifest(root: Path, doc: dict[str, Any]) -> None:
    with atomic_path(root / MANIFEST, suffix=".json") as tmp:
        tmp.write_text(json.dumps(doc, indent=1, sort_keys=False) + "\n")


def manifest_checksum(doc: dict[str, Any]) -> str:
    """A digest of a dataset's identity: parameters and shard checksums."""
    key = json.dumps(
        {
            "params": doc.get("params"),
            "seed": doc.get("seed"),
            "shards": [s["sha256"] for s in doc.get("shards", [])],
        },
        sort_keys=True,
    )
    return hashlib.sha256(key.encode()).hexdigest()


def _count(v: object) -> bool:
    return isinstance(v, int) and not isinstance(v, bool) and v >= 0


def _manifest_problem(doc: dict[str, Any]) -> str:
    """What is wrong with a complete manifest's structure (hand-edited ones), or ''."""
    if not _count(doc.get("n")):
        return f"'n' must be a count, got {doc.get('n')!r}"
    shards = doc.get("shards")
    if not isinstance(shards, list):
        return "'shards' must be a list"
    first = 0
    for k, info in enumerate(shards):
        if not isinstance(info, dict):
            return f"shard {k} must be an object"
        if not isinstance(info.get("file"), str) or not isinstance(info.get("sha256"), str):
            return f"shard {k} needs a 'file' and a 'sha256' string"
        if "/" in info["file"] or info["file"].startswith("."):
            return f"shard {k}: {info['file']!r} is not a file of the dataset folder"
        if not _count(info.get("count")) or info.get("first") != first:
            return f"shard {k}: 'count' and 'first' do not add up"
        first += info["count"]
    if first != doc["n"]:
        return f"the shards hold {first} samples, 'n' says {doc['n']}"
    return ""


@dataclass
class Dataset:
    """Read access to a dataset folder: ``len``, indexing, splits, verification.

    Example:
        >>> ds = Dataset.open("data/train16k")       # doctest: +SKIP
        >>> s = ds[0]; s.image().shape, s.length      # doctest: +SKIP
    """

    root: Path
    manifest: dict[str, Any]

    def __post_init__(self) -> None:
        self._cache: dict[int, Shard] = {}
        shards = self.manifest["shards"]
        self._firsts = np.array([s["first"] for s in shards], dtype=np.int64)
        self._splits: NDArray[np.int8] | None = None

    @classmethod
    def open(cls, root: str | os.PathLike[str]) -> Dataset:
        r = Path(root)
        doc = read_manifest(r)
        if doc.get("status") != "complete":
            raise DataError(f"dataset {r} is incomplete; rerun `sandreg data generate` on it")
        problem = _manifest_problem(doc)
        if problem:
            raise DataError(f"dataset manifest is corrupted: {r / 'manifest.json'}: {problem}")
        return cls(r, doc)

    @property
    def checksum(self) -> str:
        return manifest_checksum(self.manifest)

    def __len__(self) -> int:
        return int(self.manifest["n"])

    def shard(self, i: int) -> Shard:
        if i not in self._cache:
            info = self.manifest["shards"][i]
            shard = Shard.load(self.root / info["file"], info["sha256"])
            if len(shard) != info["count"]:
                raise DataError(
                    f"dataset shard {shard.path} holds {len(shard)} samples, "
                    f"the manifest says {info['count']}"
                )
            if len(self._cache) >= 4:
                self._cache.pop(next(iter(self._cache)))
            self._cache[i] = shard
        return self._cache[i]

    def locate(self, index: int) -> tuple[int, int]:
        if not 0 <= index < len(self):
            raise IndexError(f"sample {index} out of range 0..{len(self) - 1}")
        i = int(np.searchsorted(self._firsts, index, side="right") - 1)
        return i, index - int(self._firsts[i])

    def __getitem__(self, index: int) -> Sample:
        i, k = self.locate(int(index))
        return self.shard(i).sample(k)

    def __iter__(self) -> Iterator[Sample]:
        for i in range(len(self.manifest["shards"])):
            shard = self.shard(i)
            for k in range(len(shard)):
                yield shard.sample(k)

    def split_codes(self) -> NDArray[np.int8]:
        """Every sample's split as a :data:`SPLIT_CODES` value (by map identity; cached)."""
        if self._splits is None:
            codes = []
            for i in range(len(self.manifest["shards"])):
                shard = self.shard(i)
                codes.append(split_codes(shard.a["occupied"], shard.shape))
            self._splits = np.concatenate(codes) if codes else np.zeros(0, np.int8)
        return self._splits

    def split(self, name: str) -> NDArray[np.int64]:
        """Sample indices of ``train``, ``val`` or ``test`` (by map identity, see the module)."""
        _check_split(name)
        return np.flatnonzero(self.split_codes() == SPLIT_CODES[name]).astype(np.int64)

    def verify(self) -> None:
        """Check every shard against the manifest's checksums (raises DataError)."""
        for info in self.manifest["shards"]:
            path = self.root / info["file"]
            if not path.is_file():
                raise DataError(f"dataset shard missing: {path}")
            if sha256_file(path) != info["sha256"]:
                raise DataError(f"dataset shard is corrupted (checksum mismatch): {path}")

    def arrays(self, fields: Sequence[str]) -> dict[str, NDArray[Any]]:
        """Concatenate the named per-sample fields over all shards (loads every shard)."""
        out: dict[str, list[NDArray[Any]]] = {f: [] for f in fields}
        for i in range(len(self.manifest["shards"])):
            shard = self.shard(i)
            for f in fields:
                out[f].append(shard.a[f])
        return {f: np.concatenate(v) for f, v in out.items()}
