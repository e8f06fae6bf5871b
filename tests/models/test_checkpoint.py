"""Checkpoints carry a checksum that loading verifies; damaged or mismatched checkpoints are
refused in one line (exit 2 from the command line), never loaded or shown as a traceback."""

from __future__ import annotations

import dataclasses
import shutil
import zipfile
from pathlib import Path

import pytest
import torch

from clirun import sandreg
from sandreg.models import checkpoint as ckpt
from sandreg.models.checkpoint import (
    SEAL_MAGIC,
    CheckpointError,
    load_model,
    read_checkpoint,
    save_checkpoint,
)
from sandreg.models.sreg import SRegConfig, SRegNet

TINY = SRegConfig(
    input_size=64, encoder_channels=(4, 8, 8, 8, 8), head_channels=(4, 4, 4, 4), head_hidden=16
)


@pytest.fixture
def saved(tmp_path) -> Path:
    torch.manual_seed(0)
    path = tmp_path / "m.pt"
    save_checkpoint(path, SRegNet(TINY), epoch=3)
    return path


def _flip(path: Path, pos: int, out: Path) -> Path:
    raw = bytearray(path.read_bytes())
    raw[pos] ^= 0x01
    if out.is_file() and out.stat().st_size == len(raw):
        with open(out, "r+b") as fh:  # overwritten in place: a file truncated and written
            fh.write(raw)  # again is flushed to disk at close (ext4), 700 times a test
    else:
        out.write_bytes(bytes(raw))
    return out


def test_a_sealed_checkpoint_is_still_a_plain_torch_file(saved) -> None:
    assert zipfile.ZipFile(saved).comment.startswith(SEAL_MAGIC)
    plain = torch.load(saved, weights_only=True)
    assert plain["epoch"] == 3
    model = load_model(saved)
    for k, v in SRegNet(TINY).state_dict().items():
        assert model.state_dict()[k].shape == v.shape


def test_every_flipped_byte_is_refused(saved, tmp_path) -> None:
    size = saved.stat().st_size
    # the first and last 200 bytes (zip headers, end record, the seal) and 300 more spread
    # over the whole file (the pickle, every tensor's data, padding)
    positions = sorted(
        set(range(200)) | set(range(size - 200, size)) | set(range(0, size, max(1, size // 300)))
    )
    loaded = []
    for pos in positions:
        bad = _flip(saved, pos, tmp_path / "bad.pt")
        try:
            read_checkpoint(bad)
        except CheckpointError as exc:
            assert "\n" not in str(exc) and str(bad) in str(exc)
        else:
            loaded.append(pos)
    assert loaded == [], f"flipped bytes at {loaded[:10]} were not noticed"


def test_a_truncated_checkpoint_is_refused(saved, tmp_path) -> None:
    raw = saved.read_bytes()
    for n in (0, 10, len(raw) // 2, len(raw) - 1):
        bad = tmp_path / "cut.pt"
        bad.write_bytes(raw[:n])
        with pytest.raises(CheckpointError):
            read_checkpoint(bad)


def test_missing_keys_and_wrong_shapes_are_one_line(tmp_path) -> None:
    model = SRegNet(TINY)
    state = model.state_dict()
    first = next(iter(state))
    doc = ckpt.checkpoint_doc(model)
    del doc["state_dict"][first]
    ckpt.write_checkpoint_file(tmp_path / "missing.pt", doc)
    with pytest.raises(CheckpointError, match=f"missing {first}") as err:
        load_model(tmp_path / "missing.pt")
    assert "\n" not in str(err.value)

    doc = ckpt.checkpoint_doc(model)
    doc["state_dict"][first] = torch.zeros(3, 2)
    ckpt.write_checkpoint_file(tmp_path / "shape.pt", doc)
    with pytest.raises(CheckpointError, match=rf"wrong shape {first} \(file \[3, 2\]"):
        load_model(tmp_path / "shape.pt")

    doc = ckpt.checkpoint_doc(model)
    doc["config"] = {**dataclasses.asdict(TINY), "bogus": 1}
    ckpt.write_checkpoint_file(tmp_path / "config.pt", doc)
    with pytest.raises(CheckpointError, match="broken model configuration"):
        load_model(tmp_path / "config.pt")

    doc = ckpt.checkpoint_doc(model)
    del doc["state_dict"]
    ckpt.write_checkpoint_file(tmp_path / "nostate.pt", doc)
    with pytest.raises(CheckpointError, match="no 'state_dict'"):
        load_model(tmp_path / "nostate.pt")


def test_an_unsealed_checkpoint_is_refused(tmp_path) -> None:
    path = tmp_path / "old.pt"
    torch.save(ckpt.checkpoint_doc(SRegNet(TINY)), path)  # a plain torch.save: no seal
    with pytest.raises(CheckpointError, match="carries no checksum"):
        load_model(path)


def test_the_shipped_weights_are_checked_against_their_digest(tmp_path, monkeypatch) -> None:
    shipped = ckpt.shipped_weights_path()
    read_checkpoint(shipped)  # intact
    copy = tmp_path / "weights" / ckpt.SHIPPED_WEIGHTS
    copy.parent.mkdir()
    shutil.copyfile(shipped, copy)
    monkeypatch.setattr(ckpt, "shipped_weights_path", lambda: copy)
    read_checkpoint(copy)
    _flip(copy, copy.stat().st_size // 2, copy)
    with pytest.raises(CheckpointError, match="shipped weights .* corrupted"):
        load_model()


def _cli(*args: str):
    """``sandreg ARGS``, run in this process (tests/clirun.py)."""
    return sandreg(*args)


def test_the_command_line_refuses_a_flipped_byte_in_one_line(saved, tmp_path) -> None:
    bad = _flip(saved, saved.stat().st_size // 2, tmp_path / "bad.pt")
    r = _cli("export-onnx", "--weights", str(bad), "--out", str(tmp_path / "m.onnx"))
    assert r.returncode == 2, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "checksum mismatch" in lines[0] and str(bad) in lines[0]
    assert not (tmp_path / "m.onnx").exists()


def test_the_command_line_refuses_a_wrong_shape_in_one_line(tmp_path) -> None:
    model = SRegNet(TINY)
    doc = ckpt.checkpoint_doc(model)
    key = next(iter(doc["state_dict"]))
    doc["state_dict"][key] = torch.zeros(1)
    ckpt.write_checkpoint_file(tmp_path / "shape.pt", doc)
    r = _cli("export-onnx", "--weights", str(tmp_path / "shape.pt"), "--out", str(tmp_path / "x"))
    assert r.returncode == 2, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and f"wrong shape {key}" in lines[0], r.stderr
