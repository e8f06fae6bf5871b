"""Training the distance-field network with the same loop, checkpoints and resume
as S&Reg.  Each test runs on 64 px maps (a tiny network of input size 64) by default, and on
256 px maps, the network's input size, in the slow set."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch

from sandreg.data.build import derive_fields, generate_dataset
from sandreg.data.generate import GeneratorConfig
from sandreg.data.store import Dataset
from sandreg.models.checkpoint import CheckpointError, load_model, read_checkpoint
from sandreg.models.field import FieldNet
from sandreg.train.data import FieldTensors
from sandreg.train.loop import TrainConfig, TrainError, train

TINY = {"encoder_channels": (4, 8, 8, 8, 8)}


@pytest.fixture(
    scope="module", params=[64, pytest.param(256, marks=pytest.mark.slow)], ids=["64px", "256px"]
)
def size(request) -> int:
    return request.param


@pytest.fixture(scope="module")
def data(tmp_path_factory, size):
    root = tmp_path_factory.mktemp(f"fielddata{size}")
    config = GeneratorConfig(families=("blocks",), size=size)
    generate_dataset(root / "src", 24, seed=5, config=config, workers=1)
    derive_fields(root / "src", root / "fields", workers=1)
    _SIZE[str(root / "src")] = _SIZE[str(root / "fields")] = size
    return str(root / "src"), str(root / "fields")


_SIZE: dict[str, int] = {}  # each dataset folder's map size


def _cfg(data: str, out, epochs: int) -> TrainConfig:
    size = _SIZE[data]
    return TrainConfig(
        data=[data],
        out=str(out),
        epochs=epochs,
        batch_size=4,
        max_val=8,
        precision="fp32",
        model_overrides=TINY if size == 256 else {**TINY, "input_size": size},
        threads=1,
        model="field",
    )


def test_field_tensors_hold_the_exact_field_of_the_start(data, size) -> None:
    _, fields = data
    ds = Dataset.open(fields)
    idx = ds.split("train")[:3]
    items = FieldTensors([(ds, idx)])
    for j, k in enumerate(idx):
        s = ds[int(k)]
        img, target, _, _ = items[j]
        assert img.shape == (2, size, size) and target.shape == (1, size, size)
        assert torch.equal(img[0] == 0, torch.from_numpy(s.occupied))
        want = s.distance_field / np.hypot(size, size)
        np.testing.assert_allclose(target[0].numpy(), want, rtol=1e-6)
        cx, cy = s.start.astype(int)
        assert img[1, cy, cx] == 1.0 and float(target[0, cy, cx]) < 2 / np.hypot(size, size)


def test_field_model_trains_resumes_and_loads(data, tmp_path) -> None:
    _, fields = data
    first = train(_cfg(fields, tmp_path / "a", 1), progress=False)
    assert {"train_rel", "train_grad", "val_rel", "val_grad"} <= set(first)
    assert 0 < first["val_median_rel_error"] < 10
    train(_cfg(fields, tmp_path / "a", 2), resume=True, progress=False)
    doc = read_checkpoint(tmp_path / "a" / "last.pt", "field")
    assert doc["model_name"] == "field" and doc["epoch"] == 2
    assert doc["train_config"]["model"] == "field"
    model = load_model(tmp_path / "a" / "last.pt", model_name="field")
    assert isinstance(model, FieldNet)
    with pytest.raises(CheckpointError, match="not a sandreg S&Reg checkpoint"):
        load_model(tmp_path / "a" / "last.pt")
    # an S&Reg run cannot resume a field run, nor start from its weights
    sreg = dataclasses.replace(_cfg(fields, tmp_path / "a", 3), model="sreg", model_overrides={})
    with pytest.raises(TrainError, match="--model"):
        train(sreg, resume=True, progress=False)
    init = dataclasses.replace(sreg, out=str(tmp_path / "b"), init=str(tmp_path / "a/last.pt"))
    with pytest.raises(TrainError, match="--init"):
        train(init, progress=False)
    assert not (tmp_path / "b").exists()  # refused before anything was made


def test_field_model_needs_datasets_with_fields(data, tmp_path) -> None:
    plain, _ = data
    with pytest.raises(TrainError, match="sandreg data fields"):
        train(_cfg(plain, tmp_path / "c", 1), progress=False)
