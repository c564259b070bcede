"""The ``rotoropt`` command line. Each command group lives in its own ``_cli_*`` module
and registers its subcommands here; only this face prints.

Importing this module and building the parser imports no numerics (CasADi, scipy,
python-control, matplotlib): each command imports what it needs when it runs, so
``rotoropt --help`` and argument errors answer at once.
"""

from __future__ import annotations

import argparse
import logging
import sys
import warnings
from collections.abc import Iterator, Sequence
from contextlib import contextmanager

from rotoropt.cli import _analysis, _compare, _export, _fly, _identify, _tune, _vehicle
from rotoropt.errors import CompileError, SimulationError, TrajectoryError

_COMMAND_MODULES = (_vehicle, _analysis, _fly, _tune, _export, _compare, _identify)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="rotoropt",
        description="Model, analyse and control multicopters. VEHICLE is a preset name "
        "(see `rotoropt vehicles`) or the path of a vehicle TOML file.",
    )
    commands = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for module in _COMMAND_MODULES:
        module.register(commands)
    return parser


def _one_line(error: BaseException) -> str:
    text = str(error) or type(error).__name__
    if isinstance(error, OSError) and error.filename and error.strerror:
        text = f"{error.filename}: {error.strerror}"
    return text


@contextmanager
def _compiles_reported(command: str) -> Iterator[None]:
    """Show each C compile on stderr while the command runs (its first run can spend tens
    of seconds in gcc); stdout stays the command's own output, e.g. one JSON object."""
    logger = logging.getLogger("rotoropt.codegen")
    handler = logging.StreamHandler(sys.stderr)
    handler.setFormatter(logging.Formatter(f"rotoropt {command}: %(message)s"))
    level = logger.level
    logger.addHandler(handler)
    logger.setLevel(logging.INFO)
    try:
        yield
    finally:
        logger.removeHandler(handler)
        logger.setLevel(level)


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns the exit status.

    0 ok; 1 a run or solver that failed (or a tuning that found no feasible gains);
    2 bad input: a bad value, a file that cannot be read or written; 130 interrupted.
    Usage errors and ``--help`` are argparse's: a message and ``SystemExit`` (2 or 0).
    No traceback reaches the user for any of these.
    """
    args = build_parser().parse_args(argv)

    def one_line_warning(message, category, filename, lineno, file=None, line=None):
        print(f"rotoropt {args.command}: warning: {message}", file=sys.stderr)

    try:
        with warnings.catch_warnings(), _compiles_reported(args.command):
            warnings.showwarning = one_line_warning  # no file:line and source echo
            return int(args.run(args) or 0)
    except KeyboardInterrupt:
        print(f"rotoropt {args.command}: interrupted", file=sys.stderr)
        return 130
    except (ValueError, OSError) as error:  # every rotoropt input error is a ValueError
        print(f"rotoropt {args.command}: error: {_one_line(error)}", file=sys.stderr)
        return 2
    except (SimulationError, CompileError, TrajectoryError) as error:
        print(f"rotoropt {args.command}: failed: {error}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
