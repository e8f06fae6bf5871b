"""A plain PyTorch training loop for the S&Reg network.

Adam; ``CosineAnnealingWarmRestarts(T_0=1, T_mult=2)`` from lr 3e-4, stepped by fractional
epoch; a checkpoint every epoch (``last.pt``) and the best on validation (``best.pt``);
``metrics.csv`` (and TensorBoard when installed); resumable; DistributedDataParallel under
``torchrun`` (gloo on CPU, NCCL on CUDA).

The three files of an epoch are committed together (:mod:`sandreg.train.commit`): after a
kill at any instant, the next run (``--resume`` or not) first completes or discards the
interrupted commit, so ``metrics.csv`` has exactly the epochs of ``last.pt`` and ``best.pt``
is the best of them.  ``--resume`` continues with the recorded settings and refuses, naming
the option, a changed setting that would alter the training (:data:`FIXED_ON_RESUME`).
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
from typing import Any

import numpy as np
import torch
import torch.distributed as dist

from sandreg.data.store import Dataset
from sandreg.errors import SandregError
from sandreg.models.checkpoint import (
    MODELS,
    CheckpointError,
    check_state_fits,
    checkpoint_doc,
    model_config_of,
    read_checkpoint,
    write_checkpoint_file,
)
from sandreg.models.loss import DEFAULT_ALPHAS, PATH_LOG_FLOOR, geometric_loss
from sandreg.models.precision import autocast, resolve_precision
from sandreg.models.sreg import preset
from sandreg.train.commit import commit, recover
from sandreg.train.data import FieldTensors, PairTensors

log = logging.getLogger(__name__)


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
    """Which network: ``sreg`` (S&Reg, regions and lengths of goal pairs) or ``field``
    (a distance field per goal, :mod:`sandreg.models.field`; needs datasets with fields)."""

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


def _check_settings(cfg: TrainConfig, recorded: dict[str, Any], last: Path) -> None:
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


def _subset(idx: np.ndarray, cap: int | None, seed: int) -> np.ndarray:
    if cap is None or len(idx) <= cap:
        return idx
    rng = np.random.default_rng(seed)
    return np.sort(rng.choice(idx, size=cap, replace=False))


def build_datasets(cfg: TrainConfig) -> tuple[Any, Any, list[str]]:
    """Train and validation tensors from the splits of every dataset folder
    (:class:`PairTensors` for S&Reg, :class:`FieldTensors` for a field model)."""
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
    checksums = [ds.checksum for ds in dsets]
    if cfg.model == "field":
        try:
            f_train = FieldTensors(train_parts, augment=cfg.augment, seed=cfg.seed)
            f_val = FieldTensors(val_parts, augment=False, seed=cfg.seed)
        except ValueError as exc:
            raise TrainError(f"--model field: {exc}") from None
        return f_train, f_val, checksums
    paths = len(cfg.alphas) == 4 and cfg.alphas[3] > 0
    train = PairTensors(train_parts, augment=cfg.augment, seed=cfg.seed, paths=paths)
    val = PairTensors(val_parts, augment=False, seed=cfg.seed, paths=paths)
    return train, val, checksums


def model_config(cfg: TrainConfig) -> Any:
    """The configuration of the network ``cfg`` trains: its preset with ``--set`` applied."""
    if cfg.model == "field":
        from sandreg.models.field import FIELD_PRESETS

        base: Any = FIELD_PRESETS.get(cfg.preset)
    else:
        base = preset(cfg.preset)
    return dataclasses.replace(base, **cfg.model_overrides)


def _loss(cfg: TrainConfig, out: Any, y: torch.Tensor, length: torch.Tensor, path: Any) -> Any:
    """The run's loss terms (a NamedTuple whose first entry is the total)."""
    if cfg.model == "field":
        from sandreg.models.field import field_loss

        return field_loss(out, y)
    return geometric_loss(out, y, length, cfg.alphas, path=path, path_floor=cfg.path_floor)


def _batches(order: np.ndarray, batch_size: int) -> list[np.ndarray]:
    return [order[i : i + batch_size] for i in range(0, len(order), batch_size)]


def _collate(
    ds: Any, idx: np.ndarray, device: str
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor | None]:
    """Image, region label, normalised length and (when ``ds.paths``) the path mask."""
    items = [ds[int(k)] for k in idx]
    x = (
        torch.stack([it[0] for it in items])
        .to(device)
        .contiguous(memory_format=torch.channels_last)
    )
    target = torch.stack([it[1] for it in items]).to(device)
    length = torch.stack([it[2] for it in items]).to(device)
    path = target[:, 1:2] if target.shape[1] > 1 else None
    return x, target[:, :1], length, path


def _rank_world() -> tuple[int, int]:
    if dist.is_available() and dist.is_initialized():
        return dist.get_rank(), dist.get_world_size()
    return 0, 1


