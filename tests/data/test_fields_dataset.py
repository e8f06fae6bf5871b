"""``sandreg data fields``: a dataset's copy with exact distance fields, resumable."""

from __future__ import annotations

import os
import subprocess
import sys

import numpy as np
import pytest
from forkrun import needs_fork, sandreg_forked

from clirun import sandreg
from sandreg.data.build import derive_fields, generate_dataset
from sandreg.data.generate import GeneratorConfig
from sandreg.data.store import Dataset
from sandreg.geometry.fields import geodesic_field


@pytest.fixture(scope="module")
def source(tmp_path_factory):
    root = tmp_path_factory.mktemp("src") / "d"
    config = GeneratorConfig(size=64, families=("rooms_doors", "maze", "blocks"), n_candidates=12)
    generate_dataset(root, 9, seed=4, config=config, shard_size=4, workers=1)
    return Dataset.open(root)


@pytest.fixture(scope="module")
def whole(source, tmp_path_factory) -> Dataset:
    """The fields of the whole source, shards of 4, one worker."""
    return derive_fields(
        source.root, tmp_path_factory.mktemp("whole") / "f", shard_size=4, workers=1
    )


def test_fields_are_the_exact_fields_of_each_samples_start(source, whole) -> None:
    ds = whole
    assert len(ds) == len(source)
    assert np.array_equal(ds.split_codes(), source.split_codes())  # splits follow the maps
    for k in (0, 4, 8):
        a, b = source[k], ds[k]
        assert np.array_equal(a.occupied, b.occupied) and np.array_equal(a.start, b.start)
        assert b.distance_field is not None and b.distance_field.shape == a.occupied.shape
        exact = geodesic_field(a.occupied, a.start)
        fin = np.isfinite(exact)
        assert np.array_equal(np.isfinite(b.distance_field), fin)
        # float16 storage: within 2^-11 relative
        np.testing.assert_allclose(b.distance_field[fin], exact[fin], rtol=2**-11, atol=1e-3)
        # read off at the goal (a pixel centre): the sample's own exact length
        gx, gy = (int(v) for v in a.goal)
        assert np.isfinite(b.distance_field[gy, gx])
        assert b.distance_field[gy, gx] == pytest.approx(a.length, rel=2**-10)
    assert source[0].distance_field is None


def test_the_first_n_samples_are_the_whole_runs_first_shards(source, whole, tmp_path) -> None:
    part = derive_fields(source.root, tmp_path / "part", n=8, shard_size=4, workers=1)
    assert len(part) == 8 and part.manifest["params"]["n"] == 8
    for name in ("shard-00000.npz", "shard-00001.npz"):
        assert (part.root / name).read_bytes() == (whole.root / name).read_bytes()
    assert np.array_equal(part.split_codes(), source.split_codes()[:8])
    assert len(derive_fields(source.root, tmp_path / "all", n=100, workers=1)) == len(source)
    with pytest.raises(ValueError, match="n must be"):
        derive_fields(source.root, tmp_path / "none", n=0)


@pytest.mark.slow
def test_a_killed_run_resumes_to_the_same_bytes(source, whole, tmp_path) -> None:
    env = {**os.environ, "SANDREG_TEST_KILL_AT": "shard-recorded@1"}
    cmd = [sys.executable, "-m", "sandreg", "data", "fields", "--data", str(source.root)]
    cmd += ["--out", str(tmp_path / "cut"), "--shard-size", "4", "--workers", "1"]
    r = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=300)
    assert r.returncode == -9, r.stderr[-2000:]
    assert (tmp_path / "cut" / "shard-00000.npz").exists()
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr[-2000:]
    for name in ("shard-00000.npz", "shard-00001.npz", "shard-00002.npz"):
        assert (tmp_path / "cut" / name).read_bytes() == (whole.root / name).read_bytes()


@needs_fork
def test_a_killed_run_resumes_to_the_same_bytes_fast(source, whole, tmp_path) -> None:
    """The fast version of the above: ``main`` killed in a forked copy of this process,
    resumed in-process."""
    args = ["data", "fields", "--data", str(source.root), "--out", str(tmp_path / "cut")]
    args += ["--shard-size", "4", "--workers", "1"]
    r = sandreg_forked(*args, env={"SANDREG_TEST_KILL_AT": "shard-recorded@1"})
    assert r.returncode == -9, r.stderr[-2000:]
    assert sorted(p.name for p in (tmp_path / "cut").glob("shard-*")) == [
        "shard-00000.npz",
        "shard-00001.npz",
    ]
    r = sandreg(*args)
    assert r.returncode == 0, r.stderr[-2000:]
    assert "9 samples in 3 shards" in r.stdout and "built    1 samples" in r.stdout
    for name in ("shard-00000.npz", "shard-00001.npz", "shard-00002.npz"):
        assert (tmp_path / "cut" / name).read_bytes() == (whole.root / name).read_bytes()


def test_bad_input_is_one_line_and_leaves_nothing(source, tmp_path) -> None:
    for args, word in [
        (["--data", str(tmp_path / "nowhere"), "--out", str(tmp_path / "o")], "nowhere"),
        (["--data", str(source.root), "--out", str(source.root)], "--out"),
        (["--data", str(source.root), "--out", str(tmp_path / "o"), "--n", "0"], "--n"),
    ]:
        r = sandreg("data", "fields", *args)
        assert r.returncode == 2 and word in r.stderr, r.stderr
        assert "Traceback" not in r.stderr and len(r.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "o").exists()
