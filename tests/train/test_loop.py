"""The training loop: resume and its refusals, --init, the path-recall term, DDP.

The tests on 256 px maps (the network's input size) are slow; the default run has smaller
versions of each on 64 px maps, around one run of one epoch that none of them changes."""

from __future__ import annotations

import csv
import os
import subprocess
import sys

import pytest
import torch
from traindata import train_data

from sandreg.data.build import generate_dataset
from sandreg.data.generate import GeneratorConfig
from sandreg.models.checkpoint import read_checkpoint
from sandreg.train.config import TrainConfig, TrainError, check_settings, recorded_config
from sandreg.train.loop import train

TINY = {"encoder_channels": (4, 8, 8, 8, 8), "head_channels": (4, 4, 4, 4), "head_hidden": 16}


@pytest.fixture(scope="module")
def tiny_data(tmp_path_factory):
    root = tmp_path_factory.mktemp("data") / "ds"
    generate_dataset(
        root,
        40,
        seed=11,
        config=GeneratorConfig(families=("blocks", "gaps")),
        shard_size=20,
        workers=1,
    )
    return str(root)


def _cfg(data: str, out, epochs: int) -> TrainConfig:
    return TrainConfig(
        data=[data],
        out=str(out),
        epochs=epochs,
        batch_size=8,
        max_val=8,
        precision="fp32",
        model_overrides=TINY,
        threads=1,
    )


@pytest.mark.slow
def test_resumed_run_continues_identically(tiny_data, tmp_path) -> None:
    straight = train(_cfg(tiny_data, tmp_path / "a", 2), progress=False)
    train(_cfg(tiny_data, tmp_path / "b", 1), progress=False)
    resumed = train(_cfg(tiny_data, tmp_path / "b", 2), resume=True, progress=False)
    a = read_checkpoint(tmp_path / "a" / "last.pt")["state_dict"]
    b = read_checkpoint(tmp_path / "b" / "last.pt")["state_dict"]
    for k in a:
        assert torch.equal(a[k], b[k]), k
    assert straight["val_total"] == resumed["val_total"]
    rows = list(csv.DictReader(open(tmp_path / "b" / "metrics.csv")))
    assert [r["epoch"] for r in rows] == ["1", "2"]
    doc = read_checkpoint(tmp_path / "b" / "last.pt")
    for key in ("optimizer", "scheduler", "rng", "data_checksum", "train_config", "config"):
        assert key in doc
    assert (tmp_path / "b" / "best.pt").is_file()


@pytest.mark.slow
def test_resume_refuses_other_data(tiny_data, tmp_path) -> None:
    """No checkpoint; a checkpoint trained on other data (another dataset, or one more mixed
    in); another model: each refused, and the run's files are left as they were."""
    import dataclasses

    with pytest.raises(TrainError, match="no checkpoint"):
        train(_cfg(tiny_data, tmp_path / "none", 1), resume=True, progress=False)
    out = tmp_path / "run"
    train(_cfg(tiny_data, out, 1), progress=False)
    before = {f.name: f.read_bytes() for f in out.iterdir() if f.is_file()}
    assert {"last.pt", "best.pt", "metrics.csv"} <= set(before)
    other = tmp_path / "other"
    generate_dataset(other, 12, seed=12, config=GeneratorConfig(families=("blocks",)), workers=1)
    for data in ([str(other)], [tiny_data, str(other)]):
        cfg = dataclasses.replace(_cfg(tiny_data, out, 2), data=data)
        with pytest.raises(TrainError, match=r"last\.pt was trained on other data"):
            train(cfg, resume=True, progress=False)
    bigger = dataclasses.replace(
        _cfg(tiny_data, out, 2), model_overrides={**TINY, "head_hidden": 32}
    )
    with pytest.raises(TrainError, match="head_hidden 32"):
        train(bigger, resume=True, progress=False)
    after = {f.name: f.read_bytes() for f in out.iterdir() if f.is_file()}
    assert after == before
    # the same data still resumes (the refusals above are about the data, not any resume)
    train(_cfg(tiny_data, out, 2), resume=True, progress=False)
    assert read_checkpoint(out / "last.pt")["epoch"] == 2


