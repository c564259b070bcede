"""The ``rotoropt`` command line. Each command group lives in its own ``_cli_*`` module
and registers its subcommands here; only this face prints."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

from . import _cli_analysis, _cli_compare, _cli_export, _cli_fly, _cli_tune, _cli_vehicle
from ._errors import AllocationError, SimulationError, TrimError, VehicleError

_COMMAND_MODULES = (_cli_vehicle, _cli_analysis, _cli_fly, _cli_tune, _cli_export, _cli_compare)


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


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns the exit status (0 ok, 2 bad input, 1 failure)."""
    args = build_parser().parse_args(argv)
    try:
        return int(args.run(args) or 0)
    except (VehicleError, TrimError, AllocationError, ValueError) as error:
        print(f"rotoropt {args.command}: error: {error}", file=sys.stderr)
        return 2
    except SimulationError as error:
        print(f"rotoropt {args.command}: failed: {error}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
