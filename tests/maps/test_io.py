from __future__ import annotations

import numpy as np
import pytest
import yaml
from PIL import Image

from sandreg.errors import MapError
from sandreg.maps import load_map, save_png, save_ros_yaml
from sandreg.maps.occupancy import OccupancyMap


@pytest.fixture
def grid() -> np.ndarray:
    g = np.zeros((40, 60), bool)
    g[5:15, 10:30] = True
    g[25:35, 40:55] = True
    return g


def test_png_round_trip(tmp_path, grid) -> None:
    save_png(OccupancyMap(grid), tmp_path / "m.png")
    assert np.array_equal(load_map(tmp_path / "m.png").occupied, grid)
    assert not list(tmp_path.glob(".*"))  # no temporary files left behind


@pytest.mark.parametrize("suffix", [".bmp", ".jpg"])
def test_other_images(tmp_path, grid, suffix) -> None:
    img = Image.fromarray(np.where(grid, 0, 255).astype(np.uint8))
    if suffix == ".jpg":
        img = img.convert("RGB")
        img.save(tmp_path / f"m{suffix}", quality=60)  # strong compression artefacts
        grey = np.asarray(Image.open(tmp_path / f"m{suffix}").convert("L"))
        assert ((grey > 5) & (grey < 250)).sum() > 50  # artefacts really are there
    else:
        img.save(tmp_path / f"m{suffix}")
    assert np.array_equal(load_map(tmp_path / f"m{suffix}").occupied, grid)


def test_threshold_and_alpha(tmp_path) -> None:
    grey = np.full((4, 4), 255, np.uint8)
    grey[0, 0] = 100
    grey[1, 1] = 200
    Image.fromarray(grey).save(tmp_path / "g.png")
    assert load_map(tmp_path / "g.png").occupied.sum() == 1
    assert load_map(tmp_path / "g.png", threshold=210).occupied.sum() == 2
    rgba = np.zeros((4, 4, 4), np.uint8)  # fully transparent: composited onto white = free
    Image.fromarray(rgba, "RGBA").save(tmp_path / "a.png")
    assert load_map(tmp_path / "a.png").occupied.sum() == 0


def test_npy(tmp_path, grid) -> None:
    np.save(tmp_path / "m.npy", grid.astype(np.uint8) * 100)
    assert np.array_equal(load_map(tmp_path / "m.npy").occupied, grid)
    np.save(tmp_path / "bad.npy", np.zeros((2, 2, 2)))
    with pytest.raises(MapError, match=r"bad\.npy.*2-D"):
        load_map(tmp_path / "bad.npy")


def test_ros_yaml_round_trip_and_world_frame(tmp_path, grid) -> None:
    from sandreg.maps import WorldFrame

    frame = WorldFrame(resolution=0.05, origin=(-1.0, 2.0, 0.0), height=grid.shape[0])
    save_ros_yaml(OccupancyMap(grid, frame=frame), tmp_path / "m.yaml")
    m = load_map(tmp_path / "m.yaml")
    assert np.array_equal(m.occupied, grid)
    assert m.frame is not None and m.frame.resolution == 0.05
    # the lower-left image corner is the origin; pixel y grows downwards
    np.testing.assert_allclose(m.frame.pixel_to_world([(0, 40)]), [[-1.0, 2.0]])
    np.testing.assert_allclose(m.frame.pixel_to_world([(60, 0)]), [[2.0, 4.0]])
    pts = np.array([[3.5, 7.25], [59.0, 1.0]])
    np.testing.assert_allclose(m.frame.world_to_pixel(m.frame.pixel_to_world(pts)), pts)


def test_ros_yaml_thresholds_negate_and_unknown(tmp_path) -> None:
    values = np.array([[0, 100, 128, 200, 254]], np.uint8)
    Image.fromarray(values).save(tmp_path / "m.pgm")
    meta = {
        "image": "m.pgm",
        "resolution": 0.1,
        "origin": [0, 0, 0],
        "negate": 0,
        "occupied_thresh": 0.65,
        "free_thresh": 0.196,
    }
    (tmp_path / "m.yaml").write_text(yaml.safe_dump(meta))
    # p = (255 - v) / 255: 1.0 occ, 0.61 unknown, 0.50 unknown, 0.22 unknown, 0.004 free
    assert load_map(tmp_path / "m.yaml").occupied.tolist() == [[True, True, True, True, False]]
    assert load_map(tmp_path / "m.yaml", unknown="free").occupied.tolist() == [
        [True, False, False, False, False]
    ]
    meta["negate"] = 1  # p = v / 255
    (tmp_path / "m.yaml").write_text(yaml.safe_dump(meta))
    assert load_map(tmp_path / "m.yaml", unknown="free").occupied.tolist() == [
        [False, False, False, True, True]
    ]


