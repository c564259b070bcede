"""CLI command ``compare``: the PID-versus-MPC comparison study.

The study is a program of the source tree (``studies/pid_vs_mpc.py``, its code in
``studies/comparison/``), not part of the installed package, so the command runs it from the
checkout that rotoropt is installed from (``pip install -e .``) and says so otherwise.
"""

from __future__ import annotations

import importlib
import sys
from pathlib import Path
from types import ModuleType


def _studies_folder() -> Path:
    import rotoropt

    return Path(rotoropt.__file__).resolve().parents[1] / "studies"


def _study() -> ModuleType | None:
    folder = _studies_folder()
    if not (folder / "comparison" / "__init__.py").is_file():
        return None
    if str(folder) not in sys.path:
        sys.path.insert(0, str(folder))
    return importlib.import_module("comparison.main")


def register(commands) -> None:
    study = _study()
    p = commands.add_parser(
        "compare",
        help="PID (default and tuned) against linear and nonlinear MPC; writes comparison.md",
    )
    if study is not None:
        study.add_arguments(p)
    p.set_defaults(run=_compare)


def _compare(args) -> int:
    study = _study()
    if study is None:
        print(
            f"rotoropt compare: the comparison study is not in {_studies_folder()}; it runs "
            "from a source checkout (git clone, then pip install -e .)",
            file=sys.stderr,
        )
        return 2
    return study.run_study(args)
