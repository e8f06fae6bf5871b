"""`train` killed (SIGKILL) at every step of an epoch's commit, then resumed.

After any kill, the folder is consistent once the next run has recovered it (metrics.csv has
one row per epoch of last.pt, best.pt is the best of those epochs and present once an epoch
was committed, no temporary file is left), and the resumed run ends with exactly the files of
an uninterrupted run.  The kills happen in forked children (no new interpreter, no torch
import), so each case takes about a second.  The default run kills the first epoch on
either side of the journal (lost, rolled forward) and damages a pending file; every step of
the commit, with its resume, is in the slow set.
"""

from __future__ import annotations

import csv
import multiprocessing
import os
import signal
from pathlib import Path

import pytest
import torch
from traindata import train_data

from sandreg.models.checkpoint import read_checkpoint
from sandreg.train.commit import JOURNAL, STEPS, recover
from sandreg.train.loop import TrainConfig, train

TINY = {
    "input_size": 64,
    "encoder_channels": (4, 8, 8, 8, 8),
    "head_channels": (4, 4, 4, 4),
    "head_hidden": 16,
}
EPOCHS = 3

pytestmark = pytest.mark.skipif(
    "fork" not in multiprocessing.get_all_start_methods(), reason="needs fork"
)


@pytest.fixture(scope="module")
def data(tmp_path_factory) -> str:
    """40 samples of 64 px maps (seed 11, blocks and gaps), shared with test_loop."""
    return train_data(tmp_path_factory, 64)


@pytest.fixture(scope="module", autouse=True)
def _warm_torch() -> None:
    """What training imports on first use (torch._dynamo, by the optimizer: seconds), done
    once here rather than again in every forked child."""
    torch.optim.Adam([torch.zeros(1, requires_grad=True)])


def _cfg(data: str, out: Path, epochs: int = EPOCHS) -> TrainConfig:
    return TrainConfig(
        data=[data],
        out=str(out),
        epochs=epochs,
        batch_size=8,
        lr=1e-3,
        max_val=8,
        precision="fp32",
        model_overrides=TINY,
        threads=1,
    )


