"""What differs between training one kind of network and another: a task per kind.

The trainer (:mod:`sandreg.train.loop`) owns everything that is the same for every kind:
epochs, the optimiser and its schedule, DistributedDataParallel, resume, logging and the
kill-safe commit of each epoch's files.  A :class:`TrainingTask` says the rest, from the
run's :class:`~sandreg.train.config.TrainConfig`:

- the network: its configuration (a preset of the kind with ``--set`` applied) and the
  network built from it (:meth:`~TrainingTask.model_config`,
  :meth:`~TrainingTask.build_network`; both from :mod:`sandreg.models.kinds`);
- the training and validation datasets made from the data folders' splits
  (:meth:`~TrainingTask.datasets`) and how a list of their items becomes a batch on the
  device (:meth:`~TrainingTask.to_device`);
- the loss of a batch: its total, which is minimised, and every named term, which is logged
  (:meth:`~TrainingTask.loss`);
- the validation metrics beyond the loss (:meth:`~TrainingTask.sample_metrics`, then
  :meth:`~TrainingTask.summarise`) and the one that picks ``best.pt``
  (:attr:`~TrainingTask.best_metric`, lower is better).

Tasks are registered by the name of their kind (:func:`register_task`); :func:`task_for`
gives the task of a run.  Training a third kind of network is one more task class.
"""

from __future__ import annotations

import dataclasses
from abc import ABC, abstractmethod
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, ClassVar, Generic, Protocol, TypeVar

import numpy as np
import torch
from numpy.typing import NDArray

from sandreg.data.store import Dataset
from sandreg.models.kinds import ModelKind, get_kind
from sandreg.registry import Registry
from sandreg.train.config import TrainConfig, TrainError

Parts = Sequence[tuple[Dataset, NDArray[np.int64]]]
"""Samples of dataset folders: each folder with the indices of the samples taken from it."""


class Batch(Protocol):
    """What every task's batch has: the network's input."""

    image: torch.Tensor
    """``(B, C, H, W)`` float, channels-last, on the device."""


B = TypeVar("B", bound=Batch)


@dataclass(frozen=True)
class Loss:
    """The loss of a batch."""

    total: torch.Tensor
    """The scalar the optimiser minimises."""
    terms: dict[str, torch.Tensor]
    """Every named term, ``total`` first, as logged (``train_<name>``, ``val_<name>``)."""


@dataclass
class PairBatch:
    """A batch of S&Reg samples (one goal pair each)."""

    image: torch.Tensor
    """``(B, 3, H, W)`` the map with the pair's discs."""
    region: torch.Tensor
    """``(B, 1, H, W)`` the region label in {0, 1}."""
    length: torch.Tensor
    """``(B,)`` the exact length divided by the map's diagonal."""
    path: torch.Tensor | None
    """``(B, 1, H, W)`` the exact path's pixels, when the path recall term is on."""


@dataclass
class FieldBatch:
    """A batch of distance-field samples (one goal each)."""

    image: torch.Tensor
    """``(B, 2, H, W)`` the free space and the goal's disc."""
    field: torch.Tensor
    """``(B, 1, H, W)`` the exact distance field divided by the map's diagonal (``inf``
    where the goal does not reach)."""


def _stacked(items: Sequence[tuple[Any, ...]], i: int, device: str) -> torch.Tensor:
    return torch.stack([it[i] for it in items]).to(device)


def _image(items: Sequence[tuple[Any, ...]], device: str) -> torch.Tensor:
    return _stacked(items, 0, device).contiguous(memory_format=torch.channels_last)


class TrainingTask(ABC, Generic[B]):
    """What training one kind of network needs beyond the trainer (see the module
    docstring).  A subclass names its kind (:attr:`name`) and is made from the run's
    configuration.

    Datasets are :class:`sandreg.train.data.PairTensors`-like: ``len``, ``ds[k]`` a tuple
    whose first entry is the input image, ``set_epoch`` (the augmentation's draw) and
    ``diagonal`` (the maps' diagonal in pixels)."""

    name: ClassVar[str]
    """The kind of network (:func:`sandreg.models.kinds.get_kind`) the task trains."""
    best_metric: ClassVar[str] = "val_total"
    """The validation metric whose lowest value picks ``best.pt``."""

    def __init__(self, cfg: TrainConfig) -> None:
        self.cfg = cfg
        self.kind: ModelKind = get_kind(self.name)

    def model_config(self) -> Any:
        """The configuration of the network: the kind's preset ``cfg.preset`` with
        ``cfg.model_overrides`` (``--set``) applied."""
        base = self.kind.load("presets").get(self.cfg.preset)
        return dataclasses.replace(base, **self.cfg.model_overrides)

    def build_network(self, model_config: Any) -> torch.nn.Module:
        """A new network of ``model_config`` (its weights drawn from torch's generator)."""
        network: torch.nn.Module = self.kind.load("network")(model_config)
        return network

    def collate(self, ds: Any, idx: NDArray[np.int64], device: str) -> B:
        """The items ``idx`` of ``ds`` as one batch on ``device``."""
        return self.to_device([ds[int(k)] for k in idx], device)

    @abstractmethod
    def datasets(self, train: Parts, val: Parts) -> tuple[Any, Any]:
        """The training dataset (augmented as the run says) and the validation dataset
        (never augmented) of the samples ``train`` and ``val``."""

    @abstractmethod
    def to_device(self, items: Sequence[tuple[Any, ...]], device: str) -> B:
        """Dataset items as one batch on ``device``."""

    @abstractmethod
    def loss(self, out: Any, batch: B) -> Loss:
        """The loss of the network's output ``out`` on ``batch``."""

    @abstractmethod
    def sample_metrics(self, out: Any, batch: B, ds: Any) -> dict[str, NDArray[Any]]:
        """Per-sample validation values of ``out`` on ``batch`` (of ``ds``), by name."""

    @abstractmethod
    def summarise(self, samples: dict[str, list[NDArray[Any]]]) -> dict[str, float]:
        """The headline validation metrics (``val_...``) of every batch's
        :meth:`sample_metrics`, listed by name."""


