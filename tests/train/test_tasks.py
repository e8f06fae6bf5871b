"""The training tasks: one contract every registered task keeps (the trainer relies on it
alone), and the registry's refusal of a kind without one."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch

from sandreg.data.build import derive_fields, generate_dataset
from sandreg.data.generate import GeneratorConfig
from sandreg.data.store import Dataset
from sandreg.models.kinds import MODEL_KINDS, get_kind
from sandreg.train.config import TrainConfig, TrainError
from sandreg.train.loop import build_datasets, validate
from sandreg.train.tasks import TASKS, Loss, task_for

TINY = {
    "sreg": {
        "input_size": 64,
        "encoder_channels": (4, 8, 8, 8, 8),
        "head_channels": (4, 4, 4, 4),
        "head_hidden": 16,
    },
    "field": {"input_size": 64, "encoder_channels": (4, 8, 8, 8, 8)},
}


@pytest.fixture(scope="module")
def folders(tmp_path_factory) -> dict[str, str]:
    """A dataset folder each task trains on: 10 maps of 64 px, and their distance fields."""
    root = tmp_path_factory.mktemp("tasks")
    config = GeneratorConfig(families=("blocks",), size=64)
    generate_dataset(root / "pairs", 10, seed=3, config=config, workers=1)
    derive_fields(root / "pairs", root / "fields", workers=1)
    return {"sreg": str(root / "pairs"), "field": str(root / "fields")}


def _cfg(name: str, data: str, **kw: object) -> TrainConfig:
    return TrainConfig(
        data=[data], out="unused", model=name, model_overrides=TINY[name], batch_size=3, **kw
    )


def test_every_kind_of_network_has_a_task() -> None:
    assert TASKS.names() == MODEL_KINDS.names()
    for name in TASKS.names():
        assert TASKS.get(name).name == name


def test_an_unknown_model_is_refused_naming_the_known() -> None:
    with pytest.raises(TrainError, match=r"--model: unknown model 'nope'; choose from field, sreg"):
        task_for(TrainConfig(data=[], out="unused", model="nope"))


@pytest.mark.parametrize("name", sorted(TINY))
def test_a_task_builds_trains_and_validates_its_network(name, folders) -> None:
    cfg = _cfg(name, folders[name])
    task = task_for(cfg)
    assert task.name == name and task.kind is get_kind(name)
    model_cfg = task.model_config()
    assert model_cfg.input_size == 64
    assert model_cfg == dataclasses.replace(
        get_kind(name).load("presets").get("compact"), **TINY[name]
    )
    torch.manual_seed(0)
    net = task.build_network(model_cfg)
    assert isinstance(net, get_kind(name).load("network"))
    data = build_datasets(cfg, task)
    assert data.checksums == [Dataset.open(folders[name]).checksum]
    assert len(data.train) == len(Dataset.open(folders[name]).split("train"))
    assert data.train.augment and not data.val.augment
    batch = task.collate(data.train, np.arange(3), "cpu")
    assert batch.image.shape == (3, get_kind(name).in_channels, 64, 64)
    assert batch.image.is_contiguous(memory_format=torch.channels_last)
    out = net(batch.image)
    loss = task.loss(out, batch)
    assert isinstance(loss, Loss) and loss.total.ndim == 0 and torch.isfinite(loss.total)
    assert next(iter(loss.terms)) == "total" and loss.terms["total"] is loss.total
    loss.total.backward()
    assert all(p.grad is not None for p in net.parameters() if p.requires_grad)
    per_sample = task.sample_metrics(out, batch, data.train)
    assert per_sample and all(len(v) == 3 for v in per_sample.values())
    metrics = validate(task, net, data.val, "cpu", "fp32")
    assert {f"val_{k}" for k in loss.terms} | {"val_median_rel_error"} <= set(metrics)
    assert task.best_metric in metrics
    assert all(np.isfinite(v) for v in metrics.values())
    assert net.training  # validation leaves the network in training mode


def test_the_field_task_needs_datasets_with_fields(folders) -> None:
    cfg = _cfg("field", folders["sreg"])
    with pytest.raises(TrainError, match=r"--model field: .*sandreg data fields"):
        build_datasets(cfg, task_for(cfg))


def test_the_sreg_task_adds_the_path_masks_for_the_path_term(folders) -> None:
    plain = task_for(_cfg("sreg", folders["sreg"]))
    with_paths = task_for(_cfg("sreg", folders["sreg"], alphas=(1.0, 1.0, 0.1, 0.5)))
    assert plain.collate(build_datasets(plain.cfg, plain).val, np.arange(1), "cpu").path is None
    val = build_datasets(with_paths.cfg, with_paths).val
    batch = with_paths.collate(val, np.arange(1), "cpu")
    assert batch.path is not None and batch.path.shape == batch.region.shape
    assert float(batch.path.sum()) > 0
