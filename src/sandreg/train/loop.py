"""A plain PyTorch training loop for sandreg's networks: the :class:`Trainer`.

Adam; ``CosineAnnealingWarmRestarts(T_0=1, T_mult=2)`` from lr 3e-4, stepped by fractional
epoch; a checkpoint every epoch (``last.pt``) and the best on validation (``best.pt``);
``metrics.csv`` (and TensorBoard when installed); resumable; DistributedDataParallel under
``torchrun`` (gloo on CPU, NCCL on CUDA).  What differs between the kinds of network (the
network, its data, loss and metrics) is the run's task (:mod:`sandreg.train.tasks`).

The three files of an epoch are committed together (:mod:`sandreg.train.commit`): after a
kill at any instant, the next run (``--resume`` or not) first completes or discards the
interrupted commit, so ``metrics.csv`` has exactly the epochs of ``last.pt`` and ``best.pt``
is the best of them.  ``--resume`` continues with the recorded settings and refuses, naming
the option, a changed setting that would alter the training
(:data:`~sandreg.train.config.FIXED_ON_RESUME`).
"""

from __future__ import annotations

import csv
import dataclasses
import functools
import logging
import math
import os
import random
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
import torch
import torch.distributed as dist
from numpy.typing import NDArray

from sandreg.data.store import Dataset
from sandreg.models.checkpoint import (
    CheckpointError,
    check_state_fits,
    checkpoint_doc,
    model_config_of,
    read_checkpoint,
    write_checkpoint_file,
)
from sandreg.models.precision import autocast, resolve_precision
from sandreg.train.commit import commit, recover
from sandreg.train.config import (
    FIXED_ON_RESUME,
    TrainConfig,
    TrainError,
    check_settings,
    recorded_config,
)
from sandreg.train.tasks import TrainingTask, task_for

__all__ = [
    "FIXED_ON_RESUME",
    "TrainConfig",
    "TrainData",
    "TrainError",
    "TrainState",
    "Trainer",
    "build_datasets",
    "recorded_config",
    "train",
    "validate",
]

log = logging.getLogger(__name__)

# what a checkpoint must hold to be resumed
RESUME_KEYS = ("optimizer", "scheduler", "epoch", "best_val", "rng", "data_checksum")


def train(cfg: TrainConfig, *, resume: bool = False, progress: bool = True) -> dict[str, Any]:
    """Train (or resume) a model; returns the final epoch's metrics."""
    return Trainer(cfg, progress=progress).fit(resume=resume)


# --- data ----------------------------------------------------------------------------------
class TrainData(NamedTuple):
    """A run's datasets and the checksums of the folders they come from."""

    train: Any
    val: Any
    checksums: list[str]


def _subset(idx: NDArray[np.int64], cap: int | None, seed: int) -> NDArray[np.int64]:
    if cap is None or len(idx) <= cap:
        return idx
    rng = np.random.default_rng(seed)
    return np.sort(rng.choice(idx, size=cap, replace=False))