@pytest.mark.slow
def test_resume_refuses_a_changed_setting_naming_it(tiny_data, tmp_path) -> None:
    import dataclasses

    train(_cfg(tiny_data, tmp_path / "run", 1), progress=False)
    before = (tmp_path / "run" / "last.pt").read_bytes()
    for change, option in (
        ({"lr": 0.1}, "--lr 0.1"),
        ({"batch_size": 4}, "--batch-size 4"),
        ({"augment": False}, "--no-augment"),
        ({"alphas": (1.0, 1.0, 1.0)}, "--alphas"),
    ):
        cfg = dataclasses.replace(_cfg(tiny_data, tmp_path / "run", 2), **change)
        with pytest.raises(TrainError, match=option):
            train(cfg, resume=True, progress=False)
    assert (tmp_path / "run" / "last.pt").read_bytes() == before
    # what may change: the number of epochs and the threads
    cfg = dataclasses.replace(_cfg(tiny_data, tmp_path / "run", 2), threads=2)
    train(cfg, resume=True, progress=False)
    doc = read_checkpoint(tmp_path / "run" / "last.pt")
    assert doc["epoch"] == 2 and doc["train_config"]["threads"] == 2


@pytest.mark.slow
def test_ddp_gloo_two_processes(tiny_data, tmp_path) -> None:
    out = tmp_path / "ddp"
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    cmd = [
        sys.executable,
        "-m",
        "torch.distributed.run",
        "--nproc_per_node=2",
        "--master_port=29533",
        "-m",
        "sandreg",
        "train",
        "--data",
        tiny_data,
        "--out",
        str(out),
        "--epochs",
        "1",
        "--batch-size",
        "4",
        "--max-val",
        "8",
        "--precision",
        "fp32",
        "--threads",
        "1",
        "--set",
        "encoder_channels=[4,8,8,8,8]",
        "--set",
        "head_channels=[4,4,4,4]",
        "--set",
        "head_hidden=16",
    ]
    r = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=300)
    assert r.returncode == 0, r.stderr[-3000:]
    doc = read_checkpoint(out / "last.pt")
    assert doc["epoch"] == 1


@pytest.mark.slow
def test_path_recall_weight_trains_on_the_exact_paths(tiny_data, tmp_path) -> None:
    import dataclasses

    import numpy as np

    from sandreg.data.store import Dataset
    from sandreg.train.data import PairTensors, path_pixels

    ds = Dataset.open(tiny_data)
    idx = ds.split("train")[:5]
    items = PairTensors([(ds, idx)], paths=True)
    for j, k in enumerate(idx):
        s = ds[int(k)]
        target = items[j][1].numpy()
        assert target.shape == (2, 256, 256)
        assert np.array_equal(target[0], s.region.astype(np.float32))
        mask = path_pixels(s.path, 256, 256)
        assert np.array_equal(target[1], mask)
        # the path mask marks the goals' pixels and lies inside the band label
        for x, y in (s.start, s.goal):
            assert mask[int(y), int(x)] == 1
        assert (target[0][mask > 0] == 1).mean() > 0.95
    cfg = dataclasses.replace(_cfg(tiny_data, tmp_path / "p", 1), alphas=(1.0, 1.0, 0.1, 0.5))
    row = train(cfg, progress=False)
    assert 0.0 < row["val_path"] < 1.0 and 0.0 < row["train_path"] < 1.0
    plain = train(_cfg(tiny_data, tmp_path / "q", 1), progress=False)
    assert plain["val_path"] == 0.0  # no mask, no term


