from __future__ import annotations

import shutil

import numpy as np
import pytest

from sandreg.data.build import export_cemp
from sandreg.data.cemp import CempSplit
from sandreg.data.store import DataError
from sandreg.geometry import path_free


def _copy_cases(src, dst, cases, with_label=True) -> None:
    for sub, suffix in (
        ("MAP [BINARY]", ".jpg"),
        ("COORDINATE [TARGET&GOAL]", ".txt"),
        ("PATH [COST]", ".txt"),
        ("PATH [30PIXEL]", ".jpg"),
    ):
        if sub == "PATH [30PIXEL]" and not with_label:
            continue
        (dst / sub).mkdir(parents=True, exist_ok=True)
        for c in cases:
            shutil.copy(src / sub / f"{c}{suffix}", dst / sub / f"{c}{suffix}")


def test_reads_original_layout(cemp_root) -> None:
    split = CempSplit(cemp_root / "TEST" / "SEEN")
    assert len(split) == 1200
    case = split.read(0)
    assert case.occupied.shape == (201, 201)
    # CEMP's x is the row: the first goal of case 0 is "31 22" -> pixel centre (22.5, 31.5)
    assert case.start.tolist() == [22.5, 31.5]
    s = split.sample(0)
    assert s.occupied.shape == (256, 256) and s.scale == pytest.approx(256 / 201)
    assert path_free(s.occupied, s.path)
    assert s.length / s.scale == pytest.approx(s.source_length, rel=0.01)
    assert s.reference_cost >= s.source_length * 0.999
    label = split.label(0)
    assert label is not None and label.shape == (201, 201)


def test_any_number_of_cases_and_export(cemp_root, tmp_path) -> None:
    _copy_cases(cemp_root / "TRAIN", tmp_path / "mini", [5, 17, 3505], with_label=False)
    split = CempSplit(tmp_path / "mini")
    assert split.cases == [5, 17, 3505]
    ds = export_cemp(tmp_path / "mini", tmp_path / "out", workers=1)
    # case 3505's goals meet only through a diagonal pinch: reported, not exported
    assert len(ds) == 2 and [d["case"] for d in ds.manifest["skipped"]] == [3505]
    assert [ds[0].case, ds[1].case] == [5, 17]
    assert np.isfinite(ds[0].reference_cost)


def test_missing_files_are_named(cemp_root, tmp_path) -> None:
    _copy_cases(cemp_root / "TEST" / "SEEN", tmp_path / "s", [0, 1])
    (tmp_path / "s" / "PATH [COST]" / "1.txt").unlink()
    split = CempSplit(tmp_path / "s")
    with pytest.raises(DataError, match=r"PATH \[COST\]/1\.txt"):
        split.read(1)
    shutil.rmtree(tmp_path / "s" / "COORDINATE [TARGET&GOAL]")
    with pytest.raises(DataError, match="COORDINATE"):
        CempSplit(tmp_path / "s")
    with pytest.raises(DataError, match="not found"):
        CempSplit(tmp_path / "nope")


@pytest.mark.parametrize("coords", ["nan 5 7 9", "5 5 201 9", "-1 5 7 9", "5 5 7 inf"])
def test_coordinates_off_the_map_are_refused_naming_the_file(tmp_path, coords: str) -> None:
    from PIL import Image

    from sandreg.data.cemp import COORD_DIR, COST_DIR, MAP_DIR

    for d in (MAP_DIR, COORD_DIR, COST_DIR):
        (tmp_path / d).mkdir()
    Image.fromarray(np.full((201, 201), 255, np.uint8)).save(tmp_path / MAP_DIR / "0.jpg")
    (tmp_path / COORD_DIR / "0.txt").write_text(coords)
    (tmp_path / COST_DIR / "0.txt").write_text("10.0")
    with pytest.raises(DataError, match=r"0\.txt: .* is not a pixel of the 201x201 map"):
        CempSplit(tmp_path).read(0)
