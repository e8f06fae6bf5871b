"""``sandreg train``: train the S&Reg network on dataset folders."""

from __future__ import annotations

import argparse
import logging
import math
from typing import Any

from sandreg.cli.types import bounded, device, int_range, loss_weights, positive_int, workers_int
from sandreg.errors import OptionError
from sandreg.models.kinds import MODEL_KINDS  # torch-free

DEFAULT_MODEL = "sreg"  # TrainConfig's default (sandreg.train.config imports torch)

HELP = "train the S&Reg network (checkpoint every epoch, --resume)"


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--data",
        required=True,
        action="append",
        metavar="DIR",
        help="dataset folder (repeat to mix, e.g. generated + CEMP TRAIN)",
    )
    p.add_argument(
        "--out",
        default="runs/train",
        metavar="DIR",
        help="checkpoints and metrics.csv (default runs/train)",
    )
    # The settings default to None here: a fresh run fills in TrainConfig's defaults, a
    # --resume the values recorded in last.pt (an option given that differs is refused).
    p.add_argument(
        "--model",
        choices=[DEFAULT_MODEL, *(n for n in MODEL_KINDS.names() if n != DEFAULT_MODEL)],
        default=None,
        help="sreg (default): the S&Reg network; field: a distance field per goal (issue "
        "13; needs datasets made by 'sandreg data fields')",
    )
    p.add_argument(
        "--preset", default=None, help="model size: compact (default) or paper (sreg only)"
    )
    p.add_argument("--epochs", type=int_range(1, 100_000), default=None, help="(default 15)")
    p.add_argument("--batch-size", type=int_range(1, 65_536), default=None, help="(default 16)")
    p.add_argument(
        "--lr",
        type=bounded(float, "a number > 0 and at most 10", low=0.0, high=10.0, strict_low=True),
        default=None,
        help="(default 3e-4)",
    )
    p.add_argument(
        "--alphas",
        type=loss_weights,
        default=None,
        metavar="A1,A2,A3[,A4]",
        help="weights of log BCE, log Dice, log MSE and log path recall (default 1,1,0.1,0)",
    )
    p.add_argument(
        "--seed",
        type=bounded(int, "an integer from 0 to 2**32 - 1", low=0, high=2**32 - 1),
        default=None,
        help="(default 0)",
    )
    p.add_argument("--device", type=device, default=None, help="cpu (default) or cuda")
    p.add_argument(
        "--precision",
        choices=("auto", "bf16", "fp32"),
        default=None,
        help="auto (default): bf16 autocast on CUDA or a CPU with native bf16, else fp32",
    )
    p.add_argument(
        "--no-augment",
        action="store_const",
        const=False,
        dest="augment",
        default=None,
        help="no flips/rotations",
    )
    p.add_argument("--max-train", type=positive_int, default=None, help="cap training samples")
    p.add_argument(
        "--max-val",
        type=positive_int,
        default=None,
        help="validation samples per epoch (default 2000)",
    )
    p.add_argument(
        "--init",
        default=None,
        metavar="CHECKPOINT",
        help="start from this checkpoint's weights (a fresh optimizer and schedule), e.g. "
        "src/sandreg/models/weights/sreg-compact.pt to fine-tune the shipped model",
    )
    p.add_argument(
        "--path-floor",
        type=bounded(float, "a number from 0 to 1", low=0.0, high=1.0),
        default=None,
        help="added to the path recall term inside its log (default 0.02; 0 pulls ever "
        "harder towards covering the whole path, which widens the regions)",
    )
    p.add_argument("--threads", type=workers_int, default=None, help="torch CPU threads")
    p.add_argument(
        "--resume",
        action="store_true",
        help="continue from OUT/last.pt with its recorded settings (the options left out "
        "keep their recorded values; --epochs, --device and --threads may change; any other "
        "option that differs is refused)",
    )
    p.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override a model init argument, e.g. --set detach_region=true",
    )


