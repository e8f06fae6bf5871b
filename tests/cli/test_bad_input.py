"""Bad values for every option of every command: exit 2, exactly one line on
stderr naming the option or file, no traceback, nothing left in the working folder (where
every output points) and the inputs untouched.

The table runs the CLI's ``main`` in-process (a case costs milliseconds); the cases that
need a folder the user cannot write run in one child process as an unprivileged user
(``conftest.unprivileged``), since root may write anywhere (``-m slow``), and in this process
with that folder unwritable to the commands' permission checks.  Placeholders in the cases:

``{ds}`` a valid dataset, ``{file}`` a text file, ``{dir}`` an empty folder, ``{missing}`` a
path that does not exist, ``{png}`` a valid map, ``{dirpng}`` a folder named ``.png``,
``{badpng}`` text named ``.png``, ``{bools}`` a JSON goals file of true/false, ``{badpt}``
text named ``.pt``, ``{shipped}`` the shipped weights, ``{sregonnx}`` the shipped float ONNX
file, ``{ro}`` a folder nobody may write (only in ``UNWRITABLE``).
"""

from __future__ import annotations

import contextlib
import errno
import io
import json
import logging
import os
import shutil
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from conftest import unprivileged
from sandreg.cli.main import main
from sandreg.data.build import generate_dataset
from sandreg.data.generate import GeneratorConfig
from sandreg.models.checkpoint import shipped_weights_path
from sandreg.models.kinds import get_kind
from sandreg.models.runtime import shipped_path

HUGE = str(2**80)
PLAN = ["plan", "--scenario", "simple", "--planner", "oracle"]
SREG = ["plan", "--scenario", "simple", "--planner", "sreg"]
MAP = ["plan", "--goals", "2.5,2.5;10.5,10.5", "--planner", "oracle"]
GEN = ["data", "generate", "--out", "d", "--n", "2"]
CEMP = ["data", "import-cemp", "{dir}", "--out", "c"]
SHOW = ["data", "show", "{ds}", "--out", "g.png"]
STATS = ["data", "stats", "{ds}", "--out", "s"]
TRAIN = ["train", "--data", "{ds}", "--out", "t", "--epochs", "1", "--set", "input_size=64"]
EVAL = ["evaluate", "--data", "{ds}", "--out", "r"]
BPL = ["bench", "planners", "--json", "b.json"]
BSR = ["bench", "sreg", "--json", "b.json"]
BPA = ["bench", "paper", "--out", "p"]
BIN = ["bench", "inference", "--json", "b.json"]
ONNX = ["export-onnx", "--out", "m.onnx"]

