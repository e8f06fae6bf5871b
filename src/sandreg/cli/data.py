"""``sandreg data``: generate, import, show and summarise training datasets."""

from __future__ import annotations

import argparse
import contextlib
import os
import sys
from typing import Any

import numpy as np

from sandreg import _json as strict_json
from sandreg.cli.types import bounded, int_range, name_list, positive_int, workers_int
from sandreg.data.build import (
    DEFAULT_SHARD_SIZE,
    derive_fields,
    export_cemp,
    generate_dataset,
    list_executors,
)
from sandreg.data.generate import GeneratorConfig
from sandreg.data.sample import DEFAULT_BAND_PX
from sandreg.data.store import Dataset
from sandreg.maps.families import list_families

HELP = "generate, import (CEMP), show and summarise training datasets"
BAND = bounded(float, "a number > 0 and at most 4096 (px)", low=0.0, high=4096.0, strict_low=True)
SHARD_SIZE = int_range(1, 1_000_000)


def add_arguments(p: argparse.ArgumentParser) -> None:
    sub = p.add_subparsers(dest="data_command", metavar="ACTION", required=True)

    g = sub.add_parser("generate", help="generate labelled samples (exact ground truth)")
    g.add_argument("--out", required=True, metavar="DIR", help="dataset folder (resumable)")
    g.add_argument(
        "--n",
        type=int_range(1, 100_000_000),
        default=16000,
        help="number of samples (default 16000)",
    )
    g.add_argument(
        "--seed",
        type=bounded(int, "an integer from 0 to 2**32 - 1", low=0, high=2**32 - 1),
        default=0,
    )
    g.add_argument(
        "--workers", type=workers_int, default=None, help="processes (default: all cores)"
    )
    g.add_argument(
        "--families",
        type=name_list("map family", list_families),
        default=",".join(list_families()),
        help=f"comma-separated mix of: {', '.join(list_families())} (default: all)",
    )
    g.add_argument(
        "--band",
        type=BAND,
        default=DEFAULT_BAND_PX,
        help=f"region label width in px (default {DEFAULT_BAND_PX:g})",
    )
    g.add_argument(
        "--size",
        type=bounded(int, "an integer from 32 to 4096", low=32, high=4096),
        default=256,
        help="map side in px (default 256)",
    )
    g.add_argument("--shard-size", type=SHARD_SIZE, default=DEFAULT_SHARD_SIZE)
    g.add_argument(
        "--executor",
        choices=list_executors(),
        default="process",
        help="process pool (default) or Ray (pip install 'sandreg[cluster]')",
    )
    g.set_defaults(_action=_generate)

    c = sub.add_parser("import-cemp", help="convert a CEMP split folder to our format")
    c.add_argument("split", metavar="SPLIT_FOLDER", help="e.g. ../shared/datasets/cemp/TRAIN")
    c.add_argument("--out", required=True, metavar="DIR")
    c.add_argument("--workers", type=workers_int, default=None)
    c.add_argument("--band", type=BAND, default=DEFAULT_BAND_PX)
    c.add_argument("--shard-size", type=SHARD_SIZE, default=DEFAULT_SHARD_SIZE)
    c.set_defaults(_action=_import_cemp)

    f = sub.add_parser(
        "fields",
        help="a copy of a dataset with the exact distance field from each sample's start",
    )
    f.add_argument("--data", required=True, metavar="DIR", help="the source dataset")
    f.add_argument("--out", required=True, metavar="DIR", help="dataset folder (resumable)")
    f.add_argument(
        "--n",
        type=positive_int,
        default=None,
        help="only the source's first N samples (default: all; fields are costly)",
    )
    f.add_argument("--workers", type=workers_int, default=None)
    f.add_argument("--shard-size", type=SHARD_SIZE, default=DEFAULT_SHARD_SIZE)
    f.set_defaults(_action=_fields)

    s = sub.add_parser("show", help="a grid of inputs and labels (paper Fig. 6a/b)")
    s.add_argument("dir", metavar="DIR")
    s.add_argument(
        "--n", type=bounded(int, "an integer from 1 to 256", low=1, high=256), default=16
    )
    s.add_argument("--out", required=True, metavar="grid.png")
    s.add_argument("--split", choices=("all", "train", "val", "test"), default="all")
    s.add_argument(
        "--seed",
        type=bounded(int, "an integer from 0 to 2**32 - 1", low=0, high=2**32 - 1),
        default=0,
        help="which samples to pick",
    )
    s.set_defaults(_action=_show)

    t = sub.add_parser("stats", help="counts per family and split; length/detour histograms")
    t.add_argument("dir", metavar="DIR")
    t.add_argument(
        "--out",
        metavar="FOLDER",
        default=None,
        help="where to write stats.json and the histogram PNGs (default: DIR)",
    )
    t.set_defaults(_action=_stats)


def run(args: argparse.Namespace) -> int:
    return int(args._action(args))


class _Progress:
    def __init__(self, total: int, desc: str) -> None:
        from tqdm import tqdm

        self.bar = tqdm(
            total=total,
            desc=desc,
            unit="sample",
            file=sys.stderr,
            disable=not sys.stderr.isatty() and os.environ.get("SANDREG_PROGRESS") != "1",
        )

    def __call__(self, done: int) -> None:
        self.bar.update(done - self.bar.n)

    def close(self) -> None:
        self.bar.close()


