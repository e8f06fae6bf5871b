"""A plain PyTorch training loop for the S&Reg network.

Adam; ``CosineAnnealingWarmRestarts(T_0=1, T_mult=2)`` from lr 3e-4, stepped by fractional
epoch; a checkpoint every epoch (``last.pt``) and the best on validation (``best.pt``);
``metrics.csv`` (and TensorBoard when installed); resumable; DistributedDataParallel under
``torchrun`` (gloo on CPU, NCCL on CUDA).
"""

from __future__ import annotations

import csv
import dataclasses
import logging
import math
import os
import random
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch
import torch.distributed as dist

from sandreg.data.store import Dataset
from sandreg.errors import SandregError
from sandreg.models.checkpoint import read_checkpoint, save_checkpoint
from sandreg.models.loss import DEFAULT_ALPHAS, geometric_loss
from sandreg.models.sreg import SRegConfig, SRegNet, preset
from sandreg.train.data import PairTensors
from sandreg.train.precision import autocast, resolve_precision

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
    alphas: tuple[float, float, float] = DEFAULT_ALPHAS
    seed: int = 0
    device: str = "cpu"
    precision: str = "auto"
    augment: bool = True
    max_train: int | None = None
    max_val: int | None = 2000
    threads: int | None = None
    model_overrides: dict[str, Any] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        d = dataclasses.asdict(self)
        d["alphas"] = list(self.alphas)
        return d


def _subset(idx: np.ndarray, cap: int | None, seed: int) -> np.ndarray:
    if cap is None or len(idx) <= cap:
        return idx
    rng = np.random.default_rng(seed)
    return np.sort(rng.choice(idx, size=cap, replace=False))


def build_datasets(cfg: TrainConfig) -> tuple[PairTensors, PairTensors, list[str]]:
    """Train and validation tensors from the splits of every dataset folder."""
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
    train = PairTensors(train_parts, augment=cfg.augment, seed=cfg.seed)
    val = PairTensors(val_parts, augment=False, seed=cfg.seed)
    return train, val, [ds.checksum for ds in dsets]


def _batches(order: np.ndarray, batch_size: int) -> list[np.ndarray]:
    return [order[i : i + batch_size] for i in range(0, len(order), batch_size)]


def _collate(ds: PairTensors, idx: np.ndarray, device: str) -> tuple[torch.Tensor, ...]:
    items = [ds[int(k)] for k in idx]
    x = (
        torch.stack([it[0] for it in items])
        .to(device)
        .contiguous(memory_format=torch.channels_last)
    )
    y = torch.stack([it[1] for it in items]).to(device)
    length = torch.stack([it[2] for it in items]).to(device)
    return x, y, length


def _rank_world() -> tuple[int, int]:
    if dist.is_available() and dist.is_initialized():
        return dist.get_rank(), dist.get_world_size()
    return 0, 1


def evaluate_tensors(
    model: torch.nn.Module, ds: PairTensors, cfg: TrainConfig, precision: str
) -> dict[str, float]:
    """Validation losses and headline metrics on ``ds`` (lengths reported in pixels)."""
    model.eval()
    sums = {"total": 0.0, "bce": 0.0, "dice": 0.0, "mse": 0.0}
    rel, dice_scores = [], []
    n = 0
    with torch.no_grad():
        for idx in _batches(np.arange(len(ds)), max(cfg.batch_size, 32)):
            x, y, length = _collate(ds, idx, cfg.device)
            with autocast(cfg.device, precision):
                out = model(x)
            terms = geometric_loss(out, y, length, cfg.alphas)
            for k, v in zip(sums, terms):
                sums[k] += v.item() * len(idx)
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
    if rank == 0:
        out.mkdir(parents=True, exist_ok=True)

    train_ds, val_ds, checksums = build_datasets(cfg)
    model_cfg = dataclasses.replace(preset(cfg.preset), **cfg.model_overrides)
    torch.manual_seed(cfg.seed)  # the initial weights depend on the seed alone
    model = SRegNet(model_cfg).to(cfg.device)
    model.to(memory_format=torch.channels_last)  # type: ignore[call-overload]
    opt = torch.optim.Adam(model.parameters(), lr=cfg.lr)
    sched = torch.optim.lr_scheduler.CosineAnnealingWarmRestarts(opt, T_0=1, T_mult=2)
    start_epoch, best = 0, math.inf
    last = out / "last.pt"
    if resume:
        if not last.is_file():
            raise TrainError(f"--resume: no checkpoint {last}")
        doc = read_checkpoint(last)
        if doc.get("data_checksum") != checksums:
            raise TrainError(f"--resume: {last} was trained on other data (checksums differ)")
        if SRegConfig.from_dict(doc["config"]) != model_cfg:
            raise TrainError(f"--resume: {last} holds a different model configuration")
        model.load_state_dict(doc["state_dict"])
        opt.load_state_dict(doc["optimizer"])
        sched.load_state_dict(doc["scheduler"])
        start_epoch, best = int(doc["epoch"]), float(doc["best_val"])
        torch.set_rng_state(doc["rng"]["torch"])
        log.info("resumed from %s at epoch %d", last, start_epoch)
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
    metrics_path = out / "metrics.csv"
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
        run = {"total": 0.0, "bce": 0.0, "dice": 0.0, "mse": 0.0}
        for i, idx in enumerate(batches):
            x, y, length = _collate(train_ds, idx, cfg.device)
            with autocast(cfg.device, precision):
                out_t = net(x)
            terms = geometric_loss(out_t, y, length, cfg.alphas)
            opt.zero_grad(set_to_none=True)
            terms.total.backward()
            opt.step()
            sched.step(epoch + (i + 1) / len(batches))
            for k, v in zip(run, terms):
                run[k] += (v.item() - run[k]) / (i + 1)
            if bar is not None:
                bar.update(1)
                bar.set_postfix(
                    loss=f"{run['total']:.3f}",
                    bce=f"{run['bce']:.4f}",
                    dice=f"{run['dice']:.3f}",
                    mse=f"{run['mse']:.2e}",
                )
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
            extra = {
                "optimizer": opt.state_dict(),
                "scheduler": sched.state_dict(),
                "epoch": epoch + 1,
                "best_val": best,
                "metrics": row,
                "rng": {"torch": torch.get_rng_state(), "numpy_seed": [cfg.seed, epoch + 1]},
                "data_checksum": checksums,
                "train_config": cfg.to_dict(),
            }
            save_checkpoint(last, model, **extra)
            if improved:
                save_checkpoint(out / "best.pt", model, **extra)
            new = not metrics_path.exists() or epoch == 0
            with open(metrics_path, "w" if new else "a", newline="") as fh:
                w = csv.DictWriter(fh, fieldnames=list(row))
                if new:
                    w.writeheader()
                w.writerow(row)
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
