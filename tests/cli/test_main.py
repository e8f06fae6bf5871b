"""The command line's error boundary: exit codes and one-line messages."""

from __future__ import annotations

import pytest

from sandreg.cli.main import EXIT_BUG, main
from sandreg.planners.base import PLANNERS


class Boom:
    name = "boom"

    def __init__(self, tour_method: str = "lkh") -> None:
        del tour_method

    def plan(self, occupancy, goals, *, rng):
        raise RuntimeError("a bug")


@pytest.fixture
def boom():
    PLANNERS.add("boom", Boom)
    yield
    PLANNERS._entries.pop("boom")


def test_a_bug_is_one_line_and_exit_3_the_traceback_only_with_v(boom, capsys) -> None:
    assert main(["plan", "--scenario", "simple", "--planner", "boom"]) == EXIT_BUG
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "internal error: RuntimeError: a bug" in err[0]
    assert "please report" in err[0]
    assert main(["-v", "plan", "--scenario", "simple", "--planner", "boom"]) == EXIT_BUG
    assert "Traceback" in capsys.readouterr().err


def test_an_os_error_is_exit_2_naming_the_file(tmp_path, capsys, monkeypatch) -> None:
    import sandreg.cli.plan as plan_cli

    def full_disk(*args, **kwargs):
        raise OSError(28, "No space left on device", str(tmp_path / "o.json"))

    monkeypatch.setattr(plan_cli, "write_outputs", full_disk)
    code = main(
        ["plan", "--scenario", "simple", "--planner", "oracle", "--json", str(tmp_path / "o.json")]
    )
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and "No space left on device" in err[0]
    assert "o.json" in err[0]


def test_sigterm_that_a_library_turned_into_a_plain_interrupt_still_exits_143(
    monkeypatch, capsys
) -> None:
    """Ray's blocking calls catch the KeyboardInterrupt our SIGTERM handler raises and raise
    a plain one: the command still ends as terminated (143), not as Ctrl-C (130)."""
    import argparse

    from sandreg.cli import main as cli

    def swallowing(args: argparse.Namespace) -> int:
        try:
            cli._on_sigterm(15, None)
        except KeyboardInterrupt:
            raise KeyboardInterrupt from None
        return 0

    def ctrl_c(args: argparse.Namespace) -> int:
        raise KeyboardInterrupt

    for run, code, word in ((swallowing, 143, "terminated"), (ctrl_c, 130, "interrupted")):
        parser = argparse.ArgumentParser()
        parser.set_defaults(_run=run, verbose=0, command="x")
        monkeypatch.setattr(cli, "build_parser", lambda parser=parser: parser)
        assert cli.main([]) == code
        assert word in capsys.readouterr().err
