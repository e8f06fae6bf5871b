"""Region repair: a region that misses the passage gets a corridor; others are untouched.
Region paths: real paths that keep to a region, checked against the exact oracle."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from scipy import ndimage

from sandreg.geometry.oracle import shortest_path
from sandreg.geometry.regions import RegionPaths, connect_region, region_joins, region_path
from sandreg.geometry.segments import path_free, path_length


def _room_with_door() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    occ = np.zeros((60, 60), bool)
    occ[:, 30:32] = True
    occ[40:42, 30:32] = False  # a 2 px door low down
    return occ, np.array([10.5, 10.5]), np.array([50.5, 10.5])


def test_a_region_through_the_wall_is_joined_through_the_door() -> None:
    occ, a, b = _room_with_door()
    prob = np.zeros(occ.shape, np.float32)
    prob[8:14, 8:54] = 0.9  # the straight band: through the wall, so it joins nothing
    assert not region_joins(occ, prob > 0.5, a, b, 3.0)
    fixed, repaired = connect_region(occ, prob, a, b, radius=3.0, width=1)
    assert repaired and region_joins(occ, fixed > 0.5, a, b, 3.0)
    assert (fixed[40:42, 30:32] > 0.5).all()  # through the door
    assert not ((fixed > prob) & occ).any()  # the corridor is all free pixels
    assert np.all(fixed >= prob)  # only adds


def test_region_joins_only_through_free_pixels() -> None:
    occ = np.zeros((40, 40), bool)
    occ[:, 20] = True  # a wall with no door
    a, b = np.array([5.5, 20.5]), np.array([35.5, 20.5])
    straight = np.zeros((40, 40), bool)
    straight[18:23, :] = True  # a band straight through the wall
    assert not region_joins(occ, straight, a, b)
    occ[2:6, 20] = False  # a door at the top; a region that goes through it joins
    around = straight.copy()
    around[0:23, 3:8] = True
    around[0:6, 3:38] = True
    around[0:23, 33:38] = True
    assert region_joins(occ, around, a, b)
    assert not region_joins(occ, straight, a, b)


def test_a_joined_region_is_returned_unchanged() -> None:
    occ, a, b = _room_with_door()
    prob = np.zeros(occ.shape, np.float32)
    prob[8:44, 8:14] = 0.9
    prob[38:44, 8:54] = 0.9
    prob[8:44, 48:54] = 0.9
    fixed, repaired = connect_region(occ, prob, a, b, radius=3.0)
    assert not repaired and np.array_equal(fixed, prob)


def test_goals_the_map_does_not_join_are_left_alone() -> None:
    occ, a, b = _room_with_door()
    occ[40:42, 30:32] = True  # no door
    prob = np.full(occ.shape, 0.2, np.float32)
    fixed, repaired = connect_region(occ, prob, a, b, radius=3.0)
    assert not repaired and np.array_equal(fixed, prob)


def _band(shape: tuple[int, int], path: np.ndarray, width: int) -> np.ndarray:
    """The pixels within ``width`` of a polyline (sampled every 0.25 px)."""
    band = np.zeros(shape, bool)
    for p, q in itertools.pairwise(path):
        for t in np.linspace(0.0, 1.0, max(2, int(4 * np.hypot(*(q - p))) + 1)):
            x, y = p + t * (q - p)
            band[min(int(y), shape[0] - 1), min(int(x), shape[1] - 1)] = True
    return ndimage.binary_dilation(band, iterations=width)


def test_a_region_that_holds_the_shortest_path_gives_its_length() -> None:
    occ, a, b = _room_with_door()
    exact, best = shortest_path(occ, a, b)
    path = region_path(occ, _band(occ.shape, best, 3), a, b)
    assert path is not None and path_free(occ, path)
    assert np.array_equal(path[0], a) and np.array_equal(path[-1], b)
    # a real path: never shorter than the exact one, and pulled taut to within 0.5%
    assert exact - 1e-9 <= path_length(path) <= 1.005 * exact


def test_a_region_through_the_wall_still_gives_a_real_path() -> None:
    occ, a, b = _room_with_door()
    exact, _ = shortest_path(occ, a, b)
    band = np.zeros(occ.shape, bool)
    band[8:14, 8:54] = True  # the straight band: it misses the door
    path = region_path(occ, band, a, b)
    assert path is not None and path_free(occ, path)
    assert exact - 1e-9 <= path_length(path) <= 1.005 * exact  # it left the band for the door


def test_the_path_keeps_to_the_side_the_region_chose() -> None:
    occ = np.zeros((80, 80), bool)
    occ[10:70, 30:50] = True  # a block: round the top (rows < 10) is shorter than the bottom
    a, b = np.array([10.5, 20.5]), np.array([70.5, 20.5])
    exact, top = shortest_path(occ, a, b)
    closed_top = occ.copy()
    closed_top[:10, 30:50] = True
    bottom_len, bottom = shortest_path(closed_top, a, b)
    assert bottom_len > 1.2 * exact  # the two sides differ
    path = region_path(occ, _band(occ.shape, bottom, 3), a, b)
    assert path is not None and path_free(occ, path)
    assert path_length(path) == pytest.approx(bottom_len, rel=0.005)
    assert path[:, 1].max() >= 70  # below the block
    path = region_path(occ, _band(occ.shape, top, 3), a, b)
    assert path is not None and path_length(path) == pytest.approx(exact, rel=0.005)


def test_no_region_path_where_the_map_does_not_join_the_goals() -> None:
    occ = np.zeros((40, 40), bool)
    occ[:, 20] = True
    every = np.ones(occ.shape, bool)
    assert region_path(occ, every, np.array([5.5, 5.5]), np.array([35.5, 5.5])) is None
    assert region_path(occ, every, np.array([20.5, 5.5]), np.array([35.5, 5.5])) is None
    with pytest.raises(ValueError, match="penalty"):
        RegionPaths(occ, penalty=0.5)
    with pytest.raises(ValueError, match="shape"):
        RegionPaths(occ).path(np.ones((10, 10), bool), np.array([5.5, 5.5]), np.array([8.5, 5.5]))


def test_one_search_object_answers_many_regions_alike() -> None:
    occ, a, b = _room_with_door()
    _, best = shortest_path(occ, a, b)
    regions = [_band(occ.shape, best, w) for w in (1, 3, 6)] + [np.zeros(occ.shape, bool)]
    search = RegionPaths(occ)
    for _ in range(2):  # its buffers are reset after each search
        for region in regions:
            got = search.path(region, a, b)
            assert got is not None
            assert np.array_equal(got, region_path(occ, region, a, b))


def test_the_exact_heuristic_finds_an_equally_cheap_path() -> None:
    occ = np.zeros((80, 80), bool)
    occ[10:70, 30:50] = True
    occ[40:44, 30:50] = False  # a corridor through the block
    a, b = np.array([10.5, 20.5]), np.array([70.5, 60.5])
    search = RegionPaths(occ)
    _, best = shortest_path(occ, a, b)
    for region in (_band(occ.shape, best, 2), np.ones(occ.shape, bool)):
        plain = search.path(region, a, b, shorten=False)
        guided = search.path(region, a, b, shorten=False, exact_heuristic=True)
        assert plain is not None and guided is not None
        # every step inside the region: the grid cost is the grid path's length
        assert path_length(guided) == pytest.approx(path_length(plain), abs=1e-9)
        assert path_length(search.path(region, a, b, exact_heuristic=True)) == pytest.approx(
            path_length(search.path(region, a, b)), rel=1e-3
        )
    closed = occ.copy()
    closed[:, 55] = True  # b is cut off: the distance map prunes everything
    assert RegionPaths(closed).path(np.ones(occ.shape, bool), a, b, exact_heuristic=True) is None


def test_an_end_point_that_is_not_free_has_no_region_path() -> None:
    occ = np.zeros((10, 10), bool)
    occ[4, 4] = occ[5, 5] = True  # (5, 5) is a pinch point: two occupied pixels touch there
    every = np.ones(occ.shape, bool)
    assert region_path(occ, every, np.array([5.0, 5.0]), np.array([8.5, 1.5])) is None
    assert region_path(occ, every, np.array([8.5, 1.5]), np.array([4.5, 4.5])) is None
    assert region_path(occ, every, np.array([1.5, 1.5]), np.array([8.5, 1.5])) is not None
    with pytest.raises(ValueError, match="finite"):
        RegionPaths(occ, penalty=float("inf"))


def _lowest_joining_level(occ, score, a, b, radius, factor=1):  # type: ignore[no-untyped-def]
    """Brute force: the least distinct score value whose sublevel set joins the goals."""
    fine = np.kron(score, np.ones((factor, factor))) if factor > 1 else score
    if region_joins(occ, np.zeros(occ.shape, bool), a, b, radius):
        return -np.inf
    for t in np.unique(score):
        if region_joins(occ, fine <= t, a, b, radius):
            return float(t)
    return np.inf


@pytest.mark.parametrize("seed", range(6))
@pytest.mark.parametrize("factor", [1, 2])
def test_band_levels_are_the_lowest_joining_level(seed: int, factor: int) -> None:
    from sandreg.geometry.regions import BandLevels

    rng = np.random.default_rng(seed)
    occ = ndimage.binary_opening(rng.random((48, 48)) < 0.45, iterations=1)
    occ[:, 23:25] = True
    occ[int(rng.integers(5, 40)) : int(rng.integers(5, 40)) + 3, 23:25] = False  # a door
    free = np.argwhere(~occ)
    pick = rng.choice(len(free), 2, replace=False)
    a, b = free[pick[0], ::-1] + 0.5, free[pick[1], ::-1] + 0.5
    score = rng.random((48 // factor, 48 // factor)).astype(np.float32) * 100
    levels = BandLevels(occ, radius=2.0, step=0.25)
    got = levels.level(score, a, b, exact=True)
    want = _lowest_joining_level(occ, score, a, b, 2.0, factor)
    fine = np.kron(score, np.ones((factor, factor))) if factor > 1 else score
    quick = levels.level(score, a, b)  # over whole blocks first: joins too, never lower
    assert quick >= got
    if np.isfinite(quick):
        assert region_joins(occ, fine <= quick, a, b, 2.0)
    if factor == 1:
        assert quick == got
    if np.isfinite(want):
        assert want <= got <= want + 0.25  # rounded up to the step, never below
        assert region_joins(occ, fine <= got, a, b, 2.0)
    else:
        assert got == want
    # the scratch is clean: the same answer again, and for the other direction
    assert levels.level(score, a, b, exact=True) == got
    assert levels.level(score, b, a, exact=True) == got


def test_band_levels_through_the_door_and_without_one() -> None:
    from sandreg.geometry.regions import BandLevels

    occ, a, b = _room_with_door()
    score = np.zeros(occ.shape, np.float32)
    score[:, :] = 10.0
    score[38:44, :] = 50.0  # the door's row is dearer
    levels = BandLevels(occ, radius=3.0)
    assert levels.level(score, a, b) == 50.0  # the band must rise to the door
    dear = score.copy()
    dear[38:44, :] = np.inf  # no band holds the door
    assert levels.level(dear, a, b) == np.inf
    assert levels.level(np.full((30, 30), np.inf, np.float32), a, b) == np.inf  # (2x2 blocks)
    near = np.array([14.5, 10.5])
    assert levels.level(score, a, near) == -np.inf  # the goal discs alone join them
    occ[40:42, 30:32] = True
    assert BandLevels(occ, radius=3.0).level(score, a, b) == np.inf
    with pytest.raises(ValueError, match="does not tile"):
        levels.level(np.zeros((7, 7), np.float32), a, b)
    with pytest.raises(ValueError, match="step"):
        BandLevels(occ, step=0.0)


def test_band_levels_over_whole_blocks_and_a_door_narrower_than_a_block() -> None:
    """A half-resolution score: through a wide door the search over whole free blocks finds
    the least level; a 1 px door no whole block passes is searched pixel by pixel."""
    from sandreg.geometry.regions import BandLevels

    occ = np.zeros((64, 64), bool)
    occ[:, 30:34] = True
    occ[40:44, 30:34] = False  # a 4 px door, on the blocks' grid
    a, b = np.array([10.5, 10.5]), np.array([54.5, 10.5])
    rng = np.random.default_rng(0)
    score = (rng.random((32, 32)) * 10).astype(np.float32)
    score[20:22, 15:17] = 40.0  # the door's blocks are dear
    levels = BandLevels(occ, radius=3.0, step=0.25)
    quick, exact = levels.level(score, a, b), levels.level(score, a, b, exact=True)
    assert quick == exact == 40.0
    occ[40:44, 30:34] = True
    occ[41, 30:34] = False  # a 1 px door: no path of whole blocks
    narrow = BandLevels(occ, radius=3.0, step=0.25)
    assert narrow.level(score, a, b) == narrow.level(score, a, b, exact=True) == 40.0
    fine = np.kron(score, np.ones((2, 2)))
    assert region_joins(occ, fine <= 40.0, a, b, 3.0)
    assert not region_joins(occ, fine < 40.0, a, b, 3.0)


@pytest.mark.parametrize("factor", [1, 2])
def test_pair_levels_many_at_once_floors_and_high_scores(factor: int) -> None:
    """Many pairs at once (on threads, each pair's score never built) give each pair's own
    level, a level at which the band joins, never below the exact least: through doors
    narrower than a block (the pixel pass), from goals beside walls (whose own block is
    not whole), inside an obstacle, between walled-off rooms, with inf scores and two
    goals on one point.  A floor turns exactly the levels at or below it into -inf, and
    scores far above 1024 steps give the same levels shifted."""
    from sandreg.geometry.regions import BandLevels, band_masks

    rng = np.random.default_rng(factor)
    occ = ndimage.binary_opening(rng.random((64, 64)) < 0.4, iterations=1)
    occ[:, 29:35] = True  # a thick wall
    occ[10:11, 29:35] = False  # a 1 px door: no whole 2x2 block passes it
    occ[40:46, 29:35] = False
    occ[:, 56] = True  # a walled-off strip
    occ[20:23, 58:63] = False
    free = np.argwhere(~occ)
    pts = free[rng.choice(len(free), 13, replace=False), ::-1] + 0.5
    beside = np.argwhere(~occ[:, :-1] & occ[:, 1:])  # a free pixel left of a wall
    inside = [[32.0, 20.5], [60.5, 21.5]]  # deep in the wall, in the strip
    pts = np.vstack([pts, beside[len(beside) // 2, ::-1] + 0.5, inside])
    pts[3] = pts[2]  # two goals on one point
    g = len(pts)
    fields = rng.integers(0, 50, (g, 64 // factor, 64 // factor)).astype(np.float32)
    fields[5, :4, :4] = np.inf
    ia, ib = np.triu_indices(g, 1)
    levels = BandLevels(occ, radius=2.5, step=0.5)
    got = levels.pair_levels(fields, pts, ia, ib)
    one = [
        BandLevels(occ, radius=2.5).pair_levels(fields, pts, ia[p : p + 1], ib[p : p + 1])
        for p in range(len(ia))
    ]
    assert np.array_equal(got, np.concatenate(one))
    assert np.isposinf(got).any() and np.isfinite(got).sum() > len(got) // 3
    assert np.array_equal(levels.pair_levels(fields, pts, ia, ib), got)  # scratch clean
    exact = levels.pair_levels(fields, pts, ia, ib, exact=True)
    assert np.all(got >= exact) and np.array_equal(np.isposinf(got), np.isposinf(exact))
    fine = np.kron(fields, np.ones((1, factor, factor))) if factor > 1 else fields
    for p in np.flatnonzero(np.isfinite(got)):
        band = fine[ia[p]] + fine[ib[p]]
        assert region_joins(occ, band <= got[p], pts[ia[p]], pts[ib[p]], 2.5)
        assert region_joins(occ, band <= exact[p], pts[ia[p]], pts[ib[p]], 2.5)
        if np.isfinite(exact[p]):  # (-inf: the discs alone join)
            assert not region_joins(occ, band <= exact[p] - 0.5, pts[ia[p]], pts[ib[p]], 2.5)
    floors = rng.uniform(0, 100, len(ia))
    floored = levels.pair_levels(fields, pts, ia, ib, floors=floors)
    assert np.array_equal(floored, np.where(got <= floors, -np.inf, got))
    high = levels.pair_levels(fields + 700, pts, ia, ib)  # buckets past the first 1024
    assert np.array_equal(high, np.where(np.isfinite(got), got + 1400, got))
    bands = band_masks(fields, ia, ib, got)
    for p in range(len(ia)):
        assert np.array_equal(bands[p] == 255, (fields[ia[p]] + fields[ib[p]]) <= got[p])
    assert set(np.unique(bands)) <= {0, 255}
    with pytest.raises(ValueError, match="does not tile"):
        levels.pair_levels(fields[:, :7, :7], pts, ia, ib)
    with pytest.raises(ValueError, match="one field per point"):
        levels.pair_levels(fields[:3], pts, ia, ib)
    with pytest.raises(ValueError, match="index the points"):
        levels.pair_levels(fields, pts, ia, ib + g)
    with pytest.raises(ValueError, match="one floor per pair"):
        levels.pair_levels(fields, pts, ia, ib, floors=floors[:3])
    assert levels.pair_levels(fields, pts, ia[:0], ib[:0]).shape == (0,)


def test_band_levels_at_the_edges_of_their_numbers() -> None:
    """Scores past ``2**20`` steps are walls (not wrapped round to a low level, nor a
    bucket array of their size); a floor past them, or +inf, still ends the search; a
    step that binary fractions cannot hold still honours a floor equal to the level."""
    from sandreg.geometry.regions import BandLevels

    occ = np.zeros((24, 24), bool)
    a, b = np.array([3.5, 12.5]), np.array([20.5, 12.5])
    score = np.ones((24, 24), np.float32)
    score[:, 11:13] = 7.0  # a ridge between the goals
    levels = BandLevels(occ, radius=2.0)
    assert levels.level(score, a, b) == 7.0
    for high, want in ((1e5, 1e5), (1e7, np.inf), (1e19, np.inf), (3e38, np.inf)):
        wall = score.copy()
        wall[:, 11:13] = high  # (2e5 steps: a level; 2e7 and more: a wall)
        assert levels.level(wall, a, b, exact=True) == want
    one = np.zeros(1, np.intp)
    fields = np.stack([score, np.zeros_like(score)])
    pts = np.stack([a, b])
    for floor in (7.0, 1e18, 1e30, np.inf):
        got = levels.pair_levels(fields, pts, one, one + 1, floors=np.array([floor]))
        assert got[0] == -np.inf
    assert levels.pair_levels(fields, pts, one, one + 1, floors=np.array([6.9]))[0] == 7.0
    step = 1.2775537577696940  # 29 * step / step rounds below 29
    k = 29
    odd = BandLevels(occ, radius=2.0, step=step)
    ridge = score.copy()
    ridge[:, 11:13] = np.float32(k * step)
    level = odd.level(ridge, a, b)
    assert level >= float(np.float32(k * step)) and np.isfinite(level)
    floors = np.array([level])
    assert (
        odd.pair_levels(np.stack([ridge, np.zeros_like(ridge)]), pts, one, one + 1, floors=floors)[
            0
        ]
        == -np.inf
    )