TASKS: Registry[type[TrainingTask[Any]]] = Registry("training task")

T = TypeVar("T", bound=type[TrainingTask[Any]])


def register_task(task: T) -> T:
    """Register a task class under the name of the kind it trains (class decorator)."""
    TASKS.add(task.name, task)
    return task


def task_for(cfg: TrainConfig) -> TrainingTask[Any]:
    """The task that trains the network ``cfg.model``; an unknown one is refused naming
    ``--model`` and the known."""
    if cfg.model not in TASKS:
        known = ", ".join(TASKS.names())
        raise TrainError(f"--model: unknown model {cfg.model!r}; choose from {known}")
    return TASKS.get(cfg.model)(cfg)


@register_task
class SRegTask(TrainingTask[PairBatch]):
    """S&Reg: a region and a length per goal pair.

    Loss :func:`sandreg.models.loss.geometric_loss` (with the path recall term when the
    fourth weight of ``--alphas`` is > 0, which needs the exact paths' masks); validation
    adds the regression head's median relative error of the length and the thresholded
    region's Dice."""

    name = "sreg"

    def __init__(self, cfg: TrainConfig) -> None:
        super().__init__(cfg)
        self._loss = self.kind.load("loss")

    def datasets(self, train: Parts, val: Parts) -> tuple[Any, Any]:
        cfg = self.cfg
        paths = len(cfg.alphas) == 4 and cfg.alphas[3] > 0
        tensors = self.kind.load("dataset")
        return (
            tensors(train, augment=cfg.augment, seed=cfg.seed, paths=paths),
            tensors(val, augment=False, seed=cfg.seed, paths=paths),
        )

    def to_device(self, items: Sequence[tuple[Any, ...]], device: str) -> PairBatch:
        target = _stacked(items, 1, device)
        return PairBatch(
            image=_image(items, device),
            region=target[:, :1],
            length=_stacked(items, 2, device),
            path=target[:, 1:2] if target.shape[1] > 1 else None,
        )

    def loss(self, out: Any, batch: PairBatch) -> Loss:
        cfg = self.cfg
        terms = self._loss(
            out, batch.region, batch.length, cfg.alphas, path=batch.path, path_floor=cfg.path_floor
        )
        return Loss(terms.total, terms._asdict())

    def sample_metrics(self, out: Any, batch: PairBatch, ds: Any) -> dict[str, NDArray[Any]]:
        pred = out.length.float() * ds.diagonal
        true = batch.length * ds.diagonal
        rel = torch.abs(pred - true) / true.clamp_min(1e-6)
        hard = (out.region.float() > 0.5).float()
        inter = (hard * batch.region).sum((1, 2, 3))
        denom = (hard.sum((1, 2, 3)) + batch.region.sum((1, 2, 3))).clamp_min(1.0)
        return {
            "rel": rel.detach().cpu().numpy(),
            "dice": (2 * inter / denom).detach().cpu().numpy(),
        }

    def summarise(self, samples: dict[str, list[NDArray[Any]]]) -> dict[str, float]:
        metrics = {"val_median_rel_error": float(np.median(np.concatenate(samples.get("rel", []))))}
        if samples.get("dice"):
            metrics["val_dice_hard"] = float(np.mean(np.concatenate(samples["dice"])))
        return metrics


@register_task
class FieldTask(TrainingTask[FieldBatch]):
    """The distance-field network: one field per goal (datasets made by ``sandreg data
    fields``).

    Loss :func:`sandreg.models.field.field_loss`; validation adds the median, over samples,
    of the field's mean relative error on the pixels the goal reaches."""

    name = "field"

    def __init__(self, cfg: TrainConfig) -> None:
        super().__init__(cfg)
        self._loss = self.kind.load("loss")

    def datasets(self, train: Parts, val: Parts) -> tuple[Any, Any]:
        cfg = self.cfg
        tensors = self.kind.load("dataset")
        try:
            return (
                tensors(train, augment=cfg.augment, seed=cfg.seed),
                tensors(val, augment=False, seed=cfg.seed),
            )
        except ValueError as exc:  # a dataset without fields
            raise TrainError(f"--model {self.name}: {exc}") from None

    def to_device(self, items: Sequence[tuple[Any, ...]], device: str) -> FieldBatch:
        return FieldBatch(image=_image(items, device), field=_stacked(items, 1, device))

    def loss(self, out: Any, batch: FieldBatch) -> Loss:
        terms = self._loss(out, batch.field)
        return Loss(terms.total, terms._asdict())

    def sample_metrics(self, out: Any, batch: FieldBatch, ds: Any) -> dict[str, NDArray[Any]]:
        from sandreg.models.field import FIELD_FLOOR

        y = batch.field
        reach = torch.isfinite(y)
        t = torch.where(reach, y, torch.zeros_like(y))
        err = (out.field.float() - t).abs() / t.clamp_min(FIELD_FLOOR) * reach
        per = err.sum((1, 2, 3)) / reach.sum((1, 2, 3)).clamp_min(1)
        return {"rel": per.detach().cpu().numpy()}

    def summarise(self, samples: dict[str, list[NDArray[Any]]]) -> dict[str, float]:
        return {"val_median_rel_error": float(np.median(np.concatenate(samples.get("rel", []))))}
