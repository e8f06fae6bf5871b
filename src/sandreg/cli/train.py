"""``sandreg train``: train the S&Reg network on dataset folders."""

from __future__ import annotations

import argparse
import logging

from sandreg.cli.types import bounded, positive_float, positive_int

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
    p.add_argument("--preset", default=None, help="model size: compact (default) or paper")
    p.add_argument("--epochs", type=positive_int, default=None, help="(default 15)")
    p.add_argument("--batch-size", type=positive_int, default=None, help="(default 16)")
    p.add_argument("--lr", type=positive_float, default=None, help="(default 3e-4)")
    p.add_argument(
        "--alphas",
        default=None,
        metavar="A1,A2,A3",
        help="weights of log BCE, log Dice, log MSE (default 1,1,0.1)",
    )
    p.add_argument(
        "--seed",
        type=bounded(int, "an integer from 0 to 2**32 - 1", low=0, high=2**32 - 1),
        default=None,
        help="(default 0)",
    )
    p.add_argument("--device", default=None, help="cpu (default) or cuda")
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
    p.add_argument("--threads", type=positive_int, default=None, help="torch CPU threads")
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
    from sandreg.train.loop import TrainConfig, recorded_config, train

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
        )
        if getattr(args, k) is not None
    }
    if args.alphas:
        vals = tuple(float(v) for v in args.alphas.split(","))
        if len(vals) != 3:
            raise SystemExit("--alphas needs three comma-separated numbers")
        given["alphas"] = (vals[0], vals[1], vals[2])
    if args.set:
        given["model_overrides"] = _overrides(args.set)
    recorded = recorded_config(args.out) if args.resume else None
    base = TrainConfig.from_dict(recorded).to_dict() if recorded else {}
    base.update(given, data=args.data, out=args.out)
    cfg = TrainConfig.from_dict(base)
    final = train(cfg, resume=args.resume)
    if final:
        print("final " + "  ".join(f"{k} {v:.4g}" for k, v in final.items()))
    return 0


def _overrides(items: list[str]) -> dict[str, object]:
    import json

    out: dict[str, object] = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep:
            raise SystemExit(f"--set needs KEY=VALUE, got {item!r}")
        try:
            parsed = json.loads(value.lower() if value.lower() in ("true", "false") else value)
        except json.JSONDecodeError:
            parsed = value
        out[key.strip()] = tuple(parsed) if isinstance(parsed, list) else parsed
    return out
