"""Generation of labelled samples: a map from a family, a pair of goals, the exact label.

Goal pairs are drawn so that lengths span short to long and detours are well represented:
per map, ``n_candidates`` free points (at least ``GOAL_RADIUS_PX + 1`` px from obstacles) are
drawn and all their exact pairwise lengths computed in one oracle pass; a target length is
drawn uniformly from ``[min_length, max_length]``; among the ``pool`` candidate pairs nearest
to it, a *detour* draw (probability ``detour_share``) takes the pair with the largest
``length / euclidean``, any other draw a uniformly random one.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import numpy as np

from sandreg.data.sample import DEFAULT_BAND_PX, Sample
from sandreg.geometry.discs import GOAL_RADIUS_PX, band_mask
from sandreg.geometry.oracle import VisibilityGraph
from sandreg.maps.families import generate_map, get_family, list_families

GENERATOR_VERSION = "1"


@dataclass(frozen=True)
class GeneratorConfig:
    """Parameters of sample generation (all stored in the dataset manifest)."""

    size: int = 256
    families: tuple[str, ...] = field(default_factory=lambda: tuple(list_families()))
    """The mix (default: every registered family, as ``sandreg data generate``)."""
    family_weights: tuple[float, ...] | None = None
    band_px: float = DEFAULT_BAND_PX
    n_candidates: int = 40
    pool: int = 8
    detour_share: float = 0.5
    min_length: float = 10.0
    max_length: float = 360.0

    def __post_init__(self) -> None:
        if not self.families:
            raise ValueError("at least one map family is needed")
        for f in self.families:
            get_family(f)  # raises RegistryError listing the valid names
        if self.family_weights is not None and len(self.family_weights) != len(self.families):
            raise ValueError("family_weights must match families")
        if self.size < 32:
            raise ValueError(f"map size must be >= 32, got {self.size}")

    def to_dict(self) -> dict[str, object]:
        d = dataclasses.asdict(self)
        d["families"] = list(self.families)
        d["family_weights"] = None if self.family_weights is None else list(self.family_weights)
        return d

    @classmethod
    def from_dict(cls, d: dict[str, object]) -> GeneratorConfig:
        kw = dict(d)
        kw["families"] = tuple(kw["families"])  # type: ignore[arg-type]
        if kw.get("family_weights") is not None:
            kw["family_weights"] = tuple(kw["family_weights"])  # type: ignore[arg-type]
        return cls(**kw)  # type: ignore[arg-type]


def sample_rng(seed: int, index: int) -> np.random.Generator:
    """The generator of sample ``index``: independent of workers, shards and order."""
    return np.random.default_rng([int(seed), int(index)])


def make_sample(index: int, seed: int, config: GeneratorConfig) -> Sample:
    """Generate sample ``index`` of the dataset with ``seed`` (deterministic)."""
    rng = sample_rng(seed, index)
    weights = None
    if config.family_weights is not None:
        w = np.asarray(config.family_weights, dtype=float)
        weights = w / w.sum()
    family = str(config.families[int(rng.choice(len(config.families), p=weights))])
    for _attempt in range(20):
        occ = generate_map(family, rng, config.size)
        pair = _choose_pair(occ, rng, config)
        if pair is not None:
            break
    else:
        from sandreg.data.store import DataError

        raise DataError(
            f"sample {index}: 20 maps of family {family!r} in a row left no room for two goals "
            f"{GOAL_RADIUS_PX + 1:g} px clear of obstacles"
        )
    start, goal, length, path = pair
    region = band_mask(occ.shape, path, config.band_px)
    return Sample(
        occupied=occ,
        start=start,
        goal=goal,
        region=region,
        length=length,
        path=path,
        family=family,
        seed=int(seed),
        case=int(index),
        scale=1.0,
        source_length=length,
    )


def free_points_with_clearance(
    occ: np.ndarray, clearance: float, n: int, rng: np.random.Generator
) -> np.ndarray:
    """Up to ``n`` distinct pixel centres at least ``clearance`` px from obstacles and edges."""
    from scipy import ndimage

    dist = ndimage.distance_transform_edt(~np.pad(occ, 1, constant_values=True))[1:-1, 1:-1]
    rows, cols = np.nonzero(dist >= clearance + 0.5)
    if len(rows) == 0:
        return np.empty((0, 2))
    pick = rng.choice(len(rows), size=min(n, len(rows)), replace=False)
    return np.stack([cols[pick] + 0.5, rows[pick] + 0.5], axis=1)


def _choose_pair(
    occ: np.ndarray, rng: np.random.Generator, config: GeneratorConfig
) -> tuple[np.ndarray, np.ndarray, float, np.ndarray] | None:
    pts = free_points_with_clearance(occ, GOAL_RADIUS_PX + 1, config.n_candidates, rng)
    if len(pts) < 2:
        return None
    sp = VisibilityGraph.build(occ).shortest_paths(pts)
    ia, ib = np.triu_indices(len(pts), k=1)
    lengths = sp.lengths[ia, ib]
    euclid = np.hypot(*(pts[ia] - pts[ib]).T)
    ok = np.isfinite(lengths) & (euclid >= 2 * GOAL_RADIUS_PX + 2)
    if not ok.any():
        return None
    ia, ib, lengths, euclid = ia[ok], ib[ok], lengths[ok], euclid[ok]
    target = rng.uniform(config.min_length, config.max_length)
    near = np.argsort(np.abs(lengths - target), kind="stable")[: config.pool]
    if rng.random() < config.detour_share:
        k = near[int(np.argmax(lengths[near] / euclid[near]))]
    else:
        k = near[int(rng.integers(len(near)))]
    a, b = int(ia[k]), int(ib[k])
    if rng.random() < 0.5:  # either goal may be the red one
        a, b = b, a
    return pts[a], pts[b], float(sp.lengths[a, b]), sp.path(a, b)
