from __future__ import annotations

import json

import pytest

from clirun import sandreg
from sandreg.data.store import Dataset


@pytest.mark.slow
def test_generate_show_stats(tmp_path) -> None:
    r = sandreg(
        "data",
        "generate",
        "--out",
        str(tmp_path / "ds"),
        "--n",
        "30",
        "--seed",
        "1",
        "--workers",
        "2",
        "--shard-size",
        "10",
    )
    assert r.returncode == 0, r.stderr
    assert "30 samples in 3 shards" in r.stdout and "samples/s" in r.stdout
    r = sandreg("data", "show", str(tmp_path / "ds"), "--n", "8", "--out", str(tmp_path / "g.png"))
    assert r.returncode == 0, r.stderr
    assert (tmp_path / "g.png").stat().st_size > 5000
    r = sandreg("data", "stats", str(tmp_path / "ds"))
    assert r.returncode == 0, r.stderr
    st = json.loads((tmp_path / "ds" / "stats.json").read_text())
    assert st["n"] == 30 and sum(st["splits"].values()) == 30
    assert sum(sum(v.values()) for v in st["families"].values()) == 30
    for f in ("length_hist.png", "detour_hist.png"):
        assert (tmp_path / "ds" / f).stat().st_size > 1000


def test_generate_show_stats_small(tmp_path) -> None:
    """The fast version of the above: small maps, fewer samples (``stats`` on a small
    dataset: test_stats_writes_all_three_files_or_none)."""
    r = sandreg(
        "data",
        "generate",
        "--out",
        str(tmp_path / "ds"),
        "--n",
        "6",
        "--seed",
        "1",
        "--size",
        "64",
        "--families",
        "blocks,maze,rooms_doors",
        "--workers",
        "2",
        "--shard-size",
        "2",
    )
    assert r.returncode == 0, r.stderr
    assert "6 samples in 3 shards" in r.stdout and "samples/s" in r.stdout
    r = sandreg("data", "show", str(tmp_path / "ds"), "--n", "4", "--out", str(tmp_path / "g.png"))
    assert r.returncode == 0, r.stderr
    assert "(4 samples)" in r.stdout
    assert (tmp_path / "g.png").stat().st_size > 5000
    ds = Dataset.open(tmp_path / "ds")
    assert len(ds) == 6 and {s.family for s in ds} <= {"blocks", "maze", "rooms_doors"}
    assert ds[0].occupied.shape == (64, 64) and ds.manifest["build"]["workers"] == 2


def test_errors_name_the_file(tmp_path) -> None:
    r = sandreg("data", "stats", str(tmp_path / "missing"))
    assert r.returncode == 2 and "missing" in r.stderr
    (tmp_path / "bad").mkdir()
    (tmp_path / "bad" / "manifest.json").write_text("{broken")
    r = sandreg("data", "show", str(tmp_path / "bad"), "--out", str(tmp_path / "x.png"))
    assert r.returncode == 2 and "manifest.json" in r.stderr
    assert not (tmp_path / "x.png").exists()
    r = sandreg("data", "import-cemp", str(tmp_path), "--out", str(tmp_path / "o"))
    assert r.returncode == 2 and "MAP [BINARY]" in r.stderr


def test_stats_writes_all_three_files_or_none(tmp_path, monkeypatch, capsys) -> None:
    """A failure while writing the last file (a full disk) leaves none of the three."""
    import errno

    from sandreg import _json
    from sandreg.cli.main import main
    from sandreg.data.build import generate_dataset
    from sandreg.data.generate import GeneratorConfig

    # what is written does not depend on the samples: a few small ones
    config = GeneratorConfig(size=64, families=("blocks", "maze"))
    generate_dataset(tmp_path / "ds", 4, seed=3, config=config, workers=1)
    out = tmp_path / "report"

    def full(*args, **kwargs):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(_json, "dump", full)
    assert main(["data", "stats", str(tmp_path / "ds"), "--out", str(out)]) == 2
    assert "No space left" in capsys.readouterr().err
    assert list(out.iterdir()) == []  # no PNG, no JSON, no temporary file
    monkeypatch.undo()
    assert main(["data", "stats", str(tmp_path / "ds"), "--out", str(out)]) == 0
    assert sorted(p.name for p in out.iterdir()) == [
        "detour_hist.png",
        "length_hist.png",
        "stats.json",
    ]
    # what they hold: the counts of the whole dataset, two histograms
    st = json.loads((out / "stats.json").read_text())
    assert st["n"] == 4 and sum(st["splits"].values()) == 4
    assert sum(sum(v.values()) for v in st["families"].values()) == 4
    for f in ("length_hist.png", "detour_hist.png"):
        assert (out / f).stat().st_size > 1000
    assert "samples  4" in capsys.readouterr().out
