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
    p.add_argument("--preset", default="compact", help="model size: compact (default) or paper")
    p.add_argument("--epochs", type=positive_int, default=15)
    p.add_argument("--batch-size", type=positive_int, default=16)
    p.add_argument("--lr", type=positive_float, default=3e-4)
    p.add_argument(
        "--alphas",
        default=None,
        metavar="A1,A2,A3",
        help="weights of log BCE, log Dice, log MSE (default 1,1,0.1)",
    )
    p.add_argument(
        "--seed",
        type=bounded(int, "an integer from 0 to 2**32 - 1", low=0, high=2**32 - 1),
        default=0,
    )
    p.add_argument("--device", default="cpu", help="cpu or cuda")
    p.add_argument(
        "--precision",
        choices=("auto", "bf16", "fp32"),
        default="auto",
        help="auto: bf16 autocast on CUDA or a CPU with native bf16, else fp32",
    )
    p.add_argument("--no-augment", action="store_true", help="no flips/rotations")
    p.add_argument("--max-train", type=positive_int, default=None, help="cap training samples")
    p.add_argument(
        "--max-val", type=positive_int, default=2000, help="validation samples per epoch"
    )
    p.add_argument("--threads", type=positive_int, default=None, help="torch CPU threads")
    p.add_argument("--resume", action="store_true", help="continue from OUT/last.pt")
    p.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override a model init argument, e.g. --set detach_region=true",
    )


def run(args: argparse.Namespace) -> int:
    from sandreg.models.loss import DEFAULT_ALPHAS
    from sandreg.train.loop import TrainConfig, train

    logging.getLogger("sandreg").setLevel(logging.INFO)
    alphas = DEFAULT_ALPHAS
    if args.alphas:
        vals = tuple(float(v) for v in args.alphas.split(","))
        if len(vals) != 3:
            raise SystemExit("--alphas needs three comma-separated numbers")
        alphas = (vals[0], vals[1], vals[2])
    cfg = TrainConfig(
        data=args.data,
        out=args.out,
        preset=args.preset,
        epochs=args.epochs,
        batch_size=args.batch_size,
        lr=args.lr,
        alphas=alphas,
        seed=args.seed,
        device=args.device,
        precision=args.precision,
        augment=not args.no_augment,
        max_train=args.max_train,
        max_val=args.max_val,
        threads=args.threads,
        model_overrides=_overrides(args.set),
    )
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
