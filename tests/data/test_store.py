from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from forkrun import needs_fork, sandreg_forked

from clirun import sandreg
from conftest import unprivileged
from sandreg.data.build import generate_dataset
from sandreg.data.generate import GeneratorConfig, make_sample
from sandreg.data.store import DataError, Dataset, map_key, split_codes, split_of_key
from sandreg.errors import OutputError

SMALL = GeneratorConfig(families=("blocks", "gaps", "maze"))
# the fast tests' samples: small maps, few goal candidates per map
SMALL64 = GeneratorConfig(families=("blocks", "gaps", "maze"), size=64, n_candidates=12)


@pytest.fixture(scope="module")
def ds12(tmp_path_factory) -> Path:
    """12 small samples (seed 1) in two shards of 6: tests copy it and damage the copy."""
    root = tmp_path_factory.mktemp("ds12") / "d"
    generate_dataset(root, 12, seed=1, config=SMALL64, shard_size=6, workers=1)
    return root


@pytest.mark.slow
def test_round_trip_and_byte_identical(tmp_path) -> None:
    a = generate_dataset(tmp_path / "a", 25, seed=4, config=SMALL, shard_size=10, workers=2)
    generate_dataset(tmp_path / "b", 25, seed=4, config=SMALL, shard_size=10, workers=1)
    assert len(a) == 25 and len(a.manifest["shards"]) == 3
    for f in ("shard-00000.npz", "shard-00001.npz", "shard-00002.npz"):
        assert (tmp_path / "a" / f).read_bytes() == (tmp_path / "b" / f).read_bytes()
    s, ref = a[13], make_sample(13, 4, SMALL)
    assert np.array_equal(s.occupied, ref.occupied) and np.array_equal(s.region, ref.region)
    assert s.length == ref.length and np.array_equal(s.path, ref.path)
    assert s.family == ref.family and s.case == 13
    a.verify()
    c = generate_dataset(tmp_path / "c", 25, seed=5, config=SMALL, shard_size=10, workers=1)
    assert (tmp_path / "c" / "shard-00000.npz").read_bytes() != (
        tmp_path / "a" / "shard-00000.npz"
    ).read_bytes()
    assert c.checksum != a.checksum


def test_round_trip_and_byte_identical_small(tmp_path) -> None:
    """The fast version of the above: 2 workers and 1 give the same bytes, a sample reads
    back as generated, another seed gives other shards."""
    # one worker first: the kernels the workers fork with are then compiled (or loaded)
    generate_dataset(tmp_path / "b", 5, seed=4, config=SMALL64, shard_size=2, workers=1)
    a = generate_dataset(tmp_path / "a", 5, seed=4, config=SMALL64, shard_size=2, workers=2)
    assert len(a) == 5 and len(a.manifest["shards"]) == 3
    for f in ("shard-00000.npz", "shard-00001.npz", "shard-00002.npz"):
        assert (tmp_path / "a" / f).read_bytes() == (tmp_path / "b" / f).read_bytes()
    s, ref = a[3], make_sample(3, 4, SMALL64)
    assert np.array_equal(s.occupied, ref.occupied) and np.array_equal(s.region, ref.region)
    assert s.length == ref.length and np.array_equal(s.path, ref.path)
    assert s.family == ref.family and s.case == 3
    a.verify()
    c = generate_dataset(tmp_path / "c", 5, seed=5, config=SMALL64, shard_size=2, workers=1)
    assert (tmp_path / "c" / "shard-00000.npz").read_bytes() != (
        tmp_path / "a" / "shard-00000.npz"
    ).read_bytes()
    assert c.checksum != a.checksum


def test_splits_are_6_2_2_by_map_identity() -> None:
    rng = np.random.default_rng(0)
    maps = np.packbits(rng.random((3000, 16, 16)) < 0.3, axis=-1)
    codes = split_codes(maps, (16, 16))
    counts = np.bincount(codes, minlength=3) / len(codes)
    assert np.allclose(counts, [0.6, 0.2, 0.2], atol=0.03), counts
    # a sample's split is a function of its map alone: not of its position, nor of the others
    again = split_codes(maps[::-1], (16, 16))[::-1]
    assert np.array_equal(codes, again)
    assert np.array_equal(split_codes(maps[1000:1010], (16, 16)), codes[1000:1010])
    # the same bits on another grid are another map
    assert map_key(maps[0], (16, 16)) != map_key(maps[0], (8, 32))
    assert split_of_key(map_key(maps[7], (16, 16))) == ("train", "val", "test")[codes[7]]


@pytest.mark.slow
def test_samples_on_one_map_share_a_split(tmp_path) -> None:
    ds = generate_dataset(tmp_path / "d", 30, seed=3, config=SMALL, shard_size=10, workers=1)
    _check_splits(ds, 30)


