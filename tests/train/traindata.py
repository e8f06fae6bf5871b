"""The small datasets the training tests train on, each made once per session and shared
by the test modules that import this one (a conftest.py here would shadow tests/conftest.py
for ``from conftest import ...``)."""

from __future__ import annotations

import pytest

from sandreg.data.build import generate_dataset
from sandreg.data.generate import GeneratorConfig

_MADE: dict[int, str] = {}


def train_data(tmp_path_factory: pytest.TempPathFactory, size: int) -> str:
    """The folder of 40 samples (seed 11, blocks and gaps) of ``size`` px maps, generated on
    first use."""
    if size not in _MADE:
        root = tmp_path_factory.mktemp(f"train{size}px") / "ds"
        generate_dataset(
            root,
            40,
            seed=11,
            config=GeneratorConfig(families=("blocks", "gaps"), size=size),
            shard_size=20,
            workers=1,
        )
        _MADE[size] = str(root)
    return _MADE[size]
