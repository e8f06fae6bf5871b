"""What a training run depends on (:class:`TrainConfig`, stored in every checkpoint) and the
settings ``--resume`` keeps fixed (:data:`FIXED_ON_RESUME`)."""

from __future__ import annotations

import dataclasses
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from sandreg.errors import SandregError
from sandreg.models.checkpoint import read_checkpoint
from sandreg.models.loss import DEFAULT_ALPHAS, PATH_LOG_FLOOR


class TrainError(SandregError):
    """Training cannot start or resume as asked."""


@dataclass
class TrainConfig:
    """Everything a training run depends on (stored in every checkpoint)."""

    data: list[str]
    out: str
    preset: str = "compact"
    epochs: int = 15
    batch_size: int = 16
    lr: float = 3e-4
    alphas: tuple[float, ...] = DEFAULT_ALPHAS
    seed: int = 0
    device: str = "cpu"
    precision: str = "auto"
    augment: bool = True
    max_train: int | None = None
    max_val: int | None = 2000
    threads: int | None = None
    model_overrides: dict[str, Any] = field(default_factory=dict)
    init: str | None = None
    """A checkpoint whose weights the run starts from (fine-tuning), else random weights."""
    path_floor: float = PATH_LOG_FLOOR
    model: str = "sreg"
    """Which network: a kind of :mod:`sandreg.models.kinds` that has a training task
    (:mod:`sandreg.train.tasks`): ``sreg`` (S&Reg, regions and lengths of goal pairs) or
    ``field`` (a distance field per goal, :mod:`sandreg.models.field`; needs datasets with
    fields)."""

    def to_dict(self) -> dict[str, Any]:
        d = dataclasses.asdict(self)
        d["alphas"] = list(self.alphas)
        return d

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> TrainConfig:
        known = {f.name for f in dataclasses.fields(cls)}
        kw = {k: v for k, v in d.items() if k in known}
        if "alphas" in kw:
            kw["alphas"] = tuple(float(a) for a in kw["alphas"])
        if "data" in kw:
            kw["data"] = list(kw["data"])
        if "model_overrides" in kw:
            kw["model_overrides"] = {
                k: tuple(v) if isinstance(v, list) else v
                for k, v in dict(kw["model_overrides"]).items()
            }
        return cls(**kw)


# settings that change what a resumed run computes: --resume refuses a different value
# (epochs, device, threads and the data folders' paths may change; the data's checksums
# and the model configuration are checked separately)
FIXED_ON_RESUME = {
    "preset": "--preset",
    "batch_size": "--batch-size",
    "lr": "--lr",
    "alphas": "--alphas",
    "seed": "--seed",
    "precision": "--precision",
    "augment": "--no-augment",
    "max_train": "--max-train",
    "max_val": "--max-val",
    "init": "--init",
    "path_floor": "--path-floor",
    "model": "--model",
}


def recorded_config(out: str | os.PathLike[str]) -> dict[str, Any] | None:
    """The training settings recorded in ``out/last.pt`` (None when there is no checkpoint
    or it records none)."""
    last = Path(out) / "last.pt"
    if not last.is_file():
        return None
    recorded = read_checkpoint(last, None).get("train_config")
    return dict(recorded) if isinstance(recorded, dict) else None


def check_settings(cfg: TrainConfig, recorded: dict[str, Any], last: Path) -> None:
    """Refuse, naming each option, a setting of :data:`FIXED_ON_RESUME` that differs from
    the ``recorded`` one of the run in ``last``."""
    now = cfg.to_dict()
    changed = []
    for key, option in FIXED_ON_RESUME.items():
        if key not in recorded:
            continue
        old, new = recorded[key], now[key]
        if key == "alphas":
            old = [float(a) for a in old]
        if old != new:
            if key == "augment":
                changed.append(f"{option} (recorded: augment {old}, now {new})")
            else:
                changed.append(f"{option} {new} (recorded: {old})")
    if changed:
        raise TrainError(
            f"--resume: {', '.join(changed)} differs from the run in {last}; resume with "
            "the recorded value (or leave the option out), or train into a new --out"
        )