def evaluate_tensors(
    model: torch.nn.Module, ds: Any, cfg: TrainConfig, precision: str
) -> dict[str, float]:
    """Validation losses and headline metrics on ``ds`` (lengths reported in pixels).

    S&Reg: the regression head's median relative error and the thresholded region's Dice.
    Field: the median, over samples, of the field's mean relative error."""
    from sandreg.models.field import FIELD_FLOOR

    model.eval()
    sums: dict[str, float] = {}
    rel, dice_scores = [], []
    n = 0
    with torch.no_grad():
        for idx in _batches(np.arange(len(ds)), max(cfg.batch_size, 32)):
            x, y, length, path = _collate(ds, idx, cfg.device)
            with autocast(cfg.device, precision):
                out = model(x)
            terms = _loss(cfg, out, y, length, path)
            for k, v in zip(terms._fields, terms):
                sums[k] = sums.get(k, 0.0) + v.item() * len(idx)
            if cfg.model == "field":
                reach = torch.isfinite(y)
                t = torch.where(reach, y, torch.zeros_like(y))
                err = (out.field.float() - t).abs() / t.clamp_min(FIELD_FLOOR) * reach
                per = err.sum((1, 2, 3)) / reach.sum((1, 2, 3)).clamp_min(1)
                rel.append(per.cpu().numpy())
                n += len(idx)
                continue
            pred = out.length.float() * ds.diagonal
            true = length * ds.diagonal
            rel.append((torch.abs(pred - true) / true.clamp_min(1e-6)).cpu().numpy())
            hard = (out.region.float() > 0.5).float()
            inter = (hard * y).sum((1, 2, 3))
            denom = (hard.sum((1, 2, 3)) + y.sum((1, 2, 3))).clamp_min(1.0)
            dice_scores.append((2 * inter / denom).cpu().numpy())
            n += len(idx)
    model.train()
    out_m = {f"val_{k}": v / max(n, 1) for k, v in sums.items()}
    out_m["val_median_rel_error"] = float(np.median(np.concatenate(rel)))
    if dice_scores:
        out_m["val_dice_hard"] = float(np.mean(np.concatenate(dice_scores)))
    return out_m


def _set_seeds(seed: int, epoch: int) -> None:
    s = (seed * 1_000_003 + epoch) % 2**31
    torch.manual_seed(s)
    random.seed(s)


