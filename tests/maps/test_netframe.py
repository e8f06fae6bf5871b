"""The network frame: maps of any size in and out of the network's square input."""

from __future__ import annotations

import numpy as np
import pytest

from conftest import some_slow
from sandreg.maps.netframe import NetworkFrame, resize_to_network


def test_enlarging_is_nearest_and_pads_with_obstacles() -> None:
    occ = np.zeros((100, 50), bool)
    occ[10:20, 10:20] = True
    out, scale = resize_to_network(occ, 256)
    assert out.shape == (256, 256) and scale == pytest.approx(2.56)
    assert out[:, 128:].all()  # padding of the non-square map is occupied
    assert out[30:50, 30:50].all() and not out[60:70, 60:70].any()
    # nearest on pixel centres: every network pixel copies the map pixel under its centre
    frame = NetworkFrame.fit(occ.shape, 256)
    rows = ((np.arange(256) + 0.5) / scale).astype(int)
    cols = ((np.arange(128) + 0.5) / scale).astype(int)
    assert np.array_equal(out[:, :128], occ[np.ix_(np.minimum(rows, 99), np.minimum(cols, 49))])
    assert frame.content_shape == (256, 128)


@pytest.mark.parametrize("shape", some_slow([(777, 301), (1024, 1024), (400, 600), (301, 700)], 1))
def test_shrinking_keeps_every_thin_wall(shape, rng) -> None:
    h, w = shape
    occ = np.zeros(shape, bool)
    for _ in range(40):  # 1 px walls, horizontal and vertical, anywhere
        if rng.random() < 0.5:
            r = rng.integers(0, h)
            a, b = sorted(rng.integers(0, w, 2))
            occ[r, a : b + 1] = True
        else:
            c = rng.integers(0, w)
            a, b = sorted(rng.integers(0, h, 2))
            occ[a : b + 1, c] = True
    frame = NetworkFrame.fit(shape, 256)
    net = frame.occupancy_to_net(occ)
    # every occupied map pixel lies under an occupied network pixel (the last row too)
    occ[-1, :] = True
    occ[:, -1] = True
    net = frame.occupancy_to_net(occ)
    rr, cc = np.nonzero(occ)
    for dy, dx in ((0.01, 0.01), (0.99, 0.99), (0.5, 0.5)):
        nr = np.minimum(((rr + dy) * frame.scale).astype(int), 255)
        nc = np.minimum(((cc + dx) * frame.scale).astype(int), 255)
        assert net[nr, nc].all()
    # a content pixel is occupied exactly when its footprint (the map pixels it overlaps with
    # positive area) holds an occupied one: checked one pixel at a time
    ch, cw = frame.content_shape
    s = frame.scale
    for i, j in zip(rng.integers(0, ch, 300), rng.integers(0, cw, 300)):
        rows = [r for r in range(h) if min(r + 1, (i + 1) / s) - max(r, i / s) > 1e-9]
        cols = [c for c in range(w) if min(c + 1, (j + 1) / s) - max(c, j / s) > 1e-9]
        assert net[i, j] == occ[np.ix_(rows, cols)].any()
    assert net[ch:].all() and net[:, cw:].all()


def test_points_lengths_and_regions_round_trip() -> None:
    frame = NetworkFrame.fit((400, 600), 256)
    pts = np.array([[10.5, 20.25], [599.0, 399.0]])
    np.testing.assert_allclose(frame.points_to_map(frame.points_to_net(pts)), pts)
    assert frame.lengths_to_map(frame.lengths_to_net(123.0)) == pytest.approx(123.0)
    region = np.zeros((256, 256), np.float32)
    region[:, :128] = 1.0  # the left half of the network frame
    on_map = frame.to_map(region)
    assert on_map.shape == (400, 600)
    assert on_map[:, :299].all() and not on_map[:, 301:].any()
    stack = np.stack([region, 1 - region])
    assert frame.to_map(stack).shape == (2, 400, 600)


def test_identity_frame_changes_nothing(rng) -> None:
    occ = rng.random((256, 256)) < 0.3
    frame = NetworkFrame.fit(occ.shape, 256)
    assert frame.identity and frame.scale == 1.0
    assert np.array_equal(frame.occupancy_to_net(occ), occ)
    with pytest.raises(ValueError, match="shape"):
        frame.occupancy_to_net(occ[:10])