# (arguments, what the one line must name)
CASES: list[tuple[list[str], str]] = [
    # the top level
    ([], "COMMAND"),
    (["nope"], "nope"),
    (["--bogus", "scenarios"], "--bogus"),
    (["scenarios", "extra"], "extra"),
    # plan: map and scenario
    (["plan", "--map", "{missing}.png", "--goals", "1,1;2,2"], "missing.png"),
    (["plan", "--map", "{dirpng}", "--goals", "1,1;2,2"], "folder.png"),
    (["plan", "--map", "{badpng}", "--goals", "1,1;2,2"], "bad.png"),
    (["plan", "--map", "{file}", "--goals", "1,1;2,2"], "notes.txt"),
    (["plan", "--goals", "1,1;2,2"], "--map"),
    (["plan", "--scenario", "bogus"], "bogus"),
    (["plan", "--scenario", "simple", "--map", "{png}"], "--map"),
    # plan: goals
    ([*MAP, "--map", "{png}", "--goals", "nan,1;2,2"], "goal 0"),
    ([*MAP, "--map", "{png}", "--goals", "1e400,1;2,2"], "goal 0"),
    ([*MAP, "--map", "{png}", "--goals", "a,b;2,2"], "goal 0"),
    ([*MAP, "--map", "{png}", "--goals", "1,2,3;2,2"], "goal 0"),
    ([*MAP, "--map", "{png}", "--goals", "-5,2;2.5,2.5"], "goal 0"),
    ([*MAP, "--map", "{png}", "--goals", HUGE + ",2;2.5,2.5"], "goal 0"),
    ([*MAP, "--map", "{png}", "--goals", "2.5,2.5"], "at least 2"),
    (["plan", "--map", "{png}", "--goals-file", "{missing}.csv"], "missing.csv"),
    (["plan", "--map", "{png}", "--goals-file", "{dir}"], "empty"),
    (["plan", "--map", "{png}", "--goals-file", "{file}"], "notes.txt"),
    (["plan", "--map", "{png}", "--goals-file", "{bools}"], "bools.json"),
    ([*PLAN, "--goals-frame", "world"], "--goals-frame"),
    ([*PLAN, "--goals-frame", "metres"], "--goals-frame"),
    # plan: planner, tour, seed
    ([*PLAN, "--planner", "bogus"], "bogus"),
    ([*PLAN, "--tour", "bogus"], "--tour"),
    (["plan", "--scenario", "complex-24", "--planner", "oracle", "--tour", "exact"], "exact"),
    ([*PLAN, "--seed", "-1"], "--seed"),
    ([*PLAN, "--seed", "nan"], "--seed"),
    ([*PLAN, "--seed", "1.5"], "--seed"),
    # plan: routes and robots
    ([*PLAN, "--start", "1,2,3"], "--start"),
    ([*PLAN, "--start", "nan,2"], "--start"),
    ([*PLAN, "--start", "x,y"], "--start"),
    ([*PLAN, "--end", "200,200"], "--end needs --start"),
    ([*PLAN, "--open"], "--open needs --start"),
    ([*PLAN, "--start", "20.5,20.5", "--open", "--end", "200,200"], "--open and --end"),
    ([*PLAN, "--start", "150.5,115.5"], "the start at (150.5, 115.5) is inside an obstacle"),
    ([*PLAN, "--start", "20.5,20.5", "--end", "900,5"], "the end at (900, 5)"),
    ([*PLAN, "--start", "-5,20"], "the start at (-5, 20)"),
    ([*PLAN, "--robots", "0"], "--robots"),
    ([*PLAN, "--robots", "65"], "--robots"),
    ([*PLAN, "--robots", "2"], "--robots needs --start"),
    ([*PLAN, "--robots", "2", "--start", "20.5,20.5", "--open"], "--robots"),
    ([*PLAN, "--objective", "total"], "--objective"),
    ([*PLAN, "--objective", "fastest"], "--objective"),
    # plan: planner options
    ([*SREG, "--weights", "{missing}.pt"], "missing.pt"),
    ([*SREG, "--weights", "{dir}"], "empty"),
    ([*SREG, "--weights", "{badpt}"], "bad.pt"),
    ([*SREG, "--weights", "{file}"], "notes.txt"),
    ([*PLAN, "--weights", "{badpt}"], "--weights"),
    ([*SREG, "--device", "cuda"], "cuda"),
    ([*SREG, "--device", "bogus"], "bogus"),
    ([*PLAN, "--device", "cpu"], "--device"),
    ([*SREG, "--runtime", "bogus"], "--runtime"),
    ([*SREG, "--runtime", "openvino", "--weights", "{badonnx}"], "bad.onnx"),
    ([*SREG, "--runtime", "onnx", "--weights", "{badonnx}"], "bad.onnx"),
    ([*SREG, "--runtime", "openvino", "--weights", "{badpt}"], "needs .onnx"),
    ([*SREG, "--max-samples", "0"], "--max-samples"),
    ([*SREG, "--max-samples", "-1"], "--max-samples"),
    ([*SREG, "--max-samples", "nan"], "--max-samples"),
    ([*SREG, "--max-samples", HUGE], "--max-samples"),
    ([*SREG, "--max-samples", "ten"], "--max-samples"),
    ([*PLAN, "--max-samples", "100"], "--max-samples"),
    (["plan", "--scenario", "simple", "--planner", "sff", "--step-size", "0"], "--step-size"),
    (["plan", "--scenario", "simple", "--planner", "sff", "--step-size", "-1"], "--step-size"),
    (["plan", "--scenario", "simple", "--planner", "sff", "--step-size", "nan"], "--step-size"),
    (["plan", "--scenario", "simple", "--planner", "sff", "--step-size", "inf"], "--step-size"),
    ([*PLAN, "--time-limit", "0"], "--time-limit"),
    ([*PLAN, "--time-limit", "nan"], "--time-limit"),
    ([*SREG, "--time-limit", "1"], "--time-limit"),  # sreg takes no time limit
    ([*SREG, "--k", "-0.1"], "--k"),
    ([*SREG, "--k", "1.5"], "--k"),
    ([*SREG, "--k", "nan"], "--k"),
    ([*PLAN, "--no-refine"], "--no-refine"),
    ([*PLAN, "--set", "bogus=1"], "bogus"),
    ([*PLAN, "--set", "noequals"], "--set"),
    ([*PLAN, "--set", "=1"], "--set"),
    ([*SREG, "--set", "threshold=nan"], "threshold"),
    ([*SREG, "--set", "lengths=bogus"], "lengths"),
    ([*SREG, "--set", "max_samples=-5"], "max_samples"),
    ([*SREG, "--set", "max_samples=" + HUGE], "max_samples"),
    ([*SREG, "--set", "k=abc"], "k"),
    # plan: robot radius, threshold, unknown
    ([*PLAN, "--robot-radius", "-3"], "--robot-radius"),
    ([*PLAN, "--robot-radius", "nan"], "--robot-radius"),
    ([*PLAN, "--robot-radius", "inf"], "--robot-radius"),
    ([*PLAN, "--robot-radius", HUGE], "robot radius"),
    ([*PLAN, "--robot-radius-m", "0.2"], "--robot-radius-m"),
    ([*PLAN, "--robot-radius", "1", "--robot-radius-m", "1"], "--robot-radius"),
    ([*MAP, "--map", "{png}", "--threshold", "0"], "--threshold"),
    ([*MAP, "--map", "{png}", "--threshold", "256"], "--threshold"),
    ([*MAP, "--map", "{png}", "--threshold", "nan"], "--threshold"),
    ([*PLAN, "--threshold", "100"], "--threshold"),
    ([*PLAN, "--unknown", "free"], "--unknown"),
    ([*MAP, "--map", "{png}", "--unknown", "free"], "--unknown"),
    ([*MAP, "--map", "{png}", "--unknown", "bogus"], "--unknown"),
    # plan: outputs
    ([*PLAN, "--json", ""], "--json"),
    ([*PLAN, "--json", "{dir}"], "empty"),
    ([*PLAN, "--json", "{file}/x.json"], "notes.txt"),
    ([*PLAN, "--json", "{missing}/x.json"], "missing"),
    ([*PLAN, "--image", "x.jpg"], "--image"),
    ([*PLAN, "--image", "{missing}/x.png"], "missing"),
    ([*PLAN, "--json", "x.png", "--image", "x.png"], "same file"),
    (["plan", "--map", "{png}", "--goals", "1,1;2,2", "--image", "{png}"], "--image"),
    # scenarios takes nothing
    (["scenarios", "--n", "3"], "--n"),
    # data generate
    (["data"], "ACTION"),
    (["data", "bogus"], "bogus"),
    (["data", "generate", "--n", "2"], "--out"),
    ([*GEN, "--n", "0"], "--n"),
    ([*GEN, "--n", "-1"], "--n"),
    ([*GEN, "--n", "nan"], "--n"),
    ([*GEN, "--n", HUGE], "--n"),
    ([*GEN, "--n", "two"], "--n"),
    ([*GEN, "--seed", "-1"], "--seed"),
    ([*GEN, "--seed", HUGE], "--seed"),
    ([*GEN, "--seed", "nan"], "--seed"),
    ([*GEN, "--size", "0"], "--size"),
    ([*GEN, "--size", "31"], "--size"),
    ([*GEN, "--size", "4097"], "--size"),
    ([*GEN, "--size", "inf"], "--size"),
    ([*GEN, "--shard-size", "0"], "--shard-size"),
    ([*GEN, "--shard-size", HUGE], "--shard-size"),
    ([*GEN, "--band", "-5"], "--band"),
    ([*GEN, "--band", "0"], "--band"),
    ([*GEN, "--band", "nan"], "--band"),
    ([*GEN, "--band", "inf"], "--band"),
    ([*GEN, "--band", HUGE], "--band"),
    ([*GEN, "--workers", "0"], "--workers"),
    ([*GEN, "--workers", "-2"], "--workers"),
    ([*GEN, "--workers", HUGE], "--workers"),
    ([*GEN, "--families", "bogus"], "--families"),
    ([*GEN, "--families", ","], "--families"),
    ([*GEN, "--families", ""], "--families"),
    ([*GEN, "--executor", "bogus"], "--executor"),
    (["data", "generate", "--out", "{file}", "--n", "2"], "notes.txt"),
    (["data", "generate", "--out", "{file}/d", "--n", "2"], "notes.txt"),
    (["data", "generate", "--out", "{ds}", "--n", "3", "--seed", "5"], "ds"),
    # data import-cemp
    (["data", "import-cemp", "{missing}", "--out", "c"], "missing"),
    (["data", "import-cemp", "{file}", "--out", "c"], "notes.txt"),
    (CEMP, "empty"),
    (["data", "import-cemp", "{dir}"], "--out"),
    ([*CEMP, "--workers", "0"], "--workers"),
    ([*CEMP, "--band", "nan"], "--band"),
    ([*CEMP, "--shard-size", "0"], "--shard-size"),
    # data show
    (["data", "show", "{missing}", "--out", "g.png"], "missing"),
    (["data", "show", "{file}", "--out", "g.png"], "notes.txt"),
    (["data", "show", "{dir}", "--out", "g.png"], "empty"),
    (["data", "show", "{ds}"], "--out"),
    ([*SHOW, "--n", "0"], "--n"),
    ([*SHOW, "--n", "257"], "--n"),
    ([*SHOW, "--n", "nan"], "--n"),
    ([*SHOW, "--seed", "-1"], "--seed"),
    ([*SHOW, "--seed", HUGE], "--seed"),
    ([*SHOW, "--split", "bogus"], "--split"),
    (["data", "show", "{ds}", "--out", "g.xyz"], "--out"),
    (["data", "show", "{ds}", "--out", "{dirpng}"], "folder.png"),
    (["data", "show", "{ds}", "--out", "{file}/g.png"], "notes.txt"),
    (["data", "show", "{ds}", "--out", "{missing}/g.png"], "missing"),
    # data stats
    (["data", "stats", "{missing}", "--out", "s"], "missing"),
    (["data", "stats", "{file}", "--out", "s"], "notes.txt"),
    (["data", "stats", "{dir}", "--out", "s"], "empty"),
    (["data", "stats", "{ds}", "--out", "{file}"], "notes.txt"),
    (["data", "stats", "{ds}", "--out", "{file}/s"], "notes.txt"),
    (["data", "stats", "{ds}", "--out", ""], "--out"),
    # train
    (["train"], "--data"),
    (["train", "--data", "{missing}", "--out", "t"], "missing"),
    (["train", "--data", "{file}", "--out", "t"], "notes.txt"),
    (["train", "--data", "{dir}", "--out", "t"], "empty"),
    (["train", "--data", "{ds}", "--data", "{dir}", "--out", "t"], "empty"),
    (["train", "--data", "{ds}", "--out", "{file}"], "notes.txt"),
    (["train", "--data", "{ds}", "--out", "{file}/t"], "notes.txt"),
    (["train", "--data", "{ds}"], "input_size"),  # 64 px maps for a 256 px model
    ([*TRAIN, "--resume"], "--resume"),
    ([*TRAIN, "--preset", "bogus"], "bogus"),
    ([*TRAIN, "--epochs", "0"], "--epochs"),
    ([*TRAIN, "--epochs", HUGE], "--epochs"),
    ([*TRAIN, "--epochs", "1.5"], "--epochs"),
    ([*TRAIN, "--batch-size", "0"], "--batch-size"),
    ([*TRAIN, "--batch-size", HUGE], "--batch-size"),
    ([*TRAIN, "--lr", "0"], "--lr"),
    ([*TRAIN, "--lr", "-1"], "--lr"),
    ([*TRAIN, "--lr", "nan"], "--lr"),
    ([*TRAIN, "--lr", "inf"], "--lr"),
    ([*TRAIN, "--lr", HUGE], "--lr"),
    ([*TRAIN, "--alphas", "1,2"], "--alphas"),
    ([*TRAIN, "--alphas", "a,b,c"], "--alphas"),
    ([*TRAIN, "--alphas", "nan,1,1"], "--alphas"),
    ([*TRAIN, "--alphas", "-1,1,1"], "--alphas"),
    ([*TRAIN, "--alphas", "0,0,0"], "--alphas"),
    ([*TRAIN, "--seed", "-1"], "--seed"),
    ([*TRAIN, "--seed", HUGE], "--seed"),
    ([*TRAIN, "--device", "cuda"], "--device"),
    ([*TRAIN, "--device", "cuda:7"], "--device"),
    ([*TRAIN, "--device", "bogus"], "--device"),
    ([*TRAIN, "--precision", "fp8"], "--precision"),
    ([*TRAIN, "--max-train", "0"], "--max-train"),
    ([*TRAIN, "--max-val", "-1"], "--max-val"),
    ([*TRAIN, "--threads", "0"], "--threads"),
    ([*TRAIN, "--init", "{missing}"], "--init"),
    ([*TRAIN, "--init", "{badpt}"], "--init"),
    ([*TRAIN, "--init", "{shipped}"], "--init"),  # a 256 px model for a 64 px run
    ([*TRAIN, "--path-floor", "-0.1"], "--path-floor"),
    ([*TRAIN, "--model", "field"], "sandreg data fields"),  # a dataset without fields
    ([*TRAIN, "--model", "bogus"], "--model"),
    ([*TRAIN, "--threads", HUGE], "--threads"),
    ([*TRAIN, "--set", "bogus=1"], "bogus"),
    ([*TRAIN, "--set", "noequals"], "--set"),
    ([*TRAIN, "--set", "head_hidden=abc"], "head_hidden"),
    ([*TRAIN, "--set", "head_hidden=-1"], "head_hidden"),
    ([*TRAIN, "--set", "dropout=1.5"], "dropout"),
    ([*TRAIN, "--set", "detach_region=3"], "detach_region"),
    ([*TRAIN, "--set", "encoder_channels=[4,8]"], "encoder_channels"),
    # evaluate
    (["evaluate", "--out", "r"], "--data"),
    (["evaluate", "--data", "{ds}", "--cemp", "{dir}", "--out", "r"], "--cemp"),
    (["evaluate", "--data", "{ds}"], "--out"),
    (["evaluate", "--data", "{missing}", "--out", "r"], "missing"),
    (["evaluate", "--data", "{file}", "--out", "r"], "notes.txt"),
    (["evaluate", "--data", "{dir}", "--out", "r"], "empty"),
    (["evaluate", "--cemp", "{missing}", "--out", "r"], "missing"),
    (["evaluate", "--cemp", "{dir}", "--out", "r"], "empty"),
    ([*EVAL, "--weights", "{missing}.pt"], "missing.pt"),
    ([*EVAL, "--weights", "{badpt}"], "bad.pt"),
    ([*EVAL, "--weights", "{dir}"], "empty"),
    ([*EVAL, "--runtime", "onnx", "--weights", "{badpt}"], "bad.pt"),
    ([*EVAL, "--runtime", "openvino", "--weights", "{badonnx}"], "bad.onnx"),
    ([*EVAL, "--split", "bogus"], "--split"),
    ([*EVAL, "--model", "field", "--weights", "{badonnx}"], "bad.onnx"),
    ([*EVAL, "--model", "field", "--weights", "{sregonnx}"], "not a sandreg distance-field"),
    (["bench", "sreg", "--field-weights", "{badonnx}"], "--field-weights"),
    (["bench", "sreg", "--field", "--field-weights", "{sregonnx}"], "distance-field"),
    (["bench", "paper", "--out", "p", "--field-weights", "{badonnx}"], "bad.onnx"),
    (["plan", "--scenario", "simple", "--planner", "sreg-field", "--weights", "{badpt}"], "bad.pt"),
    (["evaluate", "--data", "{ds}", "--split", "all", "--out", "r"], "64x64"),
    ([*EVAL, "--lengths", "bogus"], "--lengths"),
    (["evaluate", "--data", "{ds}", "--out", "{file}"], "notes.txt"),
    (["evaluate", "--data", "{ds}", "--out", "{file}/r"], "notes.txt"),
    ([*EVAL, "--max", "0"], "--max"),
    ([*EVAL, "--max", "-3"], "--max"),
    ([*EVAL, "--max", "nan"], "--max"),
    ([*EVAL, "--device", "cuda"], "--device"),
    ([*EVAL, "--device", "bogus"], "--device"),
    ([*EVAL, "--precision", "fp8"], "--precision"),
    ([*EVAL, "--runtime", "bogus"], "--runtime"),
    ([*EVAL, "--batch-size", "0"], "--batch-size"),
    ([*EVAL, "--batch-size", HUGE], "--batch-size"),
    # bench planners
    (["bench"], "BENCH"),
    (["bench", "bogus"], "bogus"),
    ([*BPL, "--scenarios", "bogus"], "--scenarios"),
    ([*BPL, "--scenarios", ","], "--scenarios"),
    ([*BPL, "--queries", "0"], "--queries"),
    ([*BPL, "--queries", HUGE], "--queries"),
    ([*BPL, "--seeds", "0"], "--seeds"),
    ([*BPL, "--seeds", HUGE], "--seeds"),
    ([*BPL, "--budget", "0"], "--budget"),
    ([*BPL, "--budget", HUGE], "--budget"),
    ([*BPL, "--budget", "nan"], "--budget"),
    ([*BPL, "--step-size", "-1"], "--step-size"),
    ([*BPL, "--step-size", "0"], "--step-size"),
    ([*BPL, "--step-size", "nan"], "--step-size"),
    ([*BPL, "--step-size", HUGE], "--step-size"),
    (["bench", "planners", "--json", "{dir}"], "empty"),
    (["bench", "planners", "--json", "{file}/b.json"], "notes.txt"),
    (["bench", "planners", "--json", "{missing}/b.json"], "missing"),
    # bench sreg
    ([*BSR, "--scenarios", "bogus"], "--scenarios"),
    ([*BSR, "--scenarios", ""], "--scenarios"),
    ([*BSR, "--seeds", "0"], "--seeds"),
    ([*BSR, "--seeds", HUGE], "--seeds"),
    ([*BSR, "--many-goals", "-3"], "--many-goals"),
    ([*BSR, "--many-goals", "1"], "--many-goals"),
    ([*BSR, "--many-goals", "201"], "--many-goals"),
    ([*BSR, "--many-goals", "nan"], "--many-goals"),
    ([*BSR, "--many-goals-runs", "0"], "--many-goals-runs"),
    (["bench", "sreg", "--json", "{dir}"], "empty"),
    (["bench", "sreg", "--json", "{file}/b.json"], "notes.txt"),
    # bench paper
    ([*BPA, "--runs", "0"], "--runs"),
    ([*BPA, "--runs", HUGE], "--runs"),
    ([*BPA, "--runs", "-1"], "--runs"),
    ([*BPA, "--workers", "0"], "--workers"),
    ([*BPA, "--workers", HUGE], "--workers"),
    (["bench", "paper", "--out", "{file}"], "notes.txt"),
    (["bench", "paper", "--out", "{file}/p"], "notes.txt"),
    (["bench", "paper", "--out", "{missing}/p"], "missing"),
    # bench inference
    ([*BIN, "--weights", "{missing}.onnx"], "missing.onnx"),
    ([*BIN, "--weights", "{file}"], "notes.txt"),
    ([*BIN, "--weights", ","], "--weights"),
    ([*BIN, "--scenario", "bogus"], "--scenario"),
    ([*BIN, "--threads", "0"], "--threads"),
    ([*BIN, "--threads", "1,x"], "--threads"),
    ([*BIN, "--threads", HUGE], "--threads"),
    ([*BIN, "--spin", "maybe"], "--spin"),
    ([*BIN, "--batch-size", "0"], "--batch-size"),
    ([*BIN, "--repeats", HUGE], "--repeats"),
    (["bench", "inference", "--json", "{dir}"], "empty"),
    (["bench", "inference", "--json", "{file}/b.json"], "notes.txt"),
    # export-onnx
    (["export-onnx"], "--out"),
    ([*ONNX, "--precision", "int4"], "--precision"),
    ([*ONNX, "--weights", "{missing}.pt"], "missing.pt"),
    ([*ONNX, "--weights", "{badpt}"], "bad.pt"),
    ([*ONNX, "--weights", "{dir}"], "empty"),
    (["export-onnx", "--out", "{dir}"], "empty"),
    (["export-onnx", "--out", "{file}/m.onnx"], "notes.txt"),
    (["export-onnx", "--out", "{missing}/m.onnx"], "missing"),
]