def test_samples_on_one_map_share_a_split_small(ds12) -> None:
    ds = Dataset.open(ds12)
    _check_splits(ds, 12)
    # the split is the map's: recomputed from each map alone, not from the manifest
    for i in range(len(ds)):
        occ = ds[i].occupied
        code = split_codes(np.packbits(occ, axis=-1)[None], occ.shape)[0]
        assert ds.split_codes()[i] == code


def _check_splits(ds: Dataset, n: int) -> None:
    tr, va, te = (ds.split(s) for s in ("train", "val", "test"))
    assert len(tr) + len(va) + len(te) == n
    assert not (set(tr) & set(va) or set(tr) & set(te) or set(va) & set(te))

    def key(i: int) -> int:
        occ = ds[i].occupied
        return map_key(np.packbits(occ, axis=-1), occ.shape)

    keys = {s: {key(int(i)) for i in ds.split(s)} for s in ("train", "val", "test")}
    assert not (keys["train"] & keys["test"] or keys["train"] & keys["val"])
    counts = ds.manifest["splits"]["counts"]
    assert counts == {"train": len(tr), "val": len(va), "test": len(te)}
    with pytest.raises(ValueError, match="unknown split"):
        ds.split("training")


def test_corrupted_shard_is_named(tmp_path, ds12) -> None:
    shutil.copytree(ds12, tmp_path / "d")
    ds = Dataset.open(tmp_path / "d")
    shard = tmp_path / "d" / "shard-00001.npz"
    data = bytearray(shard.read_bytes())
    data[len(data) // 2] ^= 0xFF
    shard.write_bytes(bytes(data))
    with pytest.raises(DataError, match=r"corrupted.*shard-00001\.npz"):
        Dataset.open(tmp_path / "d")[7]
    with pytest.raises(DataError, match=r"shard-00001\.npz"):
        ds.verify()
    shard.write_bytes(b"not a zip")
    with pytest.raises(DataError, match=r"shard-00001\.npz"):
        Dataset.open(tmp_path / "d")[8]


def test_bad_output_folders(tmp_path) -> None:
    (tmp_path / "file").write_text("x")
    with pytest.raises(OutputError, match="file"):
        generate_dataset(tmp_path / "file" / "sub", 2, config=SMALL, workers=1)
    (tmp_path / "other").mkdir()
    (tmp_path / "other" / "notes.txt").write_text("mine")
    with pytest.raises(DataError, match="not empty"):
        generate_dataset(tmp_path / "other", 2, config=SMALL, workers=1)
    generate_dataset(tmp_path / "ok", 3, seed=1, config=SMALL64, workers=1)
    with pytest.raises(DataError, match="different dataset"):
        generate_dataset(tmp_path / "ok", 3, seed=2, config=SMALL64, workers=1)


@pytest.mark.slow
def test_unwritable_output_folder_refused(tmp_path) -> None:
    """As a user who cannot write the folder (as root, CI included, run as ``nobody``: root
    ignores permission bits): the API raises OutputError, the CLI says so in one line."""
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o555)
    code = (
        "import sys\n"
        "from sandreg.data.build import generate_dataset\n"
        "from sandreg.data.generate import GeneratorConfig\n"
        "from sandreg.errors import OutputError\n"
        "try:\n"
        "    generate_dataset(sys.argv[1], 2, config=GeneratorConfig(), workers=1)\n"
        "except OutputError as exc:\n"
        "    print(exc)\n"
        "    sys.exit(0)\n"
        "sys.exit(1)\n"
    )
    r = subprocess.run(
        unprivileged([sys.executable, "-c", code, str(ro)]), capture_output=True, text=True
    )
    assert r.returncode == 0 and "not writable" in r.stdout, (r.stdout, r.stderr[-1000:])
    cli = [sys.executable, "-m", "sandreg", "data", "generate", "--out", str(ro), "--n", "2"]
    r = subprocess.run(unprivileged(cli), capture_output=True, text=True)
    lines = r.stderr.strip().splitlines()
    assert r.returncode == 2 and len(lines) == 1 and "not writable" in lines[0], r.stderr
    assert str(ro) in lines[0] and list(ro.iterdir()) == []


