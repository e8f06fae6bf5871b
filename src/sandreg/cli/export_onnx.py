"""``sandreg export-onnx``: write the network as an ONNX file for torch-free inference."""

from __future__ import annotations

import argparse

HELP = "export the network to ONNX (what sandreg plan runs on the CPU)"


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--weights", metavar="FILE.pt", help="checkpoint (default: the shipped one)")
    p.add_argument("--out", required=True, metavar="FILE.onnx", help="the ONNX file to write")
    p.add_argument(
        "--precision",
        choices=("int8", "fp32"),
        default="int8",
        help="int8 (default, as shipped: quantised, faster on the CPU) or fp32",
    )


def run(args: argparse.Namespace) -> int:
    from sandreg._atomic import check_writable
    from sandreg._extras import require
    from sandreg.errors import OptionError

    require("torch", "sandreg export-onnx")
    require("onnx", "sandreg export-onnx")
    if args.precision == "int8":
        require("onnxruntime", "sandreg export-onnx --precision int8 (its quantiser)")
    from sandreg.models.checkpoint import read_checkpoint
    from sandreg.models.export import export_onnx

    check_writable(args.out)
    if args.weights is not None:
        doc = read_checkpoint(args.weights, None)  # a missing or foreign file: one line, exit 2
        from sandreg.models.kinds import get_kind

        kind = get_kind(str(doc["model_name"]))
        if args.precision not in kind.export_precisions:
            raise OptionError(
                f"--precision {args.precision}: a {kind.title} model exports in "
                f"{' or '.join(kind.export_precisions)} only"
            )
    path = export_onnx(args.out, args.weights, precision=args.precision)
    print(f"wrote {path} ({path.stat().st_size / 2**20:.1f} MiB)")
    return 0