# outputs in a folder the user may not write, one per command that writes
UNWRITABLE: list[tuple[list[str], str]] = [
    ([*PLAN, "--json", "{ro}/x.json"], "ro"),
    ([*PLAN, "--image", "{ro}/x.png"], "ro"),
    (["data", "generate", "--out", "{ro}/d", "--n", "2"], "ro"),
    (["data", "import-cemp", "{dir}", "--out", "{ro}/c"], "ro"),
    (["data", "show", "{ds}", "--out", "{ro}/g.png"], "ro"),
    (["data", "stats", "{ds}", "--out", "{ro}/s"], "ro"),
    (["train", "--data", "{ds}", "--out", "{ro}/t"], "ro"),
    (["evaluate", "--data", "{ds}", "--out", "{ro}/r"], "ro"),
    (["bench", "planners", "--json", "{ro}/b.json"], "ro"),
    (["bench", "sreg", "--json", "{ro}/b.json"], "ro"),
    (["bench", "paper", "--out", "{ro}/p"], "ro"),
    (["bench", "inference", "--json", "{ro}/b.json"], "ro"),
    (["export-onnx", "--out", "{ro}/m.onnx"], "ro"),
]


@pytest.fixture(scope="module")
def inputs(tmp_path_factory: pytest.TempPathFactory) -> dict[str, str]:
    root = tmp_path_factory.mktemp("inputs")
    generate_dataset(
        root / "ds", 4, seed=3, config=GeneratorConfig(size=64, families=("blocks",)), workers=1
    )
    (root / "notes.txt").write_text("not a map, not a dataset\n")
    (root / "empty").mkdir()
    (root / "folder.png").mkdir()
    (root / "bad.png").write_text("not a picture")
    (root / "bad.pt").write_text("not a checkpoint")
    (root / "bad.onnx").write_text("not a network")
    (root / "bools.json").write_text("[[true, false], [3, 4]]")
    Image.fromarray(np.full((16, 16), 255, np.uint8)).save(root / "map.png")
    ro = root / "ro"
    ro.mkdir()
    ro.chmod(0o555)
    return {
        "ds": str(root / "ds"),
        "file": str(root / "notes.txt"),
        "dir": str(root / "empty"),
        "missing": str(root / "missing"),
        "png": str(root / "map.png"),
        "dirpng": str(root / "folder.png"),
        "badpng": str(root / "bad.png"),
        "badpt": str(root / "bad.pt"),
        "badonnx": str(root / "bad.onnx"),
        "bools": str(root / "bools.json"),
        "ro": str(ro),
        "shipped": str(shipped_weights_path()),
        "sregonnx": str(shipped_path(get_kind("sreg"), "openvino")),
        "_root": str(root),
    }