def _with_progress(total: int, desc: str, build: Any, *args: Any, **kwargs: Any) -> Dataset:
    """Run a dataset builder with a progress bar on stderr."""
    bar = _Progress(total, desc)
    try:
        ds: Dataset = build(*args, progress=bar, **kwargs)
    finally:
        bar.close()
    return ds


def _report(ds: Dataset) -> None:
    b = ds.manifest.get("build", {})
    secs, made = b.get("seconds_last_run", 0.0), b.get("samples_last_run", 0)
    rate = f", {made / secs:.1f} samples/s" if secs and made else ""
    print(f"dataset  {ds.root}: {len(ds)} samples in {len(ds.manifest['shards'])} shards")
    print(f"built    {made} samples in {secs:.1f} s on {b.get('workers')} workers{rate}")
    print(f"splits   {ds.manifest['splits']['counts']}")


def _generate(args: argparse.Namespace) -> int:
    families = tuple(f.strip() for f in args.families.split(",") if f.strip())
    config = GeneratorConfig(size=args.size, families=families, band_px=args.band)
    ds = _with_progress(
        args.n,
        "generate",
        generate_dataset,
        args.out,
        args.n,
        seed=args.seed,
        config=config,
        shard_size=args.shard_size,
        workers=args.workers,
        executor=args.executor,
    )
    _report(ds)
    return 0


def _import_cemp(args: argparse.Namespace) -> int:
    from sandreg._atomic import check_writable_folder
    from sandreg.data.cemp import CempSplit

    check_writable_folder(args.out, "--out")  # outputs first, as every command
    n = len(CempSplit(args.split))
    ds = _with_progress(
        n,
        "import",
        export_cemp,
        args.split,
        args.out,
        band_px=args.band,
        shard_size=args.shard_size,
        workers=args.workers,
    )
    _report(ds)
    return 0


def _fields(args: argparse.Namespace) -> int:
    from pathlib import Path

    from sandreg._atomic import check_writable_folder
    from sandreg.errors import OptionError

    src = Dataset.open(args.data)  # a missing or broken source: one line, exit 2
    if Path(args.out).resolve() == src.root.resolve():
        raise OptionError("--out: must not be the source dataset's folder")
    check_writable_folder(args.out, "--out")
    ds = _with_progress(
        min(len(src), args.n or len(src)),
        "fields",
        derive_fields,
        args.data,
        args.out,
        n=args.n,
        shard_size=args.shard_size,
        workers=args.workers,
    )
    _report(ds)
    return 0


def _show(args: argparse.Namespace) -> int:
    from sandreg._atomic import check_writable
    from sandreg.errors import OutputError
    from sandreg.plotting import save_sample_grid

    if not str(args.out).lower().endswith(".png"):
        raise OutputError(f"--out {args.out}: the grid is written as PNG; name it .png")
    check_writable(args.out)
    ds = Dataset.open(args.dir)
    pool = np.arange(len(ds)) if args.split == "all" else ds.split(args.split)
    rng = np.random.default_rng(args.seed)
    pick = np.sort(rng.choice(pool, size=min(args.n, len(pool)), replace=False))
    save_sample_grid([ds[int(k)] for k in pick], args.out)
    print(f"wrote {args.out} ({len(pick)} samples)")
    return 0


def _stats(args: argparse.Namespace) -> int:
    from sandreg._atomic import atomic_path, check_writable_folder
    from sandreg.data.stats import dataset_stats
    from sandreg.plotting import save_histogram

    ds = Dataset.open(args.dir)
    out = check_writable_folder(args.dir if args.out is None else args.out, "--out")
    out.mkdir(parents=True, exist_ok=True)
    st = dataset_stats(ds)
    arrays: dict[str, Any] = st.pop("_arrays")
    print(f"samples  {st['n']}   splits {st['splits']}")
    print(f"{'family':18s} {'train':>6s} {'val':>6s} {'test':>6s}")
    for fam, c in st["families"].items():
        print(f"{fam:18s} {c['train']:6d} {c['val']:6d} {c['test']:6d}")
    for key in ("length_px", "euclidean_px", "detour"):
        print(f"{key:12s} " + "  ".join(f"{k} {v:g}" for k, v in st[key].items()))
    print("detour share " + "  ".join(f"{k}: {v:.1%}" for k, v in st["detour_share"].items()))
    if "reference_over_exact" in st:
        r = st["reference_over_exact"]
        print("RRT*/exact   " + "  ".join(f"{k} {v:g}" for k, v in r.items()))
    # all three files or none: each is written to a temporary file first, and the renames
    # happen only when all three are written
    with contextlib.ExitStack() as stack:
        length_png = stack.enter_context(atomic_path(out / "length_hist.png"))
        detour_png = stack.enter_context(atomic_path(out / "detour_hist.png"))
        stats_json = stack.enter_context(atomic_path(out / "stats.json"))
        save_histogram(
            arrays["length"], length_png, title="exact path length", xlabel="length (px)"
        )
        save_histogram(
            arrays["detour"],
            detour_png,
            title="detour = length / straight-line distance",
            xlabel="detour",
        )
        with open(stats_json, "w") as fh:
            strict_json.dump(st, fh)
    print(f"wrote {out / 'stats.json'}, length_hist.png, detour_hist.png")
    return 0
