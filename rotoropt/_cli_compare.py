"""CLI command ``compare``: the PID-versus-MPC comparison study (``rotoropt.comparison``)."""

from __future__ import annotations


def register(commands) -> None:
    from .comparison.main import add_arguments

    p = commands.add_parser(
        "compare",
        help="PID (default and tuned) against linear and nonlinear MPC; writes comparison.md",
    )
    add_arguments(p)
    p.set_defaults(run=_compare)


def _compare(args) -> int:
    from .comparison.main import run_study

    return run_study(args)