def run(args: argparse.Namespace) -> int:
    import dataclasses
    from pathlib import Path

    from sandreg._extras import require

    require("torch", "sandreg train")
    from sandreg._atomic import check_writable_folder
    from sandreg.data.store import Dataset
    from sandreg.models.kinds import get_kind
    from sandreg.train.config import TrainConfig, recorded_config
    from sandreg.train.loop import train

    # everything that can be refused is refused before train() makes the output folder
    out = check_writable_folder(args.out, "--out")
    if args.resume and not (out / "last.pt").is_file():
        raise OptionError(f"--resume: no checkpoint {out / 'last.pt'}")
    if args.init is not None and not Path(args.init).is_file():
        raise OptionError(f"--init: no checkpoint {args.init}")
    recorded = recorded_config(args.out) if args.resume else None
    base = TrainConfig.from_dict(recorded).to_dict() if recorded else {}
    kind = args.model or base.get("model") or DEFAULT_MODEL
    overrides = _overrides(args.set, kind)
    preset = args.preset or base.get("preset") or "compact"
    model = {**(base.get("model_overrides") or {}), **overrides}
    presets = get_kind(kind).load("presets")
    size = dataclasses.replace(presets.get(preset), **model).input_size
    datasets = [(folder, Dataset.open(folder)) for folder in args.data]
    for folder, ds in datasets:
        shape = ds[0].occupied.shape if len(ds) else (size, size)
        if shape != (size, size):
            raise OptionError(
                f"--data {folder}: its maps are {shape[1]}x{shape[0]} px, the model takes "
                f"{size}x{size} (--set input_size={shape[0]} for square maps)"
            )
    logging.getLogger("sandreg").setLevel(logging.INFO)
    given: dict[str, object] = {
        k: getattr(args, k)
        for k in (
            "preset",
            "epochs",
            "batch_size",
            "lr",
            "seed",
            "device",
            "precision",
            "augment",
            "max_train",
            "max_val",
            "threads",
            "init",
            "path_floor",
            "model",
        )
        if getattr(args, k) is not None
    }
    if args.alphas:
        given["alphas"] = tuple(float(v) for v in args.alphas)
    if args.set:
        given["model_overrides"] = overrides
    base.update(given, data=args.data, out=args.out)
    cfg = TrainConfig.from_dict(base)
    final = train(cfg, resume=args.resume)
    if final:
        print("final " + "  ".join(f"{k} {v:.4g}" for k, v in final.items()))
    return 0


def _overrides(items: list[str], kind: str = DEFAULT_MODEL) -> dict[str, Any]:
    """``--set KEY=VALUE`` for model init arguments: a known key, a value of its type
    (integers >= 1, dropout in [0, 1), true/false for flags, [..] for channel lists)."""
    import dataclasses
    import json

    from sandreg.models.kinds import get_kind

    config_class: Any = get_kind(kind).load("network").config_class
    fields = {f.name: f for f in dataclasses.fields(config_class)}
    defaults = config_class()
    out: dict[str, Any] = {}
    for item in items:
        key, sep, value = item.partition("=")
        key = key.strip().replace("-", "_")
        if not sep or not key:
            raise OptionError(f"--set: expected KEY=VALUE, got {item!r}")
        if key not in fields:
            raise OptionError(f"--set {key}: not a model argument (known: {', '.join(fields)})")
        try:
            parsed = json.loads(value.lower() if value.lower() in ("true", "false") else value)
        except json.JSONDecodeError:
            parsed = value
        default = getattr(defaults, key)
        parsed = tuple(parsed) if isinstance(parsed, list) else parsed
        if not _fits(key, default, parsed):
            raise OptionError(f"--set {key}: bad value {value!r} (default {default!r})")
        out[key] = parsed
    return out


def _fits(key: str, default: object, value: object) -> bool:
    def count(v: object) -> bool:
        return isinstance(v, int) and not isinstance(v, bool) and 1 <= v <= 2**20

    if isinstance(default, bool):
        return isinstance(value, bool)
    if isinstance(default, int):
        return count(value)
    if isinstance(default, float):
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            return False
        return 0.0 <= value < 1.0 if key == "dropout" else math.isfinite(value)
    if isinstance(default, tuple):
        return (
            isinstance(value, tuple) and len(value) == len(default) and all(count(v) for v in value)
        )
    return False
