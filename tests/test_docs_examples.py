"""Every ```python block of the docs and the README runs, page by page, as a reader would.

The blocks of one page run in order in one namespace (a page builds on its earlier blocks),
in a scratch folder, with matplotlib's Agg backend. A warning raised by rotoropt, or one
that points at the example's own code (a deprecated name the example calls), fails the
page: the docs must use the current API. Illustrative code that is not meant to run is
written in a block of another language (```text), never as ```python.
"""

from __future__ import annotations

import re
import textwrap
import traceback
import warnings
from pathlib import Path

import pytest

import rotoropt

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = Path(rotoropt.__file__).resolve().parent
PAGES = sorted([ROOT / "README.md", *(ROOT / "docs").rglob("*.md")])
# A fenced block opens with ```python (or ```py) on its own line, possibly indented inside a
# list item, and closes with the next ``` line at the same indentation.
FENCE = re.compile(r"^([ \t]*)```(?:python|py)[ \t]*\n(.*?)^\1```[ \t]*$", re.MULTILINE | re.DOTALL)


def python_blocks(page: Path) -> list[tuple[int, str]]:
    """``(line number, source)`` of every ```python block of ``page``, in order."""
    text = page.read_text(encoding="utf-8")
    return [
        (text.count("\n", 0, m.start()) + 1, textwrap.dedent(m.group(2)))
        for m in FENCE.finditer(text)
    ]


PAGES_WITH_CODE = [page for page in PAGES if python_blocks(page)]


def test_block_extraction_finds_every_fence(tmp_path):
    """The parser must not miss a block (a test that finds no block would pass vacuously)."""
    page = tmp_path / "page.md"
    page.write_text(
        "text\n```python\na = 1\n```\n\n```text\nnot = code\n```\n```python\nb = a + 1\n```\n"
        "- item\n\n  ```py\n  c = b\n  ```\n"
    )
    assert python_blocks(page) == [(2, "a = 1\n"), (9, "b = a + 1\n"), (14, "c = b\n")]
    # The README and the how-to pages must keep runnable examples.
    names = {page.relative_to(ROOT).as_posix() for page in PAGES_WITH_CODE}
    assert {"README.md", "docs/getting-started.md"} <= names


def _in_package(filename: str) -> bool:
    return Path(filename).resolve().is_relative_to(PACKAGE)


def run_blocks(blocks: list[tuple[int, str]], name: str) -> list[str]:
    """Run ``blocks`` in order in one namespace; the warnings that fail a page, as lines.

    A warning fails the page when rotoropt defines its category, when it points at the
    example's own code or at rotoropt's, or when rotoropt's code was running when it was
    raised (a warning with a careless ``stacklevel``, or one rotoropt provokes in a library
    it calls): a reader running the example would see all of these.
    """
    namespace: dict = {"__name__": "__main__"}
    example_files: set[str] = set()
    bad: list[str] = []

    def record(message, category, filename, lineno, file=None, line=None):
        stack = traceback.extract_stack()[:-1]
        if (
            category.__module__.split(".")[0] == "rotoropt"
            or filename in example_files
            or _in_package(filename)
            or any(_in_package(frame.filename) for frame in stack)
        ):
            bad.append(f"{filename}:{lineno}: {category.__name__}: {message}")

    with warnings.catch_warnings():
        warnings.simplefilter("always")
        warnings.showwarning = record
        for line, source in blocks:
            filename = f"{name}:{line}"
            example_files.add(filename)
            exec(compile(source, filename, "exec"), namespace)  # noqa: S102
    return bad


def test_warnings_that_fail_a_page(tmp_path):
    """A deprecated call in the example, or a warning raised inside rotoropt, fails the page;
    a warning another library raises for its own reasons does not."""
    deprecated = "import warnings\nwarnings.warn('old name', DeprecationWarning)\n"
    assert run_blocks([(1, deprecated)], "page.md") == ["page.md:1:2: DeprecationWarning: old name"]
    # a vehicle file with a 5-tonne quadrotor loads with rotoropt's ImplausibleVehicleWarning
    vehicle = tmp_path / "heavy.toml"
    vehicle.write_text(
        'name = "heavy"\nmass = 5000.0\ninertia = [0.011, 0.011, 0.021]\n'
        "[propeller]\nk_thrust = 1.1e-5\nk_torque = 1.6e-7\n"
        "[motor]\nk_e = 0.0118\nresistance = 0.12\nrotor_inertia = 2.0e-5\nv_max = 16.8\n"
        + "".join(
            f'[[rotors]]\narm = 0.23\nangle = {a}\nspin = "{s}"\n'
            for a, s in ((45, "ccw"), (135, "cw"), (225, "ccw"), (315, "cw"))
        )
    )
    inside = f"import rotoropt\nrotoropt.load_vehicle({str(vehicle)!r})\n"
    assert any("ImplausibleVehicleWarning" in w for w in run_blocks([(1, inside)], "page.md"))
    elsewhere = (
        "import warnings\n"
        "warnings.warn_explicit('theirs', UserWarning, 'site-packages/other.py', 1)\n"
    )
    assert run_blocks([(1, elsewhere)], "page.md") == []


@pytest.mark.parametrize(
    "page", PAGES_WITH_CODE, ids=[p.relative_to(ROOT).as_posix() for p in PAGES_WITH_CODE]
)
def test_page_examples_run(page, tmp_path, monkeypatch):
    import matplotlib

    matplotlib.use("Agg")  # the figures go to files; no display on CI
    monkeypatch.setenv("MPLBACKEND", "Agg")
    monkeypatch.chdir(tmp_path)  # examples write flight.png, gains.toml, ... here
    bad = run_blocks(python_blocks(page), page.relative_to(ROOT).as_posix())
    import matplotlib.pyplot as plt

    plt.close("all")
    assert not bad, "\n".join(bad)