@pytest.fixture(scope="module", autouse=True)
def _one_parser_and_one_shipped_model() -> Iterator[None]:
    """What every in-process case repeats, done once for the module: ``main`` builds its
    whole parser (every command's module and options: ~10 ms a call), and ``evaluate``
    loads the shipped network before it looks at ``--data`` (~0.3 s a call).  The same
    parser, and the same loaded shipped model, serve every case (the cases give other
    weights as files, which load as always)."""
    import sandreg.cli.main as cli
    from sandreg.models import checkpoint

    parser = cli.build_parser()
    real_load = checkpoint.load_model
    shipped: dict[str, object] = {}

    def load_model(weights=None, *args, **kwargs):
        if weights is not None or args or set(kwargs) - {"device"}:
            return real_load(weights, *args, **kwargs)
        device = kwargs.get("device", "cpu")
        if device not in shipped:
            shipped[device] = real_load(None, device=device)
        return shipped[device]

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(cli, "build_parser", lambda: parser)
        mp.setattr(checkpoint, "load_model", load_model)
        yield


def _snapshot(root: Path) -> list[tuple[str, int]]:
    return sorted(
        (str(p.relative_to(root)), p.stat().st_size if p.is_file() else -1) for p in root.rglob("*")
    )


def invoke(argv: list[str]) -> tuple[int, str]:
    """``main(argv)`` as the ``sandreg`` script runs it: the exit code and stderr."""
    err = io.StringIO()
    logging.root.handlers.clear()  # main's logging handler then writes to this stderr
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        try:
            code: object = main(argv)
        except SystemExit as exc:
            code = exc.code
            if isinstance(code, str):  # what the interpreter does with SystemExit("text")
                print(code, file=sys.stderr)
                code = 1
    logging.root.handlers.clear()
    return (code if isinstance(code, int) else 0 if code is None else 1), err.getvalue()