@pytest.fixture(scope="module")
def reference(data, tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("ref") / "run"
    train(_cfg(data, out), progress=False)
    return out


def _rows(path: Path) -> list[dict[str, str]]:
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


def _improving_epochs(reference: Path) -> list[int]:
    best, out = float("inf"), []
    for r in _rows(reference / "metrics.csv"):
        if float(r["val_total"]) < best:
            best = float(r["val_total"])
            out.append(int(r["epoch"]))
    return out


def _kill_epoch(step: str, reference: Path) -> int:
    """Epoch 2 (one epoch committed before), or for best.pt's steps the first later epoch
    whose validation improved (best.pt is written then)."""
    if "best" not in step:
        return 2
    later = [e for e in _improving_epochs(reference) if e >= 2]
    return later[0] if later else 1


def _run_killed(cfg: TrainConfig, spec: str, resume: bool = False) -> int | None:
    ctx = multiprocessing.get_context("fork")

    def child() -> None:
        os.environ["SANDREG_TEST_KILL_AT"] = spec
        train(cfg, resume=resume, progress=False)

    proc = ctx.Process(target=child)
    proc.start()
    proc.join(120)
    return proc.exitcode


def assert_consistent(out: Path) -> int:
    """The invariants of a run folder; returns the epoch of last.pt (0: none)."""
    leftovers = sorted(p.name for p in out.iterdir() if p.name.startswith(".") or p.name == JOURNAL)
    assert leftovers == [], leftovers
    if not (out / "last.pt").exists():
        assert not (out / "best.pt").exists()
        assert not (out / "metrics.csv").exists() or _rows(out / "metrics.csv") == []
        return 0
    last = read_checkpoint(out / "last.pt")
    epoch = int(last["epoch"])
    rows = _rows(out / "metrics.csv")
    assert [int(r["epoch"]) for r in rows] == list(range(1, epoch + 1))
    assert float(rows[-1]["val_total"]) == last["metrics"]["val_total"]
    best = read_checkpoint(out / "best.pt")  # present as soon as an epoch was committed
    assert best["epoch"] == last["best_epoch"] <= epoch
    assert best["best_val"] == min(float(r["val_total"]) for r in rows[: best["epoch"]])
    return epoch


def _assert_same_run(a: Path, b: Path) -> None:
    for name in ("last.pt", "best.pt"):
        da, db = read_checkpoint(a / name), read_checkpoint(b / name)
        assert da["epoch"] == db["epoch"], name
        for k in da["state_dict"]:
            assert torch.equal(da["state_dict"][k], db["state_dict"][k]), (name, k)
    ra, rb = _rows(a / "metrics.csv"), _rows(b / "metrics.csv")
    drop = ("seconds",)
    assert [{k: v for k, v in r.items() if k not in drop} for r in ra] == [
        {k: v for k, v in r.items() if k not in drop} for r in rb
    ]


# which epoch the folder holds after a kill at each step of epoch e: before the journal
# the epoch is lost (e - 1), from the journal on it is rolled forward (e)
COMMITTED_FROM = STEPS.index("journal")


@pytest.mark.slow
@pytest.mark.parametrize("step", STEPS)
def test_kill_at_each_commit_step_then_resume(step, data, reference, tmp_path) -> None:
    out = tmp_path / "run"
    epoch = _kill_epoch(step, reference)
    code = _run_killed(_cfg(data, out), f"{step}@{epoch}")
    assert code == -signal.SIGKILL, f"the run was not killed at {step}@{epoch} (exit {code})"
    recover(out)  # what the next run does first
    expected = epoch if STEPS.index(step) >= COMMITTED_FROM else epoch - 1
    assert assert_consistent(out) == expected
    train(_cfg(data, out), resume=expected > 0, progress=False)
    assert assert_consistent(out) == EPOCHS
    _assert_same_run(out, reference)


@pytest.mark.parametrize(
    "step",
    [
        "write-last.pt",  # before the journal: the epoch is lost
        "journal",  # from the journal on: rolled forward
        pytest.param("rename-best.pt", marks=pytest.mark.slow),
        pytest.param("done", marks=pytest.mark.slow),
    ],
)
def test_kill_in_the_first_epoch(step, data, tmp_path) -> None:
    """best.pt exists exactly when epoch 1 was committed."""
    out = tmp_path / "run"
    assert _run_killed(_cfg(data, out), f"{step}@1") == -signal.SIGKILL
    recover(out)
    committed = STEPS.index(step) >= COMMITTED_FROM
    assert assert_consistent(out) == (1 if committed else 0)
    assert (out / "best.pt").is_file() == committed


@pytest.mark.slow
def test_kill_in_a_resumed_run(data, reference, tmp_path) -> None:
    """A resumed run killed inside its own commit recovers as well."""
    out = tmp_path / "run"
    train(_cfg(data, out, epochs=1), progress=False)
    assert _run_killed(_cfg(data, out), "rename-metrics.csv@2", resume=True) == -signal.SIGKILL
    train(_cfg(data, out), resume=True, progress=False)  # recovers epoch 2, trains epoch 3
    assert assert_consistent(out) == EPOCHS
    _assert_same_run(out, reference)


def test_recover_refuses_a_damaged_pending_file(data, tmp_path) -> None:
    from sandreg.train.commit import CommitError, pending_path

    out = tmp_path / "run"
    assert _run_killed(_cfg(data, out), "journal@1") == -signal.SIGKILL
    pending = pending_path(out, "last.pt")
    raw = bytearray(pending.read_bytes())
    raw[len(raw) // 2] ^= 0xFF
    pending.write_bytes(bytes(raw))
    with pytest.raises(CommitError, match="checksum mismatch"):
        recover(out)