def test_rotated_world_frame() -> None:
    from sandreg.maps import WorldFrame

    f = WorldFrame(resolution=0.5, origin=(1.0, 1.0, np.pi / 2), height=10)
    np.testing.assert_allclose(f.pixel_to_world([(2.0, 10.0)]), [[1.0, 2.0]], atol=1e-12)
    pts = np.array([[1.0, 2.0], [7.5, 3.25]])
    np.testing.assert_allclose(f.world_to_pixel(f.pixel_to_world(pts)), pts)


def test_movingai(tmp_path) -> None:
    (tmp_path / "m.map").write_text("type octile\nheight 3\nwidth 4\nmap\n.@..\n..T.\nGS.W\n")
    m = load_map(tmp_path / "m.map")
    assert m.occupied.astype(int).tolist() == [[0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]
    (tmp_path / "short.map").write_text("type octile\nheight 3\nwidth 4\nmap\n....\n")
    with pytest.raises(MapError, match="short.map"):
        load_map(tmp_path / "short.map")


@pytest.mark.parametrize(
    ("name", "content"),
    [
        ("corrupt.png", b"\x89PNG\r\n\x1a\nnot really"),
        ("corrupt.jpg", b"garbage"),
        ("bad.yaml", b"image: [unclosed"),
        ("noimg.yaml", b"resolution: 0.1\norigin: [0, 0, 0]\n"),
        ("m.txt", b"hello"),
    ],
)
def test_corrupt_files_name_the_file(tmp_path, name, content) -> None:
    (tmp_path / name).write_bytes(content)
    with pytest.raises(MapError, match=name.replace(".", r"\.")):
        load_map(tmp_path / name)


def test_missing_file(tmp_path) -> None:
    with pytest.raises(MapError, match="not found"):
        load_map(tmp_path / "nope.png")


@pytest.mark.parametrize(
    ("array", "wall"),
    [
        (np.full((12, 12), 65535, np.uint16), 10000),  # 16-bit grey, dark-grey wall
        (np.ones((12, 12), np.float32), 0.0),  # float in [0, 1]
        (np.full((12, 12), 255.0, np.float32), 20.0),  # float in [0, 255]
        (np.full((12, 12), 255, np.int32), 0),  # 32-bit integers in 0-255
    ],
)
def test_wide_images_are_read_on_their_real_range(tmp_path, array, wall) -> None:
    from PIL import Image

    from sandreg.maps import load_map

    array[:, 6] = wall
    path = tmp_path / "m.tif"
    Image.fromarray(array).save(path)
    occ = load_map(path).occupied
    assert occ[:, 6].all() and not occ[:, :6].any() and not occ[:, 7:].any()


def test_ambiguous_wide_images_are_refused(tmp_path) -> None:
    from PIL import Image

    from sandreg.errors import MapError
    from sandreg.maps import load_map

    f = np.full((8, 8), 1000.0, np.float32)
    Image.fromarray(f).save(tmp_path / "f.tif")
    with pytest.raises(MapError, match=r"values in \[1000, 1000\]"):
        load_map(tmp_path / "f.tif")
    n = np.full((8, 8), np.nan, np.float32)
    Image.fromarray(n).save(tmp_path / "n.tif")
    with pytest.raises(MapError, match="non-finite"):
        load_map(tmp_path / "n.tif")


def test_ros_yaml_modes_follow_map_server(tmp_path) -> None:
    import yaml
    from PIL import Image

    from sandreg.errors import MapError
    from sandreg.maps import load_map

    def write(mode: str, image: Image.Image, name: str):
        image.save(tmp_path / f"{name}.png")
        meta = {
            "image": f"{name}.png",
            "resolution": 0.1,
            "origin": [0, 0, 0],
            "occupied_thresh": 0.65,
            "free_thresh": 0.196,
            "mode": mode,
        }
        (tmp_path / f"{name}.yaml").write_text(yaml.safe_dump(meta))
        return tmp_path / f"{name}.yaml"

    grey = np.array([[254, 205, 0, 128]], np.uint8)  # free, in-between, occupied, in-between
    tri = load_map(write("trinary", Image.fromarray(grey), "t"))
    assert tri.occupied.tolist() == [[False, True, True, True]]
    assert tri.unknown is not None and tri.unknown.tolist() == [[False, True, False, True]]
    rgba = np.zeros((1, 4, 4), np.uint8)
    rgba[0, :, :3] = grey[0, :, None]
    rgba[0, :, 3] = [255, 255, 255, 0]  # the last pixel transparent: unknown in scale mode
    sc = load_map(write("scale", Image.fromarray(rgba, "RGBA"), "s"), unknown="free")
    assert sc.occupied.tolist() == [[False, True, True, False]]  # in-between = obstacle
    assert sc.unknown is not None and sc.unknown.tolist() == [[False, False, False, True]]
    raw = np.array([[0, 50, 100, 255]], np.uint8)  # occupancy values; 255 = unknown
    rw = load_map(write("raw", Image.fromarray(raw), "r"), unknown="free")
    assert rw.occupied.tolist() == [[False, True, True, False]]
    with pytest.raises(MapError, match="mode must be"):
        load_map(write("fancy", Image.fromarray(grey), "f"))


@pytest.mark.parametrize(
    ("text", "pattern"),
    [
        ("type octile\nheight 0\nwidth 4\nmap\n", r"height and width must be >= 1, got 0 and 4"),
        ("type octile\nheight -2\nwidth 2\nmap\n", r"height and width must be >= 1"),
        ("type octile\nheight 2\nwidth 2\nmap\n..@@\n..\n", r"line 5: 4 cells, .* width 2"),
        ("type octile\nheight 2\nwidth 2\nmap\n..\n..\n.@\n", r"line 7: more rows than .* 2"),
    ],
)
def test_movingai_sizes_that_disagree_are_refused(tmp_path, text, pattern) -> None:
    (tmp_path / "m.map").write_text(text)
    with pytest.raises(MapError, match=r"m\.map.*" + pattern):
        load_map(tmp_path / "m.map")


@pytest.mark.parametrize(
    ("extra", "pattern"),
    [
        ("resolution: true\norigin: [0, 0, 0]\n", r"resolution must be a number, got True"),
        ("resolution: '0.05'\norigin: [0, 0, 0]\n", r"resolution must be a number"),
        ("resolution: 0.05\norigin: '120'\n", r"origin must be \[x, y, yaw\], got '120'"),
        ("resolution: 0.05\norigin: [true, 0, 0]\n", r"origin must be a number"),
        ("resolution: 0.05\norigin: [0, 0, 0]\nnegate: 0.5\n", r"negate must be 0 or 1"),
        ("resolution: 0.05\norigin: [0, 0, 0]\nnegate: 2\n", r"negate must be 0 or 1"),
        (
            "resolution: 0.05\norigin: [0, 0, 0]\noccupied_thresh: true\n",
            r"occupied_thresh must be a number",
        ),
    ],
)
def test_ros_yaml_values_that_are_not_numbers_are_refused(tmp_path, extra, pattern) -> None:
    Image.fromarray(np.full((4, 4), 254, np.uint8)).save(tmp_path / "m.pgm")
    (tmp_path / "m.yaml").write_text("image: m.pgm\n" + extra)
    with pytest.raises(MapError, match=r"m\.yaml: " + pattern):
        load_map(tmp_path / "m.yaml")


def test_npy_with_nan_or_complex_is_refused(tmp_path) -> None:
    np.save(tmp_path / "a.npy", np.array([[0.0, np.nan], [0.0, 0.0]]))
    np.save(tmp_path / "b.npy", np.zeros((2, 2), complex))
    with pytest.raises(MapError, match=r"a\.npy holds NaN or inf"):
        load_map(tmp_path / "a.npy")
    with pytest.raises(MapError, match=r"b\.npy has complex dtype"):
        load_map(tmp_path / "b.npy")


def test_an_image_over_pillows_size_limit_is_refused(tmp_path, monkeypatch) -> None:
    Image.fromarray(np.full((64, 64), 255, np.uint8)).save(tmp_path / "big.png")
    monkeypatch.setattr(Image, "MAX_IMAGE_PIXELS", 1000)  # 4096 pixels: over twice the limit
    with pytest.raises(MapError, match=r"big\.png is too large to read safely"):
        load_map(tmp_path / "big.png")