def test_unwritable_output_folder_refused_in_process(tmp_path, monkeypatch) -> None:
    """The fast version of the above: a folder that ``os.access`` says is not writable (as
    it says to a user without write permission) is refused by the API with OutputError and
    by the CLI in one line naming it, exit code 2, before anything is written."""
    ro = tmp_path / "ro"
    ro.mkdir()
    real_access = os.access

    def access(path, mode, *args, **kwargs):
        if Path(path) == ro and mode & os.W_OK:
            return False
        return real_access(path, mode, *args, **kwargs)

    monkeypatch.setattr(os, "access", access)
    with pytest.raises(OutputError, match="not writable"):
        generate_dataset(ro, 2, config=GeneratorConfig(), workers=1)
    r = sandreg("data", "generate", "--out", ro, "--n", "2")
    lines = r.stderr.strip().splitlines()
    assert r.returncode == 2 and len(lines) == 1 and "not writable" in lines[0], r.stderr
    assert str(ro) in lines[0] and list(ro.iterdir()) == []


def test_unwritable_output_folder_cli(tmp_path) -> None:
    (tmp_path / "f").write_text("x")
    r = sandreg("data", "generate", "--out", str(tmp_path / "f" / "ds"), "--n", "2")
    assert r.returncode == 2 and str(tmp_path / "f" / "ds") in r.stderr