def _fill(args: list[str], inputs: dict[str, str]) -> list[str]:
    return [a.format(**inputs) for a in args]


def _check(code: int, stderr: str, named: str) -> None:
    lines = [line for line in stderr.splitlines() if line.strip()]
    assert code == 2, (code, stderr[-800:])
    assert len(lines) == 1, stderr[-800:]
    assert named in lines[0], lines[0]
    assert "Traceback" not in stderr and "internal error" not in stderr


@pytest.fixture
def workdir(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Iterator[Path]:
    work = tmp_path / "work"
    work.mkdir()
    monkeypatch.chdir(work)
    yield work


@pytest.mark.timeout(60)
@pytest.mark.parametrize(("args", "named"), CASES, ids=[" ".join(a) for a, _ in CASES])
def test_bad_value_is_one_line_exit_2(inputs, workdir, args, named) -> None:
    before = _snapshot(Path(inputs["_root"]))
    code, stderr = invoke(_fill(args, inputs))
    _check(code, stderr, named)
    assert list(workdir.iterdir()) == [], "files left behind"
    assert _snapshot(Path(inputs["_root"])) == before, "an input was changed"


CHILD = """
import contextlib, io, json, logging, sys
from sandreg.cli.main import main
results = []
for argv in json.loads(sys.argv[1]):
    err = io.StringIO()
    logging.root.handlers.clear()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        try:
            code = main(argv)
        except SystemExit as exc:
            code = exc.code if isinstance(exc.code, int) else 1
    results.append([code, err.getvalue()])
print(json.dumps(results))
"""


@pytest.mark.slow
def test_unwritable_output_folders_as_a_user(inputs, tmp_path) -> None:
    """Every command that writes, pointed into a folder the user may not write (as root,
    run as ``nobody``): exit 2, one line, nothing written."""
    work = tmp_path / "work"
    work.mkdir()
    work.chmod(0o777)
    argvs = [_fill(a, inputs) for a, _ in UNWRITABLE]
    r = subprocess.run(
        unprivileged([sys.executable, "-c", CHILD, json.dumps(argvs)]),
        capture_output=True,
        text=True,
        cwd=work,
        env={**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)},
        timeout=300,
    )
    assert r.returncode == 0, r.stderr[-2000:]
    results = json.loads(r.stdout.strip().splitlines()[-1])
    failures = []
    for (args, named), (code, stderr) in zip(UNWRITABLE, results):
        try:
            _check(code, stderr.replace(inputs["ro"], "{ro}"), "{" + named + "}")
        except AssertionError as exc:
            failures.append(f"{' '.join(args)}: {exc}")
    assert not failures, "\n".join(failures)
    assert list(Path(inputs["ro"]).iterdir()) == [] and list(work.iterdir()) == []


