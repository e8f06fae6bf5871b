"""`data generate` on a damaged folder: a truncated, byte-flipped or undecodable shard is
rebuilt (byte-identical, with a warning); a failed start leaves no manifest that blocks the
folder; SIGTERM removes the temporary files and stops the workers."""

from __future__ import annotations

import json
import logging
import multiprocessing
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from procs import alive, children
from sandreg.data import build
from sandreg.data.build import generate_dataset
from sandreg.data.generate import GeneratorConfig
from sandreg.data.store import Dataset

CONFIG = GeneratorConfig(families=("blocks", "gaps"), size=64)
N, SHARD = 24, 4  # six shards
SHARDS = [f"shard-{i:05d}.npz" for i in range(N // SHARD)]


def _generate(out: Path, seed: int = 3) -> Dataset:
    return generate_dataset(out, N, seed=seed, config=CONFIG, shard_size=SHARD, workers=1)


@pytest.fixture(scope="module")
def clean(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("clean") / "ds"
    _generate(out)
    return out


def assert_same_as(out: Path, clean: Path) -> None:
    a, b = Dataset.open(out), Dataset.open(clean)
    assert a.manifest["shards"] == b.manifest["shards"]
    for name in SHARDS:
        assert (out / name).read_bytes() == (clean / name).read_bytes(), name
    assert sorted(p.name for p in out.iterdir()) == ["manifest.json", *SHARDS]
    a.verify()


def _truncate(path: Path) -> None:
    raw = path.read_bytes()
    path.write_bytes(raw[: len(raw) // 2])


def _flip(path: Path, where: float = 0.5) -> None:
    raw = bytearray(path.read_bytes())
    raw[int(len(raw) * where)] ^= 0x01
    path.write_bytes(bytes(raw))


def _empty_npz(path: Path) -> None:
    path.write_bytes(b"PK\x05\x06" + b"\0" * 18)  # a zip with nothing in it


@pytest.mark.parametrize(
    "damage", [_truncate, _flip, lambda p: _flip(p, 0.02), lambda p: _flip(p, 0.99), _empty_npz]
)
def test_a_damaged_shard_of_a_complete_dataset_is_rebuilt(damage, clean, tmp_path, caplog):
    out = tmp_path / "ds"
    _generate(out)
    damage(out / SHARDS[2])
    with caplog.at_level(logging.WARNING, logger="sandreg"):
        _generate(out)
    assert f"rebuilding {out / SHARDS[2]}" in caplog.text
    assert_same_as(out, clean)


def _killed_run(out: Path, spec: str) -> int | None:
    """generate_dataset in a forked child that SANDREG_TEST_KILL_AT kills."""

    def child() -> None:
        os.environ["SANDREG_TEST_KILL_AT"] = spec
        _generate(out)

    proc = multiprocessing.get_context("fork").Process(target=child)
    proc.start()
    proc.join(120)
    return proc.exitcode


needs_fork = pytest.mark.skipif(
    "fork" not in multiprocessing.get_all_start_methods(), reason="needs fork"
)


@needs_fork
@pytest.mark.parametrize("damage", [_truncate, _flip])
@pytest.mark.parametrize(
    "spec",
    [
        "shard-recorded@3",  # shards 0-3 written and recorded in the incomplete manifest
        "shard-written@3",  # shard 3 written but not yet recorded: checked by decoding it
    ],
)
def test_a_damaged_shard_of_a_killed_run_is_rebuilt(spec, damage, clean, tmp_path, caplog):
    out = tmp_path / "ds"
    assert _killed_run(out, spec) == -signal.SIGKILL
    doc = json.loads((out / "manifest.json").read_text())
    assert doc["status"] == "incomplete"
    recorded = sorted(doc["finished"])
    assert recorded == (
        ["0", "1", "2", "3"] if spec.startswith("shard-recorded") else ["0", "1", "2"]
    )
    damage(out / SHARDS[3])
    damage(out / SHARDS[1])
    with caplog.at_level(logging.WARNING, logger="sandreg"):
        _generate(out)
    assert f"rebuilding {out / SHARDS[3]}" in caplog.text
    assert f"rebuilding {out / SHARDS[1]}" in caplog.text
    assert_same_as(out, clean)


def test_a_failed_start_leaves_no_manifest(tmp_path, monkeypatch, clean) -> None:
    out = tmp_path / "ds"

    def boom(*args, **kwargs):
        raise RuntimeError("generator failed")

    monkeypatch.setattr(build, "make_sample", boom)
    with pytest.raises(RuntimeError, match="generator failed"):
        _generate(out, seed=99)
    assert list(out.iterdir()) == []
    monkeypatch.undo()
    _generate(out)  # other settings: the folder is free
    assert_same_as(out, clean)


@needs_fork
def test_a_run_killed_before_its_first_shard_does_not_block_the_folder(tmp_path, clean) -> None:
    out = tmp_path / "ds"

    def child() -> None:
        os.environ["SANDREG_TEST_KILL_AT"] = "started"
        _generate(out, seed=99)

    proc = multiprocessing.get_context("fork").Process(target=child)
    proc.start()
    proc.join(120)
    assert proc.exitcode == -signal.SIGKILL
    assert json.loads((out / "manifest.json").read_text())["seed"] == 99
    _generate(out)  # another seed takes the folder over: no shard was written
    assert_same_as(out, clean)


def test_a_different_dataset_with_shards_is_still_refused(tmp_path) -> None:
    from sandreg.data.store import DataError

    out = tmp_path / "ds"
    _generate(out, seed=1)
    with pytest.raises(DataError, match="holds a different dataset"):
        _generate(out, seed=2)


# ---- SIGTERM of a real `sandreg data generate --workers 2` -------------------------------


@pytest.mark.skipif(not Path("/proc").is_dir(), reason="needs /proc")
def test_sigterm_stops_the_workers_and_removes_temporary_files(tmp_path) -> None:
    out = tmp_path / "d"
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "sandreg",
            "data",
            "generate",
            "--out",
            str(out),
            "--n",
            "20000",
            "--shard-size",
            "200",
            "--workers",
            "2",
        ],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        deadline = time.time() + 60
        workers: list[int] = []
        while time.time() < deadline and len(workers) < 2:
            time.sleep(0.2)
            workers = children(proc.pid)
        assert len(workers) >= 2, "the workers did not start"
        time.sleep(1.5)  # mid-shard: their temporary files exist
        t0 = time.perf_counter()
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=10)
        assert time.perf_counter() - t0 < 2.0
    finally:
        proc.kill()
    assert proc.returncode == 143, err
    assert err.strip().splitlines()[-1] == "terminated"
    time.sleep(0.3)
    assert alive(workers) == []
    left = sorted(p.name for p in out.iterdir())
    assert [n for n in left if n.startswith(".")] == []  # no temporary file
    # a manifest stays only when a shard was finished (else nothing is worth resuming)
    assert (left == []) or ("manifest.json" in left and len(left) >= 2), left


def _generate_cli(out: Path, workers: int, kill_at: str) -> subprocess.CompletedProcess:
    env = {**os.environ, "SANDREG_TEST_KILL_AT": kill_at}
    args = ["--n", str(N), "--seed", "3", "--families", "blocks,gaps", "--size", "64"]
    return subprocess.run(
        [
            sys.executable,
            "-m",
            "sandreg",
            "data",
            "generate",
            "--out",
            str(out),
            *args,
            "--shard-size",
            str(SHARD),
            "--workers",
            str(workers),
        ],
        capture_output=True,
        text=True,
        timeout=120,
        env=env,
    )


@pytest.mark.parametrize(
    ("workers", "kill_at"),
    [
        (1, "shard-temp:TERM"),  # the command itself is writing a shard's temporary file
        (2, "shard-temp:PARENT-TERM"),  # a worker is: the parent stops it, then cleans up
    ],
)
def test_sigterm_while_a_shard_is_written_leaves_no_temporary_file(
    workers, kill_at, tmp_path
) -> None:
    out = tmp_path / "d"
    r = _generate_cli(out, workers, kill_at)
    assert r.returncode == 143, r.stderr[-2000:]
    assert r.stderr.strip().splitlines()[-1] == "terminated"
    assert [p.name for p in out.iterdir() if p.name.startswith(".")] == []
