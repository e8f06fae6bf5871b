"""The ``sandreg`` command line: one sub-command per module in :mod:`sandreg.cli`."""

from __future__ import annotations

import argparse
import importlib
import logging
import os
import signal
import sys
import traceback
from collections.abc import Sequence
from typing import Any, NoReturn

from sandreg._version import __version__
from sandreg.errors import SandregError, Terminated

# sub-command name -> module providing ``add_arguments(parser)`` and ``run(args) -> int``
COMMANDS = {
    "plan": "sandreg.cli.plan",
    "data": "sandreg.cli.data",
    "train": "sandreg.cli.train",
    "evaluate": "sandreg.cli.evaluate",
    "bench": "sandreg.cli.bench",
    "export-onnx": "sandreg.cli.export_onnx",
    "scenarios": "sandreg.cli.scenarios",
    "ros": "sandreg.cli.ros",
}

EXIT_USAGE = 2
EXIT_BUG = 3
EXIT_TERMINATED = 128 + signal.SIGTERM


class _Parser(argparse.ArgumentParser):
    """Usage errors in one line (naming the option), exit code 2; ``--help`` for the rest."""

    def error(self, message: str) -> NoReturn:
        self.exit(EXIT_USAGE, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="sandreg", description="Multi-goal path planning on 2D occupancy maps (S&Reg)."
    )
    parser.add_argument("--version", action="version", version=f"sandreg {__version__}")
    parser.add_argument("-v", "--verbose", action="count", default=0, help="more logging")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for name, module_name in COMMANDS.items():
        module = importlib.import_module(module_name)
        p = sub.add_parser(name, help=module.HELP, description=module.HELP)
        module.add_arguments(p)
        p.set_defaults(_run=module.run)
    return parser


# options whose value may start with "-" (negative coordinates), which argparse would
# otherwise take for an option: "--goals -1,2" is passed on as "--goals=-1,2"
_VALUE_OPTIONS = ("--goals", "--start", "--end")


def _join_negative_values(argv: Sequence[str]) -> list[str]:
    out: list[str] = []
    it = iter(argv)
    for token in it:
        if token in _VALUE_OPTIONS:
            value = next(it, None)
            if (
                value is not None
                and value[:1] == "-"
                and (value[1:2].isdigit() or value[1:2] == ".")
            ):
                out.append(f"{token}={value}")
                continue
            out.append(token)
            if value is not None:
                out.append(value)
            continue
        out.append(token)
    return out


_sigterm_received: list[int] = []
"""Set by :func:`_on_sigterm`: a library that catches the ``KeyboardInterrupt`` it raises and
raises a plain one instead (Ray's blocking calls do) still ends the command with 143."""


def _on_sigterm(signum: int, frame: object) -> None:
    _sigterm_received.append(signum)
    raise Terminated()


def _install_sigterm_handler() -> Any:
    """SIGTERM (``kill``, a scheduler stopping a job) unwinds like Ctrl-C: ``finally`` blocks
    remove temporary files and stop workers.  Where SIGTERM is ignored (``nohup``) it stays
    ignored.  Returns the handler it replaced (None when it left it)."""
    try:
        old = signal.getsignal(signal.SIGTERM)
        if old == signal.SIG_DFL:
            signal.signal(signal.SIGTERM, _on_sigterm)
            return old
    except ValueError:  # pragma: no cover - not the main thread (main() called from a thread)
        pass
    return None


class _StderrHandler(logging.StreamHandler):
    """Log lines to whatever ``sys.stderr`` is when they are written (so that a caller that
    redirects it, as ``main`` called from Python may be, gets them too)."""

    def __init__(self, fmt: str) -> None:
        super().__init__()
        self.setFormatter(logging.Formatter(fmt))

    @property
    def stream(self) -> Any:
        return sys.stderr

    @stream.setter
    def stream(self, value: Any) -> None:
        pass


def main(argv: Sequence[str] | None = None) -> int:
    _sigterm_received.clear()
    old = _install_sigterm_handler()
    try:
        return _main(argv)
    finally:
        if old is not None:
            signal.signal(signal.SIGTERM, old)


def _main(argv: Sequence[str] | None) -> int:
    parser = build_parser()
    args = parser.parse_args(_join_negative_values(sys.argv[1:] if argv is None else argv))
    root = logging.getLogger()
    if not any(isinstance(h, _StderrHandler) for h in root.handlers):
        root.addHandler(_StderrHandler("%(levelname)s %(name)s: %(message)s"))
    root.setLevel(logging.WARNING - 10 * min(args.verbose, 2))
    # progress lines of long runs (the exact oracle on large maps): plain, on stderr
    progress = logging.getLogger("sandreg.progress")
    if not any(isinstance(h, _StderrHandler) for h in progress.handlers):
        progress.addHandler(_StderrHandler("%(message)s"))
    progress.setLevel(logging.INFO)
    progress.propagate = False
    name = f"sandreg {args.command}"
    try:
        return int(args._run(args))
    except SandregError as exc:
        print(f"{name}: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt as exc:
        if isinstance(exc, Terminated) or _sigterm_received:
            print("terminated", file=sys.stderr)
            return EXIT_TERMINATED
        print("interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:  # the reader went away (| head): stop quietly
        try:
            sys.stdout = open(os.devnull, "w")
        except OSError:
            pass
        return 0
    except OSError as exc:  # a full disk, a permission, a vanished file: the user's to fix
        where = f"{exc.filename}: " if exc.filename else ""
        print(f"{name}: error: {where}{exc.strerror or exc}", file=sys.stderr)
        return EXIT_USAGE
    except Exception as exc:  # a bug: say so in one line; -v shows the traceback
        print(
            f"{name}: internal error: {type(exc).__name__}: {exc} "
            "(please report it; run with -v for the traceback)",
            file=sys.stderr,
        )
        if args.verbose:
            traceback.print_exc()
        return EXIT_BUG


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
