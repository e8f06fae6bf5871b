"""Reading and writing occupancy maps.

Formats, chosen by the file's suffix:

* images ``.png .jpg .jpeg .bmp .gif .tif .tiff .pgm`` — dark = obstacle: a pixel is occupied
  when its grey level is below ``threshold`` (0-255, default 128).  Mid-grey JPEG ringing near
  edges is thereby decided by the nearer of black and white; pass ``threshold`` to change it.
  A ``.pgm`` holding map_server's unknown grey (205) is read with a warning, unless
  ``unknown`` says what 205 is (``"occupied"`` or ``"free"``).
* ``.npy`` — a 2-D array; nonzero (or True) = occupied.
* ``.yaml`` / ``.yml`` — a ROS ``map_server`` map: ``image``, ``resolution``, ``origin``,
  ``negate``, ``occupied_thresh``, ``free_thresh`` and ``mode`` are honoured as map_server
  does: ``trinary`` (default) makes cells between the two thresholds *unknown*; ``scale``
  makes them partly occupied (obstacles here) and transparent pixels unknown; ``raw`` reads
  the pixel as the occupancy value (0-100; above 100 unknown).  Unknown cells count as
  occupied unless ``unknown="free"``.
* ``.map`` — a MovingAI benchmark grid: ``.``, ``G`` and ``S`` are free, anything else occupied.
"""

from __future__ import annotations

import inspect
import logging
import math
import os
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import yaml
from numpy.typing import NDArray
from PIL import Image, UnidentifiedImageError

from sandreg._atomic import atomic_path, check_writable
from sandreg.errors import MapError
from sandreg.maps.occupancy import OccupancyMap, WorldFrame

log = logging.getLogger(__name__)

IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp", ".gif", ".tif", ".tiff", ".pgm")


def _wide_to_grey(path: Path, mode: str, arr: NDArray[Any]) -> NDArray[np.uint8]:
    """16-bit, 32-bit and float images on their real value range, as 0-255 grey levels.

    16-bit (``I;16*``): 0-65535.  32-bit integers (``I``): 0-255 when no value exceeds 255,
    else 0-65535 when none exceeds that; anything else is refused.  Float (``F``): 0-1 when
    every value lies in [0, 1], else 0-255 when every value lies in [0, 255]; NaN or other
    ranges are refused.  Never guessed in silence: a refused map names its range.
    """
    a = np.asarray(arr, dtype=np.float64)
    if not np.all(np.isfinite(a)):
        raise MapError(f"map image {path} ({mode}) holds non-finite values")
    lo, hi = float(a.min()), float(a.max())
    if mode.startswith("I;16"):
        full = 65535.0
    elif mode == "F" and lo >= 0.0 and hi <= 1.0:
        full = 1.0
    elif lo >= 0.0 and hi <= 255.0:
        full = 255.0
    elif mode == "I" and lo >= 0.0 and hi <= 65535.0:
        full = 65535.0
    else:
        raise MapError(
            f"map image {path} ({mode}) has values in [{lo:g}, {hi:g}]: not a grey range "
            "sandreg can read unambiguously (8-bit 0-255, 16-bit 0-65535, float 0-1 or 0-255)"
        )
    return np.rint(a / full * 255.0).astype(np.uint8)


def _read_grey(path: Path) -> NDArray[np.uint8]:
    try:
        with Image.open(path) as im:
            im.load()
            if im.mode.startswith("I") or im.mode == "F":
                return _wide_to_grey(path, im.mode, np.asarray(im))
            if im.mode in ("RGBA", "LA", "PA") or (im.mode == "P" and "transparency" in im.info):
                im = im.convert("RGBA")
                bg = Image.new("RGBA", im.size, (255, 255, 255, 255))
                im = Image.alpha_composite(bg, im)
            return np.asarray(im.convert("L"), dtype=np.uint8)
    except FileNotFoundError:
        raise MapError(f"map file not found: {path}") from None
    except (UnidentifiedImageError, OSError, ValueError, SyntaxError) as exc:
        raise MapError(f"cannot read map image {path}: {exc}") from None
    except Image.DecompressionBombError as exc:
        raise MapError(f"map image {path} is too large to read safely: {exc}") from None