def build_datasets(cfg: TrainConfig, task: TrainingTask[Any]) -> TrainData:
    """The task's train and validation datasets from the splits of every dataset folder
    (``--max-train`` shared out by the folders' sizes, ``--max-val`` evenly)."""
    dsets = [Dataset.open(d) for d in cfg.data]
    n_train = sum(len(ds.split("train")) for ds in dsets)
    train_parts, val_parts = [], []
    for k, ds in enumerate(dsets):
        tr, va = ds.split("train"), ds.split("val")
        if cfg.max_train is not None:
            tr = _subset(tr, max(1, cfg.max_train * len(tr) // max(n_train, 1)), cfg.seed + k)
        if cfg.max_val is not None:
            va = _subset(va, max(1, cfg.max_val // len(dsets)), cfg.seed + 100 + k)
        train_parts.append((ds, tr))
        val_parts.append((ds, va))
    train_ds, val_ds = task.datasets(train_parts, val_parts)
    return TrainData(train_ds, val_ds, [ds.checksum for ds in dsets])


def _batches(order: NDArray[np.int64], batch_size: int) -> list[NDArray[np.int64]]:
    return [order[i : i + batch_size] for i in range(0, len(order), batch_size)]


def validate(
    task: TrainingTask[Any], model: torch.nn.Module, ds: Any, device: str, precision: str
) -> dict[str, float]:
    """The validation loss terms (``val_<term>``, means over samples) and the task's
    headline metrics on ``ds``."""
    model.eval()
    sums: dict[str, float] = {}
    samples: dict[str, list[NDArray[Any]]] = {}
    n = 0
    with torch.no_grad():
        for idx in _batches(np.arange(len(ds)), max(task.cfg.batch_size, 32)):
            batch = task.collate(ds, idx, device)
            with autocast(device, precision):
                out = model(batch.image)
            for k, v in task.loss(out, batch).terms.items():
                sums[k] = sums.get(k, 0.0) + v.item() * len(idx)
            for k, a in task.sample_metrics(out, batch, ds).items():
                samples.setdefault(k, []).append(a)
            n += len(idx)
    model.train()
    metrics = {f"val_{k}": v / max(n, 1) for k, v in sums.items()}
    metrics.update(task.summarise(samples))
    return metrics


# --- metrics.csv ---------------------------------------------------------------------------
def _metric_rows(path: Path, upto: int) -> list[dict[str, Any]]:
    """The rows of epochs 1..upto of an existing metrics.csv (runs from before the history
    was kept in the checkpoint)."""
    if not path.is_file():
        return []
    rows: list[dict[str, Any]] = []
    with open(path, newline="") as fh:
        for r in csv.DictReader(fh):
            try:
                epoch = int(r["epoch"])
            except (KeyError, TypeError, ValueError):
                continue
            if epoch <= upto and epoch == len(rows) + 1:
                rows.append({k: (epoch if k == "epoch" else float(v)) for k, v in r.items()})
    return rows


def _write_metrics(path: Path, rows: list[dict[str, Any]]) -> None:
    with open(path, "w", newline="") as fh:
        if rows:
            w = csv.DictWriter(fh, fieldnames=list(rows[0]))
            w.writeheader()
            w.writerows(rows)


# --- starting a run ------------------------------------------------------------------------
def _start_process(cfg: TrainConfig) -> tuple[TrainConfig, int, int]:
    """Torch's threads and, under ``torchrun``, the process group; returns the run's
    configuration (on CUDA each rank takes its local device), the rank and the world size."""
    if cfg.threads:
        torch.set_num_threads(cfg.threads)
    world = int(os.environ.get("WORLD_SIZE", "1"))
    if world > 1 and not dist.is_initialized():
        dist.init_process_group("nccl" if cfg.device.startswith("cuda") else "gloo")
    rank, world = _rank_world()
    if cfg.device.startswith("cuda") and world > 1:
        cfg = dataclasses.replace(cfg, device=f"cuda:{int(os.environ.get('LOCAL_RANK', 0))}")
    if cfg.device.startswith("cuda") and not torch.cuda.is_available():
        raise TrainError("--device cuda asked for, but this PyTorch build sees no CUDA device")
    return cfg, rank, world


def _rank_world() -> tuple[int, int]:
    if dist.is_available() and dist.is_initialized():
        return dist.get_rank(), dist.get_world_size()
    return 0, 1


def _read_init(path: str, model_cfg: Any, cfg_model: str) -> dict[str, Any]:
    """The weights in ``path`` (``--init``) for a model of ``model_cfg``, refusing in one
    line a file that is not a checkpoint or holds another model."""
    try:
        doc = read_checkpoint(path, cfg_model)
        recorded = model_config_of(doc, path)
    except CheckpointError as exc:
        raise TrainError(f"--init: {exc}") from None
    if recorded != model_cfg:
        was, now = recorded.to_dict(), model_cfg.to_dict()
        diff = ", ".join(f"{k} {was[k]} (this run: {now[k]})" for k in now if now[k] != was[k])
        raise TrainError(f"--init {path}: the checkpoint is another model: {diff}")
    state: dict[str, Any] = doc["state_dict"]
    return state


def _set_seeds(seed: int, epoch: int) -> None:
    s = (seed * 1_000_003 + epoch) % 2**31
    torch.manual_seed(s)
    random.seed(s)


def _summary_writer(out: Path) -> Any:
    """A TensorBoard writer into ``out/tensorboard``, None when tensorboard is missing."""
    try:
        from torch.utils.tensorboard import SummaryWriter

        return SummaryWriter(str(out / "tensorboard"))
    except Exception:  # tensorboard not installed
        return None


@dataclass
class TrainState:
    """Where a run stands, beyond weights, optimiser and schedule (restored by resume)."""

    epoch: int = 0
    """Epochs done."""
    best: float = math.inf
    """The lowest value of the task's best metric so far (that of ``best.pt``)."""
    best_epoch: int = 0
    history: list[dict[str, Any]] = field(default_factory=list)
    """One row of metrics per epoch done (``metrics.csv``)."""


# --- the trainer ---------------------------------------------------------------------------
class Trainer:
    """Trains the network of a run's task: epochs, optimiser and schedule, DDP, resume,
    logging, and each epoch's checkpoints committed as one unit.

    Args:
        cfg: the run's settings (:class:`TrainConfig`); ``cfg.model`` picks the task.
        progress: a progress bar per epoch on stderr (rank 0).

    Example:
        >>> Trainer(TrainConfig(data=["data/gen"], out="runs/a", epochs=2)).fit()  # doctest: +SKIP
    """

    model: torch.nn.Module
    net: torch.nn.Module
    """``model``, or its DistributedDataParallel wrapper under ``torchrun``."""
    optimizer: torch.optim.Optimizer
    scheduler: torch.optim.lr_scheduler.CosineAnnealingWarmRestarts
    data: TrainData
    state: TrainState
    train_families: list[str]

    def __init__(self, cfg: TrainConfig, *, progress: bool = True) -> None:
        self.cfg, self.rank, self.world = _start_process(cfg)
        self.precision = resolve_precision(self.cfg.precision, self.cfg.device)
        self.out = Path(self.cfg.out)
        self.task = task_for(self.cfg)
        self.progress = progress

    @property
    def last(self) -> Path:
        return self.out / "last.pt"

    def fit(self, *, resume: bool = False) -> dict[str, Any]:
        """Train from epoch 1 (or, with ``resume``, from ``last.pt``) to ``cfg.epochs``;
        returns the final epoch's metrics (none on ranks but 0, or with nothing to train)."""
        self._set_up(resume)
        writer = _summary_writer(self.out) if self.rank == 0 else None
        final: dict[str, Any] = {}
        for epoch in range(self.state.epoch, self.cfg.epochs):
            t0 = time.perf_counter()
            run = self._train_epoch(epoch)
            self.state.epoch = epoch + 1
            if self.rank == 0:
                final = self._end_epoch(epoch, run, t0, writer)
            if self.world > 1:
                dist.barrier()
        if writer is not None:
            writer.close()
        return final

    def _set_up(self, resume: bool) -> None:
        """Everything before the first epoch: the network (from ``--init`` or the seed), its
        optimiser and schedule, the data, the run folder's interrupted commit completed and,
        with ``resume``, the state of ``last.pt``.  A bad setting, ``--init`` or data folder
        is refused before the run folder is made."""
        cfg = self.cfg
        model_cfg = self.task.model_config()
        init_state = _read_init(cfg.init, model_cfg, cfg.model) if cfg.init and not resume else None
        self.data = build_datasets(cfg, self.task)
        if self.rank == 0:
            self.out.mkdir(parents=True, exist_ok=True)
        self.train_families = sorted(
            {f for d in cfg.data for f in Dataset.open(d).manifest.get("families", {})}
        )
        torch.manual_seed(cfg.seed)  # the initial weights depend on the seed alone
        self.model = self.task.build_network(model_cfg).to(cfg.device)
        self.model.to(memory_format=torch.channels_last)  # type: ignore[call-overload]
        self.optimizer = torch.optim.Adam(self.model.parameters(), lr=cfg.lr)
        self.scheduler = torch.optim.lr_scheduler.CosineAnnealingWarmRestarts(
            self.optimizer, T_0=1, T_mult=2
        )
        if init_state is not None:
            self._load_init(init_state)
        if self.rank == 0:
            recover(self.out)  # complete or discard an epoch commit that a kill interrupted
        if self.world > 1:
            dist.barrier()
        self.state = self._resume(model_cfg) if resume else TrainState()
        self.net = self.model
        if self.world > 1:
            self.net = torch.nn.parallel.DistributedDataParallel(self.model)

    def _load_init(self, state: dict[str, Any]) -> None:
        try:
            check_state_fits(self.model, state, str(self.cfg.init))
        except CheckpointError as exc:
            raise TrainError(f"--init: {exc}") from None
        self.model.load_state_dict(state)
        log.info("starting from the weights in %s", self.cfg.init)

    # --- resume ----------------------------------------------------------------------------
    def _resume(self, model_cfg: Any) -> TrainState:
        """The state of ``last.pt``, its weights, optimiser, schedule and torch generator
        loaded; a checkpoint of another run's settings, data or model refused."""
        doc = self._resumable(model_cfg)
        last = self.last
        check_state_fits(self.model, doc["state_dict"], last)
        self.model.load_state_dict(doc["state_dict"])
        try:
            self.optimizer.load_state_dict(doc["optimizer"])
            self.scheduler.load_state_dict(doc["scheduler"])
            torch.set_rng_state(doc["rng"]["torch"])
            state = TrainState(epoch=int(doc["epoch"]), best=float(doc["best_val"]))
        except (KeyError, TypeError, ValueError, RuntimeError) as exc:
            first = (str(exc).strip().splitlines() or [type(exc).__name__])[0][:160]
            raise TrainError(f"--resume: {last} holds a broken training state ({first})") from None
        state.best_epoch = int(doc.get("best_epoch", 0))
        state.history = list(doc["history"]) if "history" in doc else []
        if len(state.history) != state.epoch:  # a run from before the history was kept
            state.history = _metric_rows(self.out / "metrics.csv", state.epoch)
        if self.rank == 0 and not (self.out / "best.pt").is_file() and state.epoch > 0:
            log.warning("%s is missing; it is written again when validation improves", self.out)
        log.info("resumed from %s at epoch %d", last, state.epoch)
        if state.epoch >= self.cfg.epochs:
            log.warning(
                "%s is at epoch %d of %d: nothing to train", last, state.epoch, self.cfg.epochs
            )
        return state

    def _resumable(self, model_cfg: Any) -> dict[str, Any]:
        """``last.pt``, refused unless it is a training checkpoint of this run's settings,
        kind of network, data and model configuration."""
        cfg, last = self.cfg, self.last
        if not last.is_file():
            raise TrainError(f"--resume: no checkpoint {last}")
        doc = read_checkpoint(last, None)  # another model is refused below, naming --model
        missing = [k for k in RESUME_KEYS if k not in doc]
        if missing:
            raise TrainError(
                f"--resume: {last} is not a training checkpoint (it lacks {', '.join(missing)})"
            )
        if isinstance(doc.get("train_config"), dict):
            check_settings(cfg, doc["train_config"], last)
        if doc["model_name"] != cfg.model:
            raise TrainError(
                f"--resume: {last} holds a {doc['model_name']} model, not --model {cfg.model}"
            )
        if doc.get("data_checksum") != self.data.checksums:
            raise TrainError(f"--resume: {last} was trained on other data (checksums differ)")
        recorded = model_config_of(doc, last)
        if recorded != model_cfg:
            was, now = recorded.to_dict(), model_cfg.to_dict()
            diff = ", ".join(f"{k} {now[k]} (recorded: {was[k]})" for k in now if now[k] != was[k])
            raise TrainError(
                f"--resume: --preset/--set give a different model configuration than {last}: {diff}"
            )
        return doc

    # --- an epoch --------------------------------------------------------------------------
    def _train_epoch(self, epoch: int) -> dict[str, float]:
        """One pass over this rank's share of the training set; returns the running means
        of the loss terms."""
        cfg = self.cfg
        _set_seeds(cfg.seed, epoch)
        self.data.train.set_epoch(epoch)
        order = np.random.default_rng([cfg.seed, epoch]).permutation(len(self.data.train))
        per_rank = len(order) // self.world
        order = order[self.rank * per_rank : (self.rank + 1) * per_rank]
        batches = _batches(order, cfg.batch_size)
        bar = self._progress_bar(epoch, len(batches))
        run: dict[str, float] = {}
        for i, idx in enumerate(batches):
            terms = self._step(idx, epoch + (i + 1) / len(batches))
            for k, v in terms.items():
                run[k] = run.get(k, 0.0) + (v.item() - run.get(k, 0.0)) / (i + 1)
            if bar is not None:
                bar.update(1)
                bar.set_postfix({k: f"{v:.4g}" for k, v in run.items()})
        if bar is not None:
            bar.close()
        return run

    def _step(self, idx: NDArray[np.int64], when: float) -> dict[str, torch.Tensor]:
        """One optimiser step on the training samples ``idx``, the schedule then set to the
        fractional epoch ``when``; returns the loss terms."""
        batch = self.task.collate(self.data.train, idx, self.cfg.device)
        with autocast(self.cfg.device, self.precision):
            out = self.net(batch.image)
        loss = self.task.loss(out, batch)
        self.optimizer.zero_grad(set_to_none=True)
        loss.total.backward()
        self.optimizer.step()
        self.scheduler.step(when)
        return loss.terms

    def _progress_bar(self, epoch: int, total: int) -> Any:
        if not (self.progress and self.rank == 0):
            return None
        from tqdm import tqdm

        return tqdm(
            total=total,
            desc=f"epoch {epoch + 1}/{self.cfg.epochs}",
            file=sys.stderr,
            dynamic_ncols=True,
        )

    def _end_epoch(
        self, epoch: int, run: dict[str, float], t0: float, writer: Any
    ) -> dict[str, Any]:
        """Validate, commit the epoch's files and log its row of metrics (rank 0)."""
        val = validate(self.task, self.model, self.data.val, self.cfg.device, self.precision)
        row = {
            "epoch": epoch + 1,
            "lr": self.optimizer.param_groups[0]["lr"],
            **{f"train_{k}": v for k, v in run.items()},
            **val,
            "seconds": time.perf_counter() - t0,
        }
        state = self.state
        score = val[self.task.best_metric]
        improved = score < state.best
        state.best = min(state.best, score)
        if improved:
            state.best_epoch = epoch + 1
        state.history.append(row)
        self._commit(row, improved)
        if writer is not None:
            for k, v in row.items():
                writer.add_scalar(k, v, epoch + 1)
        log.info("epoch %d: %s", epoch + 1, row)
        return row

    def _commit(self, row: dict[str, Any], improved: bool) -> None:
        """``last.pt``, ``metrics.csv`` and, when validation improved, ``best.pt`` of the
        epoch just done, as one unit (:func:`sandreg.train.commit.commit`)."""
        cfg, state = self.cfg, self.state
        doc = checkpoint_doc(
            self.model,
            optimizer=self.optimizer.state_dict(),
            scheduler=self.scheduler.state_dict(),
            epoch=state.epoch,
            best_val=state.best,
            best_epoch=state.best_epoch,
            metrics=row,
            history=list(state.history),
            rng={"torch": torch.get_rng_state(), "numpy_seed": [cfg.seed, state.epoch]},
            data_checksum=self.data.checksums,
            train_config=cfg.to_dict(),
            train_families=self.train_families,
        )
        writers: dict[str, Callable[[Path], object]] = {
            "last.pt": functools.partial(write_checkpoint_file, doc=doc),
            "metrics.csv": functools.partial(_write_metrics, rows=state.history),
        }
        if improved:
            writers["best.pt"] = functools.partial(write_checkpoint_file, doc=doc)
        commit(self.out, writers, epoch=state.epoch)
