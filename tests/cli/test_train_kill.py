"""`sandreg train`: SIGKILL and SIGTERM inside a commit, then `--resume`, through real
processes (``-m slow``) and in this process (the signal sent to it, or a kill's stand-in);
`--resume` with a changed setting is refused naming the option."""

from __future__ import annotations

import csv
import os
import signal
from pathlib import Path

import pytest
from tiny_runs import TINY, copy_run, tiny_dataset, train

from clirun import sandreg_process
from sandreg.models.checkpoint import read_checkpoint


def sandreg(*args: str, kill_at: str | None = None):
    """``python -m sandreg ARGS`` in a process of its own, killed at ``kill_at``."""
    env = dict(os.environ)
    env.pop("SANDREG_TEST_KILL_AT", None)
    if kill_at:
        env["SANDREG_TEST_KILL_AT"] = kill_at
    return sandreg_process(*args, env=env, timeout=300)


@pytest.fixture(scope="module")
def data(tmp_path_factory) -> Path:
    """12 maps of 64 px (blocks), shared with the other in-process tests of train and
    evaluate (see ``tiny_runs``)."""
    return tiny_dataset(tmp_path_factory)


def _train(data: Path, out: Path, *extra: str, kill_at: str | None = None):
    return sandreg(
        "train",
        "--data",
        str(data),
        "--out",
        str(out),
        *extra,
        kill_at=kill_at,
    )


FIRST = ["--epochs", "3", "--batch-size", "8", "--max-val", "6", "--threads", "1", *TINY]


def _epochs(out: Path) -> list[int]:
    with open(out / "metrics.csv", newline="") as fh:
        return [int(r["epoch"]) for r in csv.DictReader(fh)]


def _hidden(out: Path) -> list[str]:
    return sorted(p.name for p in out.iterdir() if p.name.startswith(".") or p.suffix == ".json")


# --- real processes ------------------------------------------------------------------------
@pytest.mark.slow
def test_sigkill_after_last_pt_is_replaced_then_resume(data, tmp_path) -> None:
    """The measured bug: a kill just after last.pt is replaced lost best.pt and a row."""
    out = tmp_path / "run"
    r = _train(data, out, *FIRST, kill_at="rename-last.pt@1")
    assert r.returncode == -9, r.stderr[-2000:]
    r = _train(data, out, "--resume")  # the recorded settings: 3 epochs, the tiny model
    assert r.returncode == 0, r.stderr[-2000:]
    assert "completed the commit of epoch 1" in r.stderr
    assert _epochs(out) == [1, 2, 3]
    assert read_checkpoint(out / "last.pt")["epoch"] == 3
    assert (out / "best.pt").is_file() and _hidden(out) == []


@pytest.mark.slow
def test_sigterm_while_writing_removes_the_temporary_files(data, tmp_path) -> None:
    out = tmp_path / "run"
    r = _train(data, out, *FIRST, kill_at="write-last.pt@2:TERM")
    assert r.returncode == 143, r.stderr[-2000:]
    assert r.stderr.strip().splitlines()[-1] == "terminated"
    assert _hidden(out) == []  # the pending files of epoch 2 are gone
    assert read_checkpoint(out / "last.pt")["epoch"] == 1 and _epochs(out) == [1]


@pytest.mark.slow
def test_sigterm_inside_a_commit_waits_for_it(data, tmp_path) -> None:
    out = tmp_path / "run"
    r = _train(data, out, *FIRST, kill_at="journal@2:TERM")
    assert r.returncode == 143, r.stderr[-2000:]
    assert _hidden(out) == []  # the commit finished before the signal was taken
    assert read_checkpoint(out / "last.pt")["epoch"] == 2 and _epochs(out) == [1, 2]


# --- in this process -----------------------------------------------------------------------
def test_resume_refuses_a_changed_lr(data, tmp_path_factory, tmp_path) -> None:
    out = copy_run(tmp_path_factory, tmp_path / "run")  # trained: FIRST, 1 epoch
    before = (out / "last.pt").read_bytes()
    r = train("--data", data, "--out", out, "--resume", "--epochs", "2", "--lr", "0.1")
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "--lr 0.1" in lines[0] and "0.0003" in lines[0], r.stderr
    assert "Traceback" not in r.stderr
    assert (out / "last.pt").read_bytes() == before
    # the recorded value given explicitly is no change
    r = train("--data", data, "--out", out, "--resume", "--epochs", "2", "--lr", "3e-4")
    assert r.returncode == 0, r.stderr[-2000:]
    doc = read_checkpoint(out / "last.pt")
    assert doc["epoch"] == 2 and doc["train_config"]["lr"] == 3e-4
    assert _epochs(out) == [1, 2]


def test_resume_refuses_a_changed_model_setting(data, tmp_path_factory, tmp_path) -> None:
    out = copy_run(tmp_path_factory, tmp_path / "run")  # trained: FIRST, 1 epoch
    before = (out / "last.pt").read_bytes()
    r = train("--data", data, "--out", out, "--resume", "--epochs", "2", "--set", "head_hidden=32")
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "--set" in lines[0] and "head_hidden 32 (recorded: 16)" in lines[0]
    assert (out / "last.pt").read_bytes() == before