UNKNOWN_GREY = 205
"""map_server's grey for unknown cells in the images it saves."""
UNKNOWN_CHOICES = ("occupied", "free")


def _check_unknown(unknown: str | None) -> None:
    if unknown is not None and unknown not in UNKNOWN_CHOICES:
        raise MapError(f"unknown must be one of {', '.join(UNKNOWN_CHOICES)}, got {unknown!r}")


def load_image(
    path: str | os.PathLike[str], *, threshold: int = 128, unknown: str | None = None
) -> OccupancyMap:
    """Load an image map: grey level < ``threshold`` is occupied (see the module docstring
    for ``unknown``)."""
    p = Path(path)
    if not 0 < threshold <= 255:
        raise MapError(f"threshold must be in 1..255, got {threshold}")
    _check_unknown(unknown)
    if unknown is not None and p.suffix.lower() != ".pgm":
        raise MapError(
            f"--unknown does not apply to {p.suffix} maps ({p}): they hold no unknown cells; "
            "only ROS YAML maps and .pgm images do"
        )
    grey = _read_grey(p)
    occupied = grey < threshold
    marked = grey == UNKNOWN_GREY if p.suffix.lower() == ".pgm" else None
    if marked is not None and marked.any():
        if unknown is None:
            log.warning(
                "%s holds %d pixels of map_server's unknown grey (205), read as %s by the "
                "grey threshold; load the map's .yaml, or say --unknown occupied|free",
                p,
                int(marked.sum()),
                "free" if UNKNOWN_GREY >= threshold else "occupied",
            )
        else:
            occupied = np.where(marked, unknown == "occupied", occupied)
        return OccupancyMap(occupied, name=p.stem, unknown=marked)
    return OccupancyMap(occupied, name=p.stem)


def load_npy(path: str | os.PathLike[str]) -> OccupancyMap:
    """Load a ``.npy`` array; nonzero = occupied."""
    p = Path(path)
    try:
        arr = np.load(p, allow_pickle=False)
    except FileNotFoundError:
        raise MapError(f"map file not found: {p}") from None
    except (ValueError, OSError, EOFError) as exc:
        raise MapError(f"cannot read map array {p}: {exc}") from None
    if arr.ndim != 2 or arr.size == 0:
        raise MapError(f"map array {p} must be 2-D and non-empty, got shape {arr.shape}")
    if not (np.issubdtype(arr.dtype, np.number) or arr.dtype == np.bool_):
        raise MapError(f"map array {p} has non-numeric dtype {arr.dtype}")
    if np.issubdtype(arr.dtype, np.complexfloating):
        raise MapError(f"map array {p} has complex dtype {arr.dtype}")
    if np.issubdtype(arr.dtype, np.floating) and not np.all(np.isfinite(arr)):
        raise MapError(f"map array {p} holds NaN or inf: neither free nor occupied")
    return OccupancyMap(arr != 0, name=p.stem)


def _transparent(path: Path) -> NDArray[np.bool_]:
    """Fully transparent pixels (map_server's unknown cells in ``scale`` mode)."""
    with Image.open(path) as im:
        if im.mode in ("RGBA", "LA", "PA") or "transparency" in im.info:
            return np.asarray(im.convert("RGBA"))[..., 3] == 0
        return np.zeros((im.height, im.width), dtype=bool)