@pytest.mark.parametrize(("args", "named"), UNWRITABLE, ids=[" ".join(a) for a, _ in UNWRITABLE])
def test_unwritable_output_folder_in_process(inputs, workdir, monkeypatch, args, named) -> None:
    """The test above in this process: ``{ro}`` is unwritable as for a user who may not
    write there (root may write anywhere): the permission checks (``os.access``) say so and
    making a folder in it fails with EACCES; whatever a command wrote there anyway is seen.
    Exit 2, one line naming the folder, nothing written there or in the working folder,
    the inputs untouched."""
    ro = Path(inputs["ro"]).resolve()
    real_access, real_mkdir = os.access, os.mkdir

    def inside(path: object) -> bool:
        if isinstance(path, int):
            return False
        p = Path(os.fsdecode(path)).resolve()  # type: ignore[arg-type]
        return p == ro or ro in p.parents

    def access(path, mode, *a, **kw) -> bool:
        if mode & os.W_OK and inside(path):
            return False
        return real_access(path, mode, *a, **kw)

    def mkdir(path, *a, **kw) -> None:
        if inside(Path(os.fsdecode(path)).parent):
            raise PermissionError(errno.EACCES, os.strerror(errno.EACCES), os.fsdecode(path))
        real_mkdir(path, *a, **kw)

    monkeypatch.setattr(os, "access", access)
    monkeypatch.setattr(os, "mkdir", mkdir)
    before = _snapshot(Path(inputs["_root"]))
    try:
        code, stderr = invoke(_fill(args, inputs))
        _check(code, stderr.replace(inputs["ro"], "{ro}"), "{" + named + "}")
        assert list(ro.iterdir()) == [] and list(workdir.iterdir()) == [], "files left behind"
        assert _snapshot(Path(inputs["_root"])) == before, "an input was changed"
    finally:  # the next case starts from an empty {ro}
        for left in ro.iterdir():
            shutil.rmtree(left) if left.is_dir() else left.unlink()