@pytest.mark.slow
def test_killed_generation_resumes_to_identical_dataset(tmp_path) -> None:
    args = [
        "--n",
        "48",
        "--seed",
        "3",
        "--families",
        "blocks,gaps",
        "--shard-size",
        "4",
        "--workers",
        "1",
    ]
    cmd = [sys.executable, "-m", "sandreg", "data", "generate"]
    proc = subprocess.Popen(
        [*cmd, "--out", str(tmp_path / "killed"), *args],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    deadline = time.time() + 120
    while time.time() < deadline and len(list((tmp_path / "killed").glob("shard-*.npz"))) < 2:
        time.sleep(0.05)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    written = len(list((tmp_path / "killed").glob("shard-*.npz")))
    assert 2 <= written < 12, "the run should have been killed part-way"
    doc = json.loads((tmp_path / "killed" / "manifest.json").read_text())
    assert doc["status"] == "incomplete"
    with pytest.raises(DataError, match="incomplete"):
        Dataset.open(tmp_path / "killed")
    r = subprocess.run(
        [*cmd, "--out", str(tmp_path / "killed"), *args], capture_output=True, text=True
    )
    assert r.returncode == 0, r.stderr
    r = subprocess.run(
        [*cmd, "--out", str(tmp_path / "clean"), *args], capture_output=True, text=True
    )
    assert r.returncode == 0, r.stderr
    killed, clean = Dataset.open(tmp_path / "killed"), Dataset.open(tmp_path / "clean")
    assert killed.manifest["shards"] == clean.manifest["shards"]
    for f in sorted((tmp_path / "clean").glob("shard-*.npz")):
        assert (tmp_path / "killed" / f.name).read_bytes() == f.read_bytes()
    assert not list((tmp_path / "killed").glob(".*"))  # no temporary files left
    killed.verify()
    assert len(killed) == 48


@needs_fork
def test_killed_generation_resumes_to_identical_dataset_fast(tmp_path) -> None:
    """The fast version of the above: ``data generate`` killed (SIGKILL) right after it
    recorded its second shard, in a forked copy of this process; rerun in-process it
    finishes to the bytes of an uninterrupted run."""
    args = ["--n", "6", "--seed", "3", "--families", "blocks,gaps", "--size", "64"]
    args += ["--shard-size", "2", "--workers", "1"]
    r = sandreg_forked(
        "data",
        "generate",
        "--out",
        tmp_path / "killed",
        *args,
        env={"SANDREG_TEST_KILL_AT": "shard-recorded@1"},
    )
    assert r.returncode == -signal.SIGKILL, r.stderr[-2000:]
    written = sorted(p.name for p in (tmp_path / "killed").glob("shard-*.npz"))
    assert written == ["shard-00000.npz", "shard-00001.npz"]
    doc = json.loads((tmp_path / "killed" / "manifest.json").read_text())
    assert doc["status"] == "incomplete" and sorted(doc["finished"]) == ["0", "1"]
    with pytest.raises(DataError, match="incomplete"):
        Dataset.open(tmp_path / "killed")
    r = sandreg("data", "generate", "--out", tmp_path / "killed", *args)
    assert r.returncode == 0, r.stderr
    assert "6 samples in 3 shards" in r.stdout
    r = sandreg("data", "generate", "--out", tmp_path / "clean", *args)
    assert r.returncode == 0, r.stderr
    killed, clean = Dataset.open(tmp_path / "killed"), Dataset.open(tmp_path / "clean")
    assert killed.manifest["shards"] == clean.manifest["shards"]
    assert killed.manifest["build"]["samples_last_run"] == 2  # the two kept shards reused
    for f in sorted((tmp_path / "clean").glob("shard-*.npz")):
        assert (tmp_path / "killed" / f.name).read_bytes() == f.read_bytes()
    assert not list((tmp_path / "killed").glob(".*"))  # no temporary files left
    killed.verify()
    assert len(killed) == 6


@pytest.mark.slow
def test_ray_executor_on_a_local_cluster(tmp_path, monkeypatch) -> None:
    """Ray's ``local_mode`` is gone from current Ray; a one-node local cluster stands in."""
    pytest.importorskip("ray")
    monkeypatch.delenv("RAY_ADDRESS", raising=False)
    a = generate_dataset(
        tmp_path / "ray", 8, seed=2, config=SMALL, shard_size=4, executor="ray", workers=2
    )
    b = generate_dataset(tmp_path / "proc", 8, seed=2, config=SMALL, shard_size=4, workers=1)
    assert a.manifest["shards"] == b.manifest["shards"]


class _FakeRay:
    """Ray's API as the ray executor uses it: tasks run at once, results come back in
    reverse order, and ``init`` installs its own SIGTERM handler as Ray does."""

    def __init__(self) -> None:
        self.initialized = False
        self.calls: list[tuple[str, object]] = []

    def is_initialized(self) -> bool:
        return self.initialized

    def init(self, **kwargs) -> None:
        self.calls.append(("init", kwargs))
        self.initialized = True
        signal.signal(signal.SIGTERM, lambda *a: sys.exit(15))

    def shutdown(self) -> None:
        self.calls.append(("shutdown", None))
        self.initialized = False

    def remote(self, fn):
        calls = self.calls

        class _Remote:
            def remote(self, task):
                calls.append(("task", task[2]))
                return ("ref", fn(task))

        return _Remote()

    def wait(self, pending, num_returns=1):
        return [pending[-1]], pending[:-1]

    def get(self, ref):
        return ref[1]


def test_ray_executor_with_a_stand_in_ray(tmp_path, monkeypatch) -> None:
    """The ray executor's own logic, without a cluster: shards finishing out of order give
    the process executor's dataset; a local cluster gets ``num_cpus=workers`` and is shut
    down; the SIGTERM handler in place before ``ray.init`` is put back."""
    fake = _FakeRay()
    monkeypatch.setitem(sys.modules, "ray", fake)
    monkeypatch.delenv("RAY_ADDRESS", raising=False)
    before = signal.getsignal(signal.SIGTERM)
    a = generate_dataset(
        tmp_path / "ray", 4, seed=2, config=SMALL64, shard_size=2, executor="ray", workers=2
    )
    assert signal.getsignal(signal.SIGTERM) is before
    b = generate_dataset(tmp_path / "proc", 4, seed=2, config=SMALL64, shard_size=2, workers=1)
    assert a.manifest["shards"] == b.manifest["shards"]
    assert a.manifest["build"]["executor"] == "ray"
    assert fake.calls[0][0] == "init" and fake.calls[0][1]["num_cpus"] == 2
    assert [c for c in fake.calls if c[0] == "task"] == [("task", 0), ("task", 1)]
    assert fake.calls[-1] == ("shutdown", None)
    for f in ("shard-00000.npz", "shard-00001.npz"):
        assert (tmp_path / "ray" / f).read_bytes() == (tmp_path / "proc" / f).read_bytes()


def test_ray_executor_without_ray_says_how_to_install(tmp_path, monkeypatch) -> None:
    monkeypatch.setitem(sys.modules, "ray", None)  # import ray raises ImportError
    with pytest.raises(DataError, match=r"needs Ray: pip install 'sandreg\[cluster\]'"):
        generate_dataset(tmp_path / "d", 2, config=SMALL64, executor="ray", workers=1)
    assert list((tmp_path / "d").iterdir()) == []  # no manifest left to block the folder


@pytest.mark.parametrize(
    "edit, problem",
    [
        (lambda m: m.update(n="twelve"), "'n' must be a count"),
        (lambda m: m.update(shards="x"), "'shards' must be a list"),
        (lambda m: m.pop("shards"), "'shards' must be a list"),
        (lambda m: m["shards"][0].update(count=-1), "do not add up"),
        (lambda m: m["shards"][0].update(file="../../etc/passwd"), "not a file of the dataset"),
        (lambda m: m.update(n=m["n"] + 1), "'n' says"),
    ],
)
def test_a_hand_edited_manifest_is_refused_in_one_line(tmp_path, ds12, edit, problem) -> None:
    shutil.copytree(ds12, tmp_path / "ds")
    path = tmp_path / "ds" / "manifest.json"
    doc = json.loads(path.read_text())
    edit(doc)
    path.write_text(json.dumps(doc))
    with pytest.raises(DataError, match=problem):
        Dataset.open(tmp_path / "ds")
    r = sandreg("data", "stats", str(tmp_path / "ds"))
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1, r.stderr
    assert "manifest is corrupted" in r.stderr