def load_ros_yaml(
    path: str | os.PathLike[str], *, unknown: str | None = "occupied"
) -> OccupancyMap:
    """Load a ROS ``map_server`` YAML + image pair (unknown cells occupied by default)."""
    p = Path(path)
    _check_unknown(unknown)
    try:
        meta = yaml.safe_load(p.read_text())
    except FileNotFoundError:
        raise MapError(f"map file not found: {p}") from None
    except (OSError, UnicodeDecodeError, yaml.YAMLError) as exc:
        raise MapError(f"cannot read map YAML {p}: {exc}") from None
    if not isinstance(meta, dict):
        raise MapError(f"map YAML {p} is not a mapping")
    missing = [k for k in ("image", "resolution", "origin") if k not in meta]
    if missing:
        raise MapError(f"map YAML {p} lacks required key(s): {', '.join(missing)}")

    def number(key: str, value: Any) -> float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise MapError(f"map YAML {p}: {key} must be a number, got {value!r}")
        try:
            return float(value)
        except OverflowError:
            raise MapError(f"map YAML {p}: {key} is out of range: {value!r}") from None

    resolution = number("resolution", meta["resolution"])
    if not isinstance(meta["origin"], list):
        raise MapError(f"map YAML {p}: origin must be [x, y, yaw], got {meta['origin']!r}")
    origin = [number("origin", v) for v in meta["origin"]]
    negate_value = meta.get("negate", 0)
    if negate_value not in (0, 1) or isinstance(negate_value, float):  # True == 1: allowed
        raise MapError(f"map YAML {p}: negate must be 0 or 1, got {negate_value!r}")
    negate = int(negate_value)
    occ_t = number("occupied_thresh", meta.get("occupied_thresh", 0.65))
    free_t = number("free_thresh", meta.get("free_thresh", 0.196))
    if len(origin) == 2:
        origin.append(0.0)
    if len(origin) != 3 or not all(math.isfinite(v) for v in origin):
        raise MapError(f"map YAML {p}: origin must be [x, y, yaw], got {meta['origin']}")
    if not (resolution > 0 and math.isfinite(resolution)):
        raise MapError(f"map YAML {p}: resolution must be positive, got {meta['resolution']}")
    if not 0 <= free_t <= occ_t <= 1:
        raise MapError(
            f"map YAML {p}: need 0 <= free_thresh <= occupied_thresh <= 1, got {free_t} and {occ_t}"
        )
    image_path = Path(str(meta["image"]))
    if not image_path.is_absolute():
        image_path = p.parent / image_path
    mode = str(meta.get("mode", "trinary")).lower()
    if mode not in ("trinary", "scale", "raw"):
        raise MapError(f"map YAML {p}: mode must be trinary, scale or raw, got {meta['mode']!r}")
    grey = _read_grey(image_path).astype(np.float64)
    if mode == "raw":
        # map_server raw: the pixel is the occupancy value itself (0-100); above 100 unknown
        occupied = (grey >= occ_t * 100.0) & (grey <= 100.0)
        free = grey <= free_t * 100.0
        marked = grey > 100.0
    else:
        # occupancy probability p = (255 - v) / 255, or v / 255 when negated
        prob = grey / 255.0 if negate else (255.0 - grey) / 255.0
        occupied = prob > occ_t
        free = prob < free_t
        if mode == "trinary":
            marked = ~occupied & ~free
        else:  # scale: in-between values are known partial occupancy; transparency is unknown
            marked = _transparent(image_path)
    # in-between cells that are not unknown (scale, raw) are partly occupied: obstacles
    between = ~occupied & ~free & ~marked
    grid = occupied | between | (marked if unknown in (None, "occupied") else False)
    frame = WorldFrame(
        resolution=resolution, origin=(origin[0], origin[1], origin[2]), height=grid.shape[0]
    )
    return OccupancyMap(grid, frame=frame, name=p.stem, unknown=marked)


_MOVINGAI_FREE = frozenset(".GS")