@pytest.mark.slow
def test_init_starts_from_a_checkpoint_and_is_recorded(tiny_data, tmp_path) -> None:
    """--init: the run's first step starts from the given weights, not the seed's; the
    setting (and the path floor) is recorded and fixed on resume; another model's
    checkpoint is refused in one line."""
    import dataclasses

    from sandreg.models.sreg import SRegNet

    train(_cfg(tiny_data, tmp_path / "base", 1), progress=False)
    base = str(tmp_path / "base" / "last.pt")
    # zero epochs of change: a run whose learning rate is ~0 keeps the weights it starts from
    cfg = dataclasses.replace(
        _cfg(tiny_data, tmp_path / "ft", 1), init=base, lr=1e-12, path_floor=0.0
    )
    train(cfg, progress=False)
    start = read_checkpoint(base)["state_dict"]
    tuned = read_checkpoint(tmp_path / "ft" / "last.pt")
    conv = next(k for k in start if k.endswith("weight") and start[k].ndim == 4)
    assert torch.allclose(start[conv], tuned["state_dict"][conv], atol=1e-6)
    fresh = SRegNet(dataclasses.replace(SRegNet().config, **TINY)).state_dict()[conv]
    assert not torch.allclose(start[conv], fresh, atol=1e-3)  # the seed alone differs
    assert tuned["train_config"]["init"] == base
    assert tuned["train_config"]["path_floor"] == 0.0
    for change, option in (({"init": None}, "--init"), ({"path_floor": 0.02}, "--path-floor")):
        again = dataclasses.replace(cfg, epochs=2, **change)
        with pytest.raises(TrainError, match=option):
            train(again, resume=True, progress=False)
    other = dataclasses.replace(
        _cfg(tiny_data, tmp_path / "x", 1),
        init=base,
        model_overrides={**TINY, "head_hidden": 32},
    )
    with pytest.raises(TrainError, match=r"--init .*head_hidden 16 \(this run: 32\)"):
        train(other, progress=False)
    broken = tmp_path / "broken.pt"
    broken.write_bytes(b"not a checkpoint")
    with pytest.raises(TrainError, match="--init"):
        train(dataclasses.replace(cfg, out=str(tmp_path / "y"), init=str(broken)), progress=False)


# the default run's versions: 64 px maps, a tiny network of input size 64

SMALL = {**TINY, "input_size": 64}


@pytest.fixture(scope="module")
def small_data(tmp_path_factory) -> str:
    """40 samples of 64 px maps (seed 11, blocks and gaps), shared with test_kill."""
    return train_data(tmp_path_factory, 64)


def _small_cfg(data: str, out, epochs: int) -> TrainConfig:
    return TrainConfig(
        data=[data],
        out=str(out),
        epochs=epochs,
        batch_size=8,
        max_val=8,
        precision="fp32",
        model_overrides=SMALL,
        threads=1,
    )


def _files(out) -> dict[str, bytes]:
    return {f.name: f.read_bytes() for f in out.iterdir() if f.is_file()}


@pytest.fixture(scope="module")
def base_run(small_data, tmp_path_factory):
    """One epoch on the 64 px maps; the tests below copy it before they change it."""
    out = tmp_path_factory.mktemp("base") / "run"
    train(_small_cfg(small_data, out, 1), progress=False)
    return out


def test_a_resumed_small_run_continues_identically(small_data, base_run, tmp_path) -> None:
    """Epoch 2 resumed from the checkpoint of epoch 1 is the epoch 2 of a straight run."""
    import shutil

    resumed_out = tmp_path / "resumed"
    shutil.copytree(base_run, resumed_out)
    resumed = train(_small_cfg(small_data, resumed_out, 2), resume=True, progress=False)
    straight = train(_small_cfg(small_data, tmp_path / "straight", 2), progress=False)
    a = read_checkpoint(tmp_path / "straight" / "last.pt")["state_dict"]
    b = read_checkpoint(resumed_out / "last.pt")["state_dict"]
    for k in a:
        assert torch.equal(a[k], b[k]), k
    assert straight["val_total"] == resumed["val_total"]
    rows = list(csv.DictReader(open(resumed_out / "metrics.csv")))
    assert [r["epoch"] for r in rows] == ["1", "2"]
    doc = read_checkpoint(resumed_out / "last.pt")
    for key in ("optimizer", "scheduler", "rng", "data_checksum", "train_config", "config"):
        assert key in doc
    assert doc["epoch"] == 2 and (resumed_out / "best.pt").is_file()


