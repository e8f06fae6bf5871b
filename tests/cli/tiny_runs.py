"""A small dataset and a run trained on it, made once per test session for the in-process
tests of ``sandreg train`` and ``sandreg evaluate`` (generating and training cost seconds).

``tiny_dataset``: 12 maps of 64 px (blocks; 8 train, 1 val, 3 test).  ``tiny_run``: one
epoch of a tiny 64 px model on it, trained by ``sandreg train`` in this process with
``TRAIN``; a test that changes a run works on a copy (:func:`copy_run`).
"""

from __future__ import annotations

import logging
import shutil
from pathlib import Path

import pytest

from clirun import sandreg

TINY = [
    "--set",
    "input_size=64",
    "--set",
    "encoder_channels=[4,8,8,8,8]",
    "--set",
    "head_channels=[4,4,4,4]",
    "--set",
    "head_hidden=16",
]
# the settings of the one-epoch run (as test_train_kill's FIRST, with --epochs 1)
TRAIN = ["--epochs", "1", "--batch-size", "8", "--max-val", "6", "--threads", "1", *TINY]

_made: dict[str, Path] = {}


def tiny_dataset(factory: pytest.TempPathFactory) -> Path:
    if "ds" not in _made:
        from sandreg.data.build import generate_dataset
        from sandreg.data.generate import GeneratorConfig
        from sandreg.data.store import Dataset

        root = factory.mktemp("tiny") / "ds"
        generate_dataset(
            root,
            12,
            seed=4,
            config=GeneratorConfig(families=("blocks",), size=64),
            shard_size=12,
            workers=1,
        )
        ds = Dataset.open(root)
        assert [len(ds.split(s)) for s in ("train", "val", "test")] == [8, 1, 3]
        _made["ds"] = root
    return _made["ds"]


def train(*args: str | Path, env: dict[str, str] | None = None):
    """``sandreg train ARGS`` in this process, which is left as a process of its own would
    leave it: the ``sandreg`` logger's level (the command sets INFO), torch's thread count
    (``--threads``) and the seeded generators of torch and ``random`` as they were."""
    import random

    import torch

    logger = logging.getLogger("sandreg")
    level, threads = logger.level, torch.get_num_threads()
    torch_rng, py_rng = torch.get_rng_state(), random.getstate()
    try:
        return sandreg("train", *args, env=env)
    finally:
        logger.setLevel(level)
        torch.set_num_threads(threads)
        torch.set_rng_state(torch_rng)
        random.setstate(py_rng)


def tiny_run(factory: pytest.TempPathFactory) -> Path:
    """The folder of the one-epoch run (last.pt, best.pt, metrics.csv): read it only."""
    if "run" not in _made:
        data = tiny_dataset(factory)
        out = factory.mktemp("tinyrun") / "run"
        r = train("--data", data, "--out", out, *TRAIN)
        assert r.returncode == 0, r.stderr[-2000:]
        _made["run"] = out
    return _made["run"]


def copy_run(factory: pytest.TempPathFactory, to: Path) -> Path:
    shutil.copytree(tiny_run(factory), to)
    return to