def load_movingai(path: str | os.PathLike[str]) -> OccupancyMap:
    """Load a MovingAI ``.map`` file (``type``, ``height``, ``width``, ``map`` header)."""
    p = Path(path)
    try:
        lines = p.read_text().splitlines()
    except FileNotFoundError:
        raise MapError(f"map file not found: {p}") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise MapError(f"cannot read MovingAI map {p}: {exc}") from None
    header: dict[str, str] = {}
    i = 0
    while i < len(lines) and lines[i].strip().lower() != "map":
        parts = lines[i].split()
        if len(parts) == 2:
            header[parts[0].lower()] = parts[1]
        i += 1
    try:
        h, w = int(header["height"]), int(header["width"])
    except (KeyError, ValueError):
        raise MapError(f"MovingAI map {p} lacks a valid height/width header") from None
    if h < 1 or w < 1:
        raise MapError(f"MovingAI map {p}: height and width must be >= 1, got {h} and {w}")
    rows = [ln.rstrip("\r\n") for ln in lines[i + 1 : i + 1 + h]]
    if i >= len(lines) or len(rows) != h or any(len(r) < w for r in rows):
        raise MapError(f"MovingAI map {p}: expected {h} rows of {w} cells after 'map'")
    for k, r in enumerate(rows):
        if len(r.rstrip()) > w:  # never cut a row short in silence
            raise MapError(
                f"MovingAI map {p} line {i + 2 + k}: {len(r.rstrip())} cells, the header says "
                f"width {w}"
            )
    extra = [k for k in range(i + 1 + h, len(lines)) if lines[k].strip()]
    if extra:
        raise MapError(
            f"MovingAI map {p} line {extra[0] + 1}: more rows than the header's height {h}"
        )
    grid = np.array([[ch not in _MOVINGAI_FREE for ch in r[:w]] for r in rows], dtype=bool)
    return OccupancyMap(grid, name=p.stem)


_LOADERS: dict[str, Callable[..., OccupancyMap]] = {
    **{s: load_image for s in IMAGE_SUFFIXES},
    ".npy": load_npy,
    ".yaml": load_ros_yaml,
    ".yml": load_ros_yaml,
    ".map": load_movingai,
}


def load_map(path: str | os.PathLike[str], **options: Any) -> OccupancyMap:
    """Load a map, choosing the reader by suffix (see the module docstring).

    Raises:
        MapError: the file is missing, unreadable, corrupt or of an unknown format.
    """
    p = Path(path)
    loader = _LOADERS.get(p.suffix.lower())
    if loader is None:
        raise MapError(
            f"unknown map format {p.suffix!r} for {p}; known: {', '.join(sorted(_LOADERS))}"
        )
    if not p.exists():
        raise MapError(f"map file not found: {p}")
    accepted = inspect.signature(loader).parameters
    for name in options:
        if name not in accepted:
            takes = ", ".join(
                s for s, f in sorted(_LOADERS.items()) if name in inspect.signature(f).parameters
            )
            raise MapError(f"--{name} does not apply to {p.suffix} maps ({p}); only to {takes}")
    return loader(p, **options)


def save_png(m: OccupancyMap, path: str | os.PathLike[str]) -> None:
    """Save as an 8-bit PNG: obstacles black (0), free white (255)."""
    img = np.where(m.occupied, 0, 255).astype(np.uint8)
    with atomic_path(path, suffix=".png") as tmp:
        Image.fromarray(img).save(tmp, format="PNG")


def save_ros_yaml(m: OccupancyMap, path: str | os.PathLike[str]) -> Path:
    """Save as a ROS ``map_server`` pair: ``NAME.yaml`` and ``NAME.pgm`` beside it.

    Returns the path of the image written.
    """
    yaml_path = check_writable(path)
    pgm_path = yaml_path.with_suffix(".pgm")
    frame = m.frame or WorldFrame(resolution=1.0, origin=(0.0, 0.0, 0.0), height=m.height)
    meta = {
        "image": pgm_path.name,
        "resolution": frame.resolution,
        "origin": [float(v) for v in frame.origin],
        "negate": 0,
        "occupied_thresh": 0.65,
        "free_thresh": 0.196,
        "mode": "trinary",
    }
    img = np.where(m.occupied, 0, 254).astype(np.uint8)
    with atomic_path(pgm_path, suffix=".pgm") as tmp_img, atomic_path(yaml_path) as tmp_yaml:
        Image.fromarray(img).save(tmp_img, format="PPM")
        tmp_yaml.write_text(yaml.safe_dump(meta, sort_keys=False))
    return pgm_path