class _Killed(BaseException):
    """SIGKILL's stand-in: nothing of the command catches it (a ``finally`` still runs)."""


def test_kill_after_last_pt_is_replaced_then_resume_in_process(data, tmp_path, monkeypatch) -> None:
    """The SIGKILL test's case in this process: the run stopped just after last.pt is
    replaced (the journal still there), then ``--resume`` completes that commit."""
    import sandreg.train.commit as commit

    real = commit.kill_point

    def kill_point(step: str, item: int | None = None) -> None:
        if (step, item) == ("rename-last.pt", 1):
            raise _Killed
        real(step, item)

    monkeypatch.setattr(commit, "kill_point", kill_point)
    out = tmp_path / "run"
    with pytest.raises(_Killed):
        train("--data", data, "--out", out, *FIRST[:1], "2", *FIRST[2:])
    assert (out / "commit.json").is_file() and read_checkpoint(out / "last.pt")["epoch"] == 1
    monkeypatch.setattr(commit, "kill_point", real)
    r = train("--data", data, "--out", out, "--resume")  # the recorded settings: 2 epochs
    assert r.returncode == 0, r.stderr[-2000:]
    assert "completed the commit of epoch 1" in r.stderr
    assert _epochs(out) == [1, 2]
    assert read_checkpoint(out / "last.pt")["epoch"] == 2
    assert (out / "best.pt").is_file() and _hidden(out) == []


@pytest.fixture
def sigterm_to_main(monkeypatch):
    """A SIGTERM that a kill point sends this process goes to the Python handler then in
    place (``main``'s, or the one holding it back inside a commit), called at once as the
    interpreter calls it, rather than through the kernel: in a process where OpenVINO has
    compiled a network, a real one can crash it (its small alternate signal stack), and the
    real-process tests above send real ones.  ``main`` installs its handler only where
    SIGTERM has its default action."""
    if signal.getsignal(signal.SIGTERM) is not signal.SIG_DFL:
        pytest.skip("SIGTERM has a handler in this process: main would not install its own")
    real_kill, real_raise = os.kill, signal.raise_signal
    delivered: list[str] = []  # the handlers called, by name

    def deliver(signum: int) -> None:
        handler = signal.getsignal(signum)
        assert callable(handler), f"signal {signum} would stop the tests (no Python handler)"
        delivered.append(getattr(handler, "__name__", repr(handler)))
        handler(signum, None)

    def kill(pid: int, signum: int) -> None:
        if pid == os.getpid() and signum == signal.SIGTERM:
            deliver(signum)
        else:
            real_kill(pid, signum)

    def raise_signal(signum: int) -> None:
        deliver(signum) if signum == signal.SIGTERM else real_raise(signum)

    monkeypatch.setattr(os, "kill", kill)
    monkeypatch.setattr(signal, "raise_signal", raise_signal)
    yield delivered
    assert signal.getsignal(signal.SIGTERM) is signal.SIG_DFL  # main put it back


def test_sigterm_while_writing_in_process(
    sigterm_to_main, data, tmp_path_factory, tmp_path
) -> None:
    """The second epoch (of a resumed run here) stopped by SIGTERM while last.pt is being
    written: exit 143, ``terminated``, its pending files removed, epoch 1 kept."""
    out = copy_run(tmp_path_factory, tmp_path / "run")
    kill = {"SANDREG_TEST_KILL_AT": "write-last.pt@2:TERM"}
    r = train("--data", data, "--out", out, "--resume", "--epochs", "2", env=kill)
    assert r.returncode == 143, r.stderr[-2000:]
    assert r.stderr.strip().splitlines()[-1] == "terminated"
    assert _hidden(out) == []  # the pending files of epoch 2 are gone
    assert read_checkpoint(out / "last.pt")["epoch"] == 1 and _epochs(out) == [1]
    assert sigterm_to_main == ["_on_sigterm"]


def test_sigterm_inside_a_commit_waits_for_it_in_process(
    sigterm_to_main, data, tmp_path_factory, tmp_path
) -> None:
    out = copy_run(tmp_path_factory, tmp_path / "run")
    kill = {"SANDREG_TEST_KILL_AT": "journal@2:TERM"}
    r = train("--data", data, "--out", out, "--resume", "--epochs", "2", env=kill)
    assert r.returncode == 143, r.stderr[-2000:]
    assert r.stderr.strip().splitlines()[-1] == "terminated"
    assert _hidden(out) == []  # the commit finished before the signal was taken
    assert read_checkpoint(out / "last.pt")["epoch"] == 2 and _epochs(out) == [1, 2]
    # held back inside the commit, then taken by main's handler after it
    assert sigterm_to_main == ["hold", "_on_sigterm"]
