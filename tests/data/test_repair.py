"""`data generate` on a damaged folder: a truncated, byte-flipped or undecodable shard is
rebuilt (byte-identical, with a warning); a failed start leaves no manifest that blocks the
folder; SIGTERM removes the temporary files and stops the workers."""

from __future__ import annotations

import json
import logging
import multiprocessing
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from forkrun import sandreg_forked

from procs import alive, children
from sandreg.data import build
from sandreg.data.build import _process_executor, generate_dataset
from sandreg.data.generate import GeneratorConfig
from sandreg.data.store import Dataset

CONFIG = GeneratorConfig(families=("blocks", "gaps"), size=64)
N, SHARD = 12, 2  # six shards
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
    "damage",
    [
        _truncate,
        _flip,
        pytest.param(lambda p: _flip(p, 0.02), marks=pytest.mark.slow),
        pytest.param(lambda p: _flip(p, 0.99), marks=pytest.mark.slow),
        pytest.param(_empty_npz, marks=pytest.mark.slow),
    ],
)
def test_a_damaged_shard_of_a_complete_dataset_is_rebuilt(damage, clean, tmp_path, caplog):
    out = tmp_path / "ds"
    shutil.copytree(clean, out)  # what _generate(out) writes: the same bytes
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
@pytest.mark.parametrize(
    ("spec", "damage"),
    [
        # shards 0-3 written and recorded in the incomplete manifest
        pytest.param("shard-recorded@3", _truncate, marks=pytest.mark.slow),
        pytest.param("shard-recorded@3", _flip, marks=pytest.mark.slow),
        # shard 3 written but not yet recorded: checked by decoding it (shard 1 by its
        # recorded checksum)
        pytest.param("shard-written@3", _truncate, marks=pytest.mark.slow),
        ("shard-written@3", _flip),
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


def test_a_different_dataset_with_shards_is_still_refused(tmp_path, clean) -> None:
    from sandreg.data.store import DataError

    out = tmp_path / "ds"
    shutil.copytree(clean, out)  # seed 3
    with pytest.raises(DataError, match="holds a different dataset"):
        _generate(out, seed=2)
    # an incomplete run of another dataset that wrote a shard is refused too
    doc = json.loads((out / "manifest.json").read_text())
    doc.update(status="incomplete", finished={"0": doc["shards"][0]["sha256"]})
    (out / "manifest.json").write_text(json.dumps(doc))
    with pytest.raises(DataError, match="holds a different dataset"):
        _generate(out, seed=2)
    assert sorted(p.name for p in out.iterdir()) == ["manifest.json", *SHARDS]


# ---- SIGTERM of a real `sandreg data generate --workers 2` -------------------------------


@pytest.mark.slow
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


SIGTERM_CASES = [
    (1, "shard-temp:TERM"),  # the command itself is writing a shard's temporary file
    (2, "shard-temp:PARENT-TERM"),  # a worker is: the parent stops it, then cleans up
]


@pytest.mark.slow
@pytest.mark.parametrize(("workers", "kill_at"), SIGTERM_CASES)
def test_sigterm_while_a_shard_is_written_leaves_no_temporary_file(
    workers, kill_at, tmp_path
) -> None:
    out = tmp_path / "d"
    r = _generate_cli(out, workers, kill_at)
    assert r.returncode == 143, r.stderr[-2000:]
    assert r.stderr.strip().splitlines()[-1] == "terminated"
    assert [p.name for p in out.iterdir() if p.name.startswith(".")] == []


@needs_fork
@pytest.mark.parametrize(("workers", "kill_at"), SIGTERM_CASES)
def test_sigterm_while_a_shard_is_written_leaves_no_temporary_file_fast(
    workers, kill_at, tmp_path
) -> None:
    """The fast version of the above: the command line's ``main`` in a forked copy of this
    process, SIGTERM while a shard's temporary file exists: exit 143, ``terminated``, no
    temporary file left (a worker's included: the parent removes it after stopping it)."""
    out = tmp_path / "d"
    args = ["--n", str(N), "--seed", "3", "--families", "blocks,gaps", "--size", "64"]
    r = sandreg_forked(
        "data",
        "generate",
        "--out",
        out,
        *args,
        "--shard-size",
        str(SHARD),
        "--workers",
        str(workers),
        env={"SANDREG_TEST_KILL_AT": kill_at},
    )
    assert r.returncode == 143, r.stderr[-2000:]
    assert r.stderr.strip().splitlines()[-1] == "terminated"
    assert [p.name for p in out.iterdir() if p.name.startswith(".")] == []
    # no shard was finished: nothing is left that would block the folder
    assert list(out.iterdir()) == []


def _pid_then_sleep(task: tuple[int, str]) -> int:
    """A worker's task: task 0 ends at once; the others note the worker's pid, then take
    long."""
    k, folder = task
    if k > 0:
        (Path(folder) / f"{os.getpid()}.{k}").touch()
        time.sleep(60)
    return k


@pytest.mark.skipif(not Path("/proc").is_dir(), reason="needs /proc")
@pytest.mark.parametrize("stop", [KeyboardInterrupt, GeneratorExit])
def test_the_process_executor_stops_its_busy_workers(stop, tmp_path) -> None:
    """Unit version of the SIGTERM (and Ctrl-C) tests: interrupted while its workers are
    busy (Ctrl-C and SIGTERM raise KeyboardInterrupt where it waits; a caller that stops
    early closes it), the process executor ends its workers at once and re-raises."""
    tasks = [(k, str(tmp_path)) for k in range(4)]
    results = _process_executor(_pid_then_sleep, tasks, 2)
    try:
        assert next(results) == 0
        deadline = time.time() + 30
        while len(list(tmp_path.iterdir())) < 2 and time.time() < deadline:
            time.sleep(0.02)
        pids = sorted({int(p.name.split(".")[0]) for p in tmp_path.iterdir()})
        assert len(pids) == 2, "both workers should be busy"
        assert len(alive(pids)) == 2
        t0 = time.perf_counter()
        if stop is KeyboardInterrupt:
            with pytest.raises(KeyboardInterrupt):
                results.throw(KeyboardInterrupt())
        else:
            results.close()
        assert time.perf_counter() - t0 < 2.0
        assert alive(pids) == []
    finally:
        results.close()  # a failed test leaves no sleeping worker either
