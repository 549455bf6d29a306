"""The ``relnav`` program (docs/cli.md): the top-level parser, dispatch to
the command modules of :mod:`relnav.commands`, and the one place errors
are reported.

Bad input never shows a traceback: every :class:`~relnav.errors.RelnavError`
(and every ``ValueError`` the engine raises on a bad configuration or
array) is printed as one line ``relnav: <message>`` on stderr and the exit
status is 2; Ctrl-C exits with 130. Results go to stdout.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from typing import NoReturn

from relnav.errors import RelnavError

# The commands import their library modules when they run, not here:
# `relnav run` streams a log in bounded memory without loading pandas or
# matplotlib, and `relnav --help` loads nothing but the parsers.

__all__ = ["EXIT_BAD_INPUT", "EXIT_BROKEN_PIPE", "EXIT_INTERRUPTED", "main"]

EXIT_BAD_INPUT = 2
EXIT_INTERRUPTED = 130


class _Parser(argparse.ArgumentParser):
    """argparse, but a usage error is one line like every other error."""

    def error(self, message: str) -> NoReturn:
        command = self.prog.removeprefix("relnav").strip()
        where = f"{command}: " if command else ""
        self.exit(
            EXIT_BAD_INPUT,
            f"relnav: {where}{message} (see `{self.prog} --help`)\n",
        )


def _build_parser() -> _Parser:
    from relnav import __version__, commands

    parser = _Parser(
        prog="relnav",
        description="Target-relative localization of a drone from UWB ranging, "
        "IMU, optical flow and altimeters (Nguyen et al., ICRA 2018).",
        epilog=_docs_epilog(),
    )
    parser.add_argument("--version", action="version", version=f"relnav {__version__}")
    subparsers = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for module in commands.modules():
        module.register(subparsers).set_defaults(handler=module.run, outputs=module.OUTPUTS)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns the exit status (0 ok, 2 bad input,
    130 interrupted)."""
    try:
        args = _build_parser().parse_args(argv)
        from relnav.safeio import guard_command

        values = {k: v for k, v in vars(args).items() if k not in ("handler", "outputs")}
        guard_command(values, args.outputs)
        return args.handler(args)
    except (RelnavError, ValueError, OverflowError, MemoryError, RecursionError) as exc:
        return _report(_problem(exc))
    except BrokenPipeError:
        return _broken_pipe()
    except OSError as exc:
        where = f"{exc.filename}: " if exc.filename else ""
        return _report(f"{where}{exc.strerror or exc}")
    except KeyboardInterrupt:
        return _interrupted()
    except BaseException as exc:
        # A Rust panic reaches Python as pyo3's PanicException; one caused by
        # Ctrl-C (the interrupt arriving while the engine called back into
        # Python) is an interrupt, anything else a bug to report.
        if type(exc).__name__ == "PanicException":
            if "KeyboardInterrupt" in str(exc):
                return _interrupted()
            return _report(f"internal error in the engine: {_problem(exc)}")
        raise


MAX_MESSAGE = 400
"""Characters of an error message printed, at most (a hostile file can make
a parser echo megabytes back)."""


def _problem(exc: BaseException) -> str:
    if isinstance(exc, MemoryError):
        return "out of memory reading the input (is it a log?)"
    if isinstance(exc, RecursionError):
        return "input nested too deeply"
    return str(exc)


def _report(message: str) -> int:
    text = " ".join(message.split()) or "failed"
    text = "".join(ch if ch.isprintable() else repr(ch)[1:-1] for ch in text)
    if len(text) > MAX_MESSAGE:
        text = f"{text[:MAX_MESSAGE]} ... ({len(text)} characters)"
    print(f"relnav: {text}", file=sys.stderr)
    return EXIT_BAD_INPUT


def _interrupted() -> int:
    print("relnav: interrupted", file=sys.stderr)
    return EXIT_INTERRUPTED


def _broken_pipe() -> int:
    # The reader of stdout went away (`relnav ... | head`): stop quietly.
    # Python would report the failed flush of stdout at exit; point stdout at
    # /dev/null so it has nothing left to complain about.
    import os

    if sys.stdout is sys.__stdout__:
        try:
            devnull = os.open(os.devnull, os.O_WRONLY)
            os.dup2(devnull, sys.stdout.fileno())
        except (OSError, ValueError, AttributeError):
            pass
    return EXIT_BROKEN_PIPE


EXIT_BROKEN_PIPE = 141
"""Exit status when stdout is closed under us, as a shell reports SIGPIPE."""


def _docs_epilog() -> str:
    return "Every command has --help. Bad input: one line FILE:LINE: problem, exit status 2."
