from __future__ import annotations

import numpy as np
import pytest

from sandreg.data.generate import GeneratorConfig, make_sample
from sandreg.encoding import render_input
from sandreg.errors import RegistryError
from sandreg.geometry import path_free, path_length, shortest_path
from sandreg.geometry.discs import GOAL_RADIUS_PX, band_mask, disc_mask, disc_window
from sandreg.maps.families import generate_map, list_families


@pytest.mark.parametrize("family", list_families())
def test_families_are_seeded_and_connected(family) -> None:
    a = generate_map(family, np.random.default_rng(5))
    b = generate_map(family, np.random.default_rng(5))
    assert a.shape == (256, 256) and np.array_equal(a, b)
    from scipy import ndimage

    _, n = ndimage.label(~a)
    assert n == 1 and 0.02 < a.mean() < 0.8


def _assert_exact_labels(s) -> None:
    """Length recomputed independently, path inside the band, goals and discs free."""
    h, w = s.occupied.shape
    length, _ = shortest_path(s.occupied, s.start, s.goal)  # a fresh oracle run
    assert s.length == pytest.approx(length, rel=1e-3)
    assert path_length(s.path) == pytest.approx(s.length, rel=1e-9)
    assert path_free(s.occupied, s.path)
    # the whole polyline lies inside the region label
    pts = np.vstack(
        [a + t * (b - a) for a, b in zip(s.path[:-1], s.path[1:]) for t in np.linspace(0, 1, 50)]
    )
    rows = np.clip(pts[:, 1].astype(int), 0, h - 1)
    cols = np.clip(pts[:, 0].astype(int), 0, w - 1)
    assert s.region[rows, cols].all()
    for g in (s.start, s.goal):
        r, c = int(g[1]), int(g[0])
        assert not s.occupied[r, c]
        # the drawn disc stays in free space
        rr, cc = np.mgrid[0:h, 0:w]
        disc = np.hypot(cc + 0.5 - g[0], rr + 0.5 - g[1]) <= GOAL_RADIUS_PX
        assert not s.occupied[disc].any()
    assert s.euclidean > 0 and s.detour >= 1 - 1e-9


@pytest.mark.slow
def test_two_hundred_samples_have_exact_labels() -> None:
    """Lengths recomputed independently, paths inside the band, goals free."""
    config = GeneratorConfig()
    for k in range(200):
        _assert_exact_labels(make_sample(k, 777, config))


def test_samples_have_exact_labels() -> None:
    """The fast version of the above: 20 samples on small maps, of every family in turn
    (full-size maps: the slow test)."""
    families = list_families()
    for k in range(20):
        config = GeneratorConfig(size=64, families=(families[k % len(families)],))
        s = make_sample(k, 777, config)
        assert s.occupied.shape == (64, 64) and s.family == config.families[0]
        _assert_exact_labels(s)


@pytest.mark.slow
def test_same_seed_same_sample_and_families_mix() -> None:
    _check_same_seed_and_mix(GeneratorConfig(families=("maze", "blocks")), 20)


def test_same_seed_same_sample_and_families_mix_small() -> None:
    _check_same_seed_and_mix(GeneratorConfig(families=("maze", "blocks"), size=64), 8)


def _check_same_seed_and_mix(cfg: GeneratorConfig, n: int) -> None:
    a, b = make_sample(3, 9, cfg), make_sample(3, 9, cfg)
    assert np.array_equal(a.occupied, b.occupied) and a.length == b.length
    fams = {make_sample(k, 9, cfg).family for k in range(n)}
    assert fams == {"maze", "blocks"}
    with pytest.raises(RegistryError, match="choose from"):
        GeneratorConfig(families=("nope",))


def test_render_input_colours() -> None:
    occ = np.zeros((32, 32), bool)
    occ[0:4, 0:4] = True
    img = render_input(occ, np.array([10.5, 10.5]), np.array([20.5, 20.5]))
    assert img.shape == (3, 32, 32) and img.dtype == np.uint8
    assert tuple(img[:, 10, 10]) == (255, 0, 0)
    assert tuple(img[:, 20, 20]) == (0, 0, 255)
    assert tuple(img[:, 1, 1]) == (0, 0, 0)
    assert tuple(img[:, 30, 2]) == (255, 255, 255)


def test_disc_mask_is_every_pixel_centre_within_the_radius() -> None:
    """The disc is measured in a window around its centre: the same pixels as measuring
    every pixel centre of the grid, at the edges, off the grid and for odd radii."""
    rng = np.random.default_rng(0)
    for _ in range(400):
        shape = (int(rng.integers(1, 30)), int(rng.integers(1, 30)))
        centre = rng.uniform(-8, 38, 2)
        radius = float(rng.choice([0.0, 0.5, 1.5, 3.0, 5.7, 40.0, np.inf, np.nan, -1.0]))
        if rng.random() < 0.05:
            centre[0] = np.nan
        ys, xs = np.mgrid[0 : shape[0], 0 : shape[1]]
        want = np.hypot(xs + 0.5 - centre[0], ys + 0.5 - centre[1]) <= radius
        assert np.array_equal(disc_mask(shape, centre, radius), want)
        rows, cols, disc = disc_window(shape, centre, radius)
        assert np.array_equal(want[rows, cols], disc) and want.sum() == disc.sum()


def test_band_mask_width() -> None:
    band = band_mask((64, 64), np.array([[10.0, 32.0], [50.0, 32.0]]), 10.0)
    col = band[:, 30]
    assert col.sum() == 10 and col[27:37].all()
    assert band[32, 5] and not band[32, 4]  # round cap of radius 5 around (10, 32)
