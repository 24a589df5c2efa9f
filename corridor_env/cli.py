"""What every command line of the project shares: ``--version``, one-line user errors and
argparse ``type=`` validators.

A user's mistake (a bad option value, an unknown scenario, a missing or corrupt file, an
output that exists) ends the command with ONE line on stderr, ``PROG: error: MESSAGE``,
and exit status 2, before any work starts: `ArgumentParser` does it for argparse's own
errors (no usage block), `run_cli` for the ``ValueError`` / ``OSError`` file errors a
command raises while checking its inputs, and the validators below move those checks
into parsing. The package's ``ValueError`` messages already name the value and the
file, so the line is the exception's text.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable
from pathlib import Path
from typing import NoReturn

__all__ = ["USER_ERRORS", "ArgumentParser", "add_version", "version_text", "run_cli",
           "positive_int", "non_negative_int", "non_negative_float", "scenario_spec",
           "localizer_name", "planner_name", "existing_file", "one_line"]

USER_ERRORS: tuple[type[BaseException], ...] = (
    ValueError, FileNotFoundError, FileExistsError, IsADirectoryError, NotADirectoryError,
    PermissionError,
)
"""Exceptions `run_cli` reports as a user's mistake (one line, exit status 2)."""


def version_text() -> str:
    """``corridor-env X.Y.Z``: the installed distribution's version, else the package's."""
    from importlib.metadata import PackageNotFoundError, version

    try:
        number = version("corridor-env")
    except PackageNotFoundError:  # run from a source tree that is not installed
        from corridor_env import __version__ as number
    return f"corridor-env {number}"


def one_line(err: BaseException) -> str:
    """The exception's message on one line (its type's name if it has none)."""
    text = " ".join(str(err).split())
    if isinstance(err, OSError) and err.filename is not None and err.strerror:
        text = f"{err.filename}: {err.strerror}"
    return text or type(err).__name__


class ArgumentParser(argparse.ArgumentParser):
    """`argparse.ArgumentParser` whose errors are one line, ``PROG: error: MESSAGE (see
    --help)``, with exit status 2; subcommand parsers made by ``add_subparsers`` inherit it."""

    def error(self, message: str) -> NoReturn:
        self.exit(2, f"{self.prog}: error: {' '.join(message.split())} (see --help)\n")


def add_version(parser: argparse.ArgumentParser) -> None:
    """Add ``--version`` (prints ``PROG (corridor-env X.Y.Z)`` and exits)."""
    parser.add_argument("--version", action="version",
                        version=f"%(prog)s ({version_text()})")


def run_cli(prog: str, main: Callable[[], int]) -> int:
    """Call ``main`` and return its exit status; a `USER_ERRORS` exception becomes one
    line on stderr and status 2, Ctrl-C status 130."""
    try:
        return int(main() or 0)
    except USER_ERRORS as err:
        print(f"{prog}: error: {one_line(err)}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130


# -- argparse type= validators (argparse reports their message as the error) ----------------


def positive_int(text: str) -> int:
    """An integer >= 1."""
    value = _int(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be >= 1, got {value}")
    return value


def non_negative_int(text: str) -> int:
    """An integer >= 0."""
    value = _int(text)
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be >= 0, got {value}")
    return value


def non_negative_float(text: str) -> float:
    """A finite number >= 0."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a number, got {text!r}") from None
    if not value >= 0.0 or value == float("inf"):
        raise argparse.ArgumentTypeError(f"must be a finite number >= 0, got {text!r}")
    return value


def _int(text: str) -> int:
    try:
        return int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be an integer, got {text!r}") from None


def scenario_spec(text: str) -> str:
    """A built-in scenario name or a scenario file that loads (checked by loading it)."""
    from corridor_env import scenarios

    try:
        scenarios.load(text)
    except ValueError as err:
        raise argparse.ArgumentTypeError(one_line(err)) from None
    return text


def localizer_name(text: str) -> str:
    """The name of an available localizer (``localizers.available()``)."""
    import localizers

    return _registered(text, "localizer", localizers.available())


def planner_name(text: str) -> str:
    """The name of an available planner (``planners.available()``)."""
    import planners

    return _registered(text, "planner", planners.available())


def _registered(text: str, kind: str, names: list[str]) -> str:
    if text not in names:
        raise argparse.ArgumentTypeError(f"unknown {kind} {text!r}; available: {', '.join(names)}")
    return text


def existing_file(text: str) -> Path:
    """The path of an existing, non-empty file."""
    path = Path(text)
    if not path.is_file():
        raise argparse.ArgumentTypeError(f"{text}: no such file")
    if path.stat().st_size == 0:
        raise argparse.ArgumentTypeError(f"{text}: the file is empty")
    return path