def test_a_small_run_refuses_to_resume_with_other_data_settings_or_model(
    small_data, base_run, tmp_path
) -> None:
    """Each refusal names what differs, and leaves the run's files as they were."""
    import dataclasses

    before = _files(base_run)
    assert {"last.pt", "best.pt", "metrics.csv"} <= set(before)
    with pytest.raises(TrainError, match="no checkpoint"):
        train(_small_cfg(small_data, tmp_path / "none", 1), resume=True, progress=False)
    other = tmp_path / "other"
    generate_dataset(
        other, 6, seed=12, config=GeneratorConfig(families=("blocks",), size=64), workers=1
    )
    cfg = _small_cfg(small_data, base_run, 2)
    for data in ([str(other)], [small_data, str(other)]):
        with pytest.raises(TrainError, match=r"last\.pt was trained on other data"):
            train(dataclasses.replace(cfg, data=data), resume=True, progress=False)
    bigger = dataclasses.replace(cfg, model_overrides={**SMALL, "head_hidden": 32})
    with pytest.raises(TrainError, match="head_hidden 32"):
        train(bigger, resume=True, progress=False)
    with pytest.raises(TrainError, match="--lr 0.1"):
        train(dataclasses.replace(cfg, lr=0.1), resume=True, progress=False)
    # the other fixed settings, checked against the recorded ones as train does
    recorded = recorded_config(base_run)
    assert recorded is not None
    for change, option in (
        ({"batch_size": 4}, "--batch-size 4"),
        ({"augment": False}, "--no-augment"),
        ({"alphas": (1.0, 1.0, 1.0)}, "--alphas"),
        ({"seed": 3}, "--seed 3"),
        ({"max_val": 4}, "--max-val 4"),
    ):
        with pytest.raises(TrainError, match=option):
            check_settings(dataclasses.replace(cfg, **change), recorded, base_run)
    # what may change: the number of epochs and the threads
    check_settings(dataclasses.replace(cfg, epochs=9, threads=2), recorded, base_run)
    assert _files(base_run) == before


def test_a_small_run_starts_from_init_and_trains_the_path_term(
    small_data, base_run, tmp_path
) -> None:
    """--init: the first step starts from the given weights (recorded, fixed on resume;
    another model's or a broken checkpoint refused); the path-recall weight trains on the
    exact paths' masks, which lie in the band labels."""
    import dataclasses

    import numpy as np

    from sandreg.data.store import Dataset
    from sandreg.models.sreg import SRegNet
    from sandreg.train import loop
    from sandreg.train.data import PairTensors, path_pixels
    from sandreg.train.tasks import task_for

    ds = Dataset.open(small_data)
    idx = ds.split("train")[:5]
    items = PairTensors([(ds, idx)], paths=True)
    for j, k in enumerate(idx):
        s = ds[int(k)]
        target = items[j][1].numpy()
        assert target.shape == (2, 64, 64)
        assert np.array_equal(target[0], s.region.astype(np.float32))
        mask = path_pixels(s.path, 64, 64)
        assert np.array_equal(target[1], mask)
        for x, y in (s.start, s.goal):
            assert mask[int(y), int(x)] == 1
        assert (target[0][mask > 0] == 1).mean() > 0.95
    base = str(base_run / "last.pt")
    # a learning rate of ~0 keeps the weights the run starts from
    cfg = dataclasses.replace(
        _small_cfg(small_data, tmp_path / "ft", 1),
        init=base,
        lr=1e-12,
        path_floor=0.0,
        alphas=(1.0, 1.0, 0.1, 0.5),
    )
    row = train(cfg, progress=False)
    assert 0.0 < row["val_path"] < 1.0 and 0.0 < row["train_path"] < 1.0
    plain = read_checkpoint(base_run / "last.pt")
    assert plain["metrics"]["val_path"] == 0.0  # no mask, no term
    start = plain["state_dict"]
    tuned = read_checkpoint(tmp_path / "ft" / "last.pt")
    conv = next(k for k in start if k.endswith("weight") and start[k].ndim == 4)
    assert torch.allclose(start[conv], tuned["state_dict"][conv], atol=1e-6)
    fresh = SRegNet(dataclasses.replace(SRegNet().config, **SMALL)).state_dict()[conv]
    assert not torch.allclose(start[conv], fresh, atol=1e-3)  # the seed alone differs
    assert tuned["train_config"]["init"] == base
    assert tuned["train_config"]["path_floor"] == 0.0
    # fixed on resume (checked against the recorded settings as train does)
    recorded = recorded_config(tmp_path / "ft")
    assert recorded is not None
    for change, option in (({"init": None}, "--init"), ({"path_floor": 0.02}, "--path-floor")):
        with pytest.raises(TrainError, match=option):
            check_settings(dataclasses.replace(cfg, epochs=2, **change), recorded, base_run)
    other = dataclasses.replace(
        cfg, out=str(tmp_path / "x"), model_overrides={**SMALL, "head_hidden": 32}
    )
    with pytest.raises(TrainError, match=r"--init .*head_hidden 16 \(this run: 32\)"):
        train(other, progress=False)
    assert not (tmp_path / "x").exists()
    broken = tmp_path / "broken.pt"
    broken.write_bytes(b"not a checkpoint")
    with pytest.raises(TrainError, match="--init"):
        loop._read_init(str(broken), task_for(cfg).model_config(), "sreg")
