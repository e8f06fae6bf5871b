"""``sandreg evaluate``: judge the network against exact ground truth."""

from __future__ import annotations

import argparse
from collections.abc import Iterator
from typing import Any

from sandreg.cli.types import device, int_range, positive_int
from sandreg.data.sample import Sample

HELP = "evaluate the network on a dataset split or a CEMP split folder"


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--weights", default=None, help="checkpoint (default: the shipped weights)")
    from sandreg.models.kinds import MODEL_KINDS

    p.add_argument(
        "--model",
        choices=MODEL_KINDS.names(),
        default="sreg",
        help="sreg (default): the S&Reg network; field: the distance-field network "
        "(--weights default: the shipped ones)",
    )
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument("--data", metavar="DIR", help="a sandreg dataset folder")
    src.add_argument(
        "--cemp", metavar="SPLIT_FOLDER", help="e.g. ../shared/datasets/cemp/TEST/SEEN"
    )
    p.add_argument(
        "--split",
        choices=("train", "val", "test", "all"),
        default="test",
        help="with --data: which split (default test)",
    )
    p.add_argument("--out", required=True, metavar="REPORT_DIR")
    p.add_argument(
        "--max", type=positive_int, default=None, help="evaluate at most this many cases"
    )
    p.add_argument("--device", type=device, default="cpu")
    p.add_argument(
        "--precision",
        choices=("auto", "bf16", "fp32"),
        default="auto",
        help="torch runtime: autocast precision",
    )
    p.add_argument(
        "--runtime",
        choices=("auto", "torch", "openvino", "onnx"),
        default=None,
        help="torch (default where the network ships a .pt, or for .pt weights), openvino "
        "(the shipped float .onnx in bf16, as planning runs on a CPU with bf16), onnx (ONNX "
        "Runtime on the shipped .onnx) or auto (what planning runs)",
    )
    p.add_argument("--batch-size", type=int_range(1, 65_536), default=32)
    p.add_argument(
        "--lengths",
        choices=("region", "regression"),
        default="region",
        help="region (default; what the planner uses: a real path kept to the predicted "
        "region) or regression (the network's regression head)",
    )


def run(args: argparse.Namespace) -> int:
    import logging

    from sandreg._atomic import check_writable_folder
    from sandreg.evaluation import evaluate_samples, write_report
    from sandreg.models.kinds import get_kind
    from sandreg.models.runtime import load_predictor

    check_writable_folder(args.out, "--out")  # before any work; nothing is made here
    kind = get_kind(args.model)
    runtime = args.runtime
    if runtime is None:  # PyTorch where the network has a checkpoint, as training judges it
        pt = args.weights is not None and str(args.weights).lower().endswith(".pt")
        runtime = "torch" if pt or (args.weights is None and "torch" in kind.shipped) else "auto"
    predictor: Any = load_predictor(
        kind.name,
        runtime,
        args.weights,
        device=args.device,
        batch_size=args.batch_size,
        precision=args.precision,
    )
    precision = predictor.backend.precision
    weights = predictor.backend.path
    skipped: list[dict[str, object]] = []
    if args.cemp:
        from sandreg.data.cemp import CempSplit, UnreachableCase

        split = CempSplit(args.cemp)
        cases = split.cases[: args.max] if args.max else split.cases

        def gen() -> Iterator[Sample]:
            for c in cases:
                try:
                    yield split.sample(c, size=predictor.input_size)
                except UnreachableCase as exc:
                    logging.getLogger(__name__).warning("%s", exc)
                    skipped.append({"case": c, "reason": str(exc)})

        samples: Iterator[Sample] = gen()
        source = {"cemp": str(args.cemp)}
    else:
        from sandreg.data.store import Dataset

        ds = Dataset.open(args.data)
        idx = list(range(len(ds))) if args.split == "all" else list(ds.split(args.split))
        idx = idx[: args.max] if args.max else idx
        size = predictor.input_size
        shape = ds[idx[0]].occupied.shape if idx else (size, size)
        if shape != (size, size):
            from sandreg.errors import OptionError

            raise OptionError(
                f"--data: the network takes {size}x{size} px maps, {args.data} holds "
                f"{shape[1]}x{shape[0]} px ones (sandreg data generate --size {size})"
            )
        samples = (ds[i] for i in idx)
        source = {"data": str(args.data), "split": args.split, "data_checksum": ds.checksum}
    ev = evaluate_samples(predictor, samples, batch_size=args.batch_size, lengths=args.lengths)
    ev.skipped = skipped
    info = {
        "weights": str(weights),
        "precision": precision,
        **source,
    }
    m = write_report(ev, args.out, info=info)
    print(f"cases             {m['n']} (skipped {len(skipped)})")
    origin = (
        f"region path for {m['region_length_share']:.1%} of pairs, else regression"
        if args.lengths == "region"
        else "regression head"
    )
    print(f"lengths           {origin}")
    print(
        f"median rel error  {m['median_rel_error']:.2%}   (straight line "
        f"{m['median_rel_error_euclidean']:.2%}; regression head "
        f"{m['median_rel_error_network']:.2%})"
    )
    print(
        f"MAE / MSE         {m['mae']:.2f} px / {m['mse']:.1f} px^2   (straight line "
        f"{m['mae_euclidean']:.2f} / {m['mse_euclidean']:.1f}; ratio "
        f"{m['mse_ratio_to_euclidean']:.3f})"
    )
    print(
        f"p90 / p99 rel     {m['p90_rel_error']:.2%} / {m['p99_rel_error']:.2%}   "
        f"(worse than the straight line in {m['worse_than_straight_line']:.1%} of pairs)"
    )
    print(f"Dice / IoU        {m['dice']:.3f} / {m['iou']:.3f}")
    print(
        f"region connected  {m['region_connected']:.1%} (region > 0.5 plus the goal discs "
        "joins the goals through free pixels)"
    )
    for k, g in m["by_detour"].items():
        if g["n"]:
            print(
                f"  detour {k:9s} {g['n']:5d} pairs, median rel error {g['median_rel_error']:.2%}"
            )
    print(
        f"coverage          {m['coverage']:.1%} of the exact path inside the region "
        f"({m['coverage_share_ge_0.9']:.1%} of cases >= 90%)"
    )
    print(f"region area       {m['area']:.1%} of the free pixels on average")
    lengths_ms = (
        f" + {m['seconds_per_pair_lengths'] * 1e3:.1f} ms region lengths"
        if args.lengths == "region"
        else ""
    )
    print(
        f"time              {m['seconds_per_pair'] * 1e3:.1f} ms per pair ({precision})"
        + lengths_ms
    )
    print(f"wrote {args.out}/metrics.json, predictions.csv, lengths.png, regions.png")
    return 0