def train(cfg: TrainConfig, *, resume: bool = False, progress: bool = True) -> dict[str, Any]:
    """Train (or resume) a model; returns the final epoch's metrics."""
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
    precision = resolve_precision(cfg.precision, cfg.device)
    out = Path(cfg.out)
    if cfg.model not in MODELS:
        known = ", ".join(MODELS.names())
        raise TrainError(f"--model: unknown model {cfg.model!r}; choose from {known}")
    model_cfg = model_config(cfg)
    init_state = _read_init(cfg.init, model_cfg, cfg.model) if cfg.init and not resume else None
    train_ds, val_ds, checksums = build_datasets(cfg)
    if rank == 0:
        out.mkdir(parents=True, exist_ok=True)
    train_families = sorted(
        {f for d in cfg.data for f in Dataset.open(d).manifest.get("families", {})}
    )
    torch.manual_seed(cfg.seed)  # the initial weights depend on the seed alone
    model: torch.nn.Module = MODELS.get(cfg.model)(model_cfg).to(cfg.device)
    model.to(memory_format=torch.channels_last)  # type: ignore[call-overload]
    opt = torch.optim.Adam(model.parameters(), lr=cfg.lr)
    sched = torch.optim.lr_scheduler.CosineAnnealingWarmRestarts(opt, T_0=1, T_mult=2)
    start_epoch, best, best_epoch = 0, math.inf, 0
    history: list[dict[str, Any]] = []
    last = out / "last.pt"
    if init_state is not None:
        try:
            check_state_fits(model, init_state, str(cfg.init))
        except CheckpointError as exc:
            raise TrainError(f"--init: {exc}") from None
        model.load_state_dict(init_state)
        log.info("starting from the weights in %s", cfg.init)
    if rank == 0:
        recover(out)  # complete or discard an epoch commit that a kill interrupted
    if world > 1:
        dist.barrier()
    if resume:
        if not last.is_file():
            raise TrainError(f"--resume: no checkpoint {last}")
        doc = read_checkpoint(last, None)  # another model is refused below, naming --model
        missing = [
            k
            for k in ("optimizer", "scheduler", "epoch", "best_val", "rng", "data_checksum")
            if k not in doc
        ]
        if missing:
            raise TrainError(
                f"--resume: {last} is not a training checkpoint (it lacks {', '.join(missing)})"
            )
        if isinstance(doc.get("train_config"), dict):
            _check_settings(cfg, doc["train_config"], last)
        if doc["model_name"] != cfg.model:
            raise TrainError(
                f"--resume: {last} holds a {doc['model_name']} model, not --model {cfg.model}"
            )
        if doc.get("data_checksum") != checksums:
            raise TrainError(f"--resume: {last} was trained on other data (checksums differ)")
        recorded_model = model_config_of(doc, last)
        if recorded_model != model_cfg:
            was, now = recorded_model.to_dict(), model_cfg.to_dict()
            diff = ", ".join(f"{k} {now[k]} (recorded: {was[k]})" for k in now if now[k] != was[k])
            raise TrainError(
                f"--resume: --preset/--set give a different model configuration than {last}: {diff}"
            )
        check_state_fits(model, doc["state_dict"], last)
        model.load_state_dict(doc["state_dict"])
        try:
            opt.load_state_dict(doc["optimizer"])
            sched.load_state_dict(doc["scheduler"])
            torch.set_rng_state(doc["rng"]["torch"])
            start_epoch, best = int(doc["epoch"]), float(doc["best_val"])
        except (KeyError, TypeError, ValueError, RuntimeError) as exc:
            first = (str(exc).strip().splitlines() or [type(exc).__name__])[0][:160]
            raise TrainError(f"--resume: {last} holds a broken training state ({first})") from None
        best_epoch = int(doc.get("best_epoch", 0))
        history = list(doc["history"]) if "history" in doc else []
        if len(history) != start_epoch:  # a run from before the history was kept
            history = _metric_rows(out / "metrics.csv", start_epoch)
        if rank == 0 and not (out / "best.pt").is_file() and start_epoch > 0:
            log.warning("%s is missing; it is written again when validation improves", out)
        log.info("resumed from %s at epoch %d", last, start_epoch)
        if start_epoch >= cfg.epochs:
            log.warning("%s is at epoch %d of %d: nothing to train", last, start_epoch, cfg.epochs)
    net: torch.nn.Module = model
    if world > 1:
        net = torch.nn.parallel.DistributedDataParallel(model)

    writer = None
    if rank == 0:
        try:
            from torch.utils.tensorboard import SummaryWriter

            writer = SummaryWriter(str(out / "tensorboard"))
        except Exception:  # tensorboard not installed
            writer = None
    final: dict[str, Any] = {}
    for epoch in range(start_epoch, cfg.epochs):
        t0 = time.perf_counter()
        _set_seeds(cfg.seed, epoch)
        train_ds.set_epoch(epoch)
        order = np.random.default_rng([cfg.seed, epoch]).permutation(len(train_ds))
        per_rank = len(order) // world
        order = order[rank * per_rank : (rank + 1) * per_rank]
        batches = _batches(order, cfg.batch_size)
        bar = None
        if progress and rank == 0:
            from tqdm import tqdm

            bar = tqdm(
                total=len(batches),
                desc=f"epoch {epoch + 1}/{cfg.epochs}",
                file=sys.stderr,
                dynamic_ncols=True,
            )
        run: dict[str, float] = {}
        for i, idx in enumerate(batches):
            x, y, length, path = _collate(train_ds, idx, cfg.device)
            with autocast(cfg.device, precision):
                out_t = net(x)
            terms = _loss(cfg, out_t, y, length, path)
            opt.zero_grad(set_to_none=True)
            terms.total.backward()
            opt.step()
            sched.step(epoch + (i + 1) / len(batches))
            for k, v in zip(terms._fields, terms):
                run[k] = run.get(k, 0.0) + (v.item() - run.get(k, 0.0)) / (i + 1)
            if bar is not None:
                bar.update(1)
                bar.set_postfix({k: f"{v:.4g}" for k, v in run.items()})
        if bar is not None:
            bar.close()
        if rank == 0:
            val = evaluate_tensors(model, val_ds, cfg, precision)
            row = {
                "epoch": epoch + 1,
                "lr": opt.param_groups[0]["lr"],
                **{f"train_{k}": v for k, v in run.items()},
                **val,
                "seconds": time.perf_counter() - t0,
            }
            improved = val["val_total"] < best
            best = min(best, val["val_total"])
            if improved:
                best_epoch = epoch + 1
            history.append(row)
            doc = checkpoint_doc(
                model,
                optimizer=opt.state_dict(),
                scheduler=sched.state_dict(),
                epoch=epoch + 1,
                best_val=best,
                best_epoch=best_epoch,
                metrics=row,
                history=list(history),
                rng={"torch": torch.get_rng_state(), "numpy_seed": [cfg.seed, epoch + 1]},
                data_checksum=checksums,
                train_config=cfg.to_dict(),
                train_families=train_families,
            )
            writers: dict[str, Callable[[Path], object]] = {
                "last.pt": functools.partial(write_checkpoint_file, doc=doc),
                "metrics.csv": functools.partial(_write_metrics, rows=history),
            }
            if improved:
                writers["best.pt"] = functools.partial(write_checkpoint_file, doc=doc)
            commit(out, writers, epoch=epoch + 1)
            if writer is not None:
                for k, v in row.items():
                    writer.add_scalar(k, v, epoch + 1)
            log.info("epoch %d: %s", epoch + 1, row)
            final = row
        if world > 1:
            dist.barrier()
    if writer is not None:
        writer.close()
    return final
