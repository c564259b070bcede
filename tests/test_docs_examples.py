"""Every ```python block of the docs and the README runs, page by page, as a reader would.

The blocks of one page run in order in one namespace (a page builds on its earlier blocks),
in a scratch folder, with matplotlib's Agg backend. A warning raised by rotoropt, or one
that points at the example's own code (a deprecated name the example calls), fails the
page: the docs must use the current API. Illustrative code that is not meant to run is
written in a block of another language (```text), never as ```python.
"""

from __future__ import annotations

import re
import warnings
from pathlib import Path

import pytest

import rotoropt

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = Path(rotoropt.__file__).resolve().parent
PAGES = sorted([ROOT / "README.md", *(ROOT / "docs").rglob("*.md")])
# A fenced block opens with ```python on its own line and closes with the next ``` line.
FENCE = re.compile(r"^```python[ \t]*\n(.*?)^```[ \t]*$", re.MULTILINE | re.DOTALL)


def python_blocks(page: Path) -> list[tuple[int, str]]:
    """``(line number, source)`` of every ```python block of ``page``, in order."""
    text = page.read_text(encoding="utf-8")
    return [(text.count("\n", 0, m.start()) + 1, m.group(1)) for m in FENCE.finditer(text)]


PAGES_WITH_CODE = [page for page in PAGES if python_blocks(page)]


def test_block_extraction_finds_every_fence(tmp_path):
    """The parser must not miss a block (a test that finds no block would pass vacuously)."""
    page = tmp_path / "page.md"
    page.write_text(
        "text\n```python\na = 1\n```\n\n```text\nnot = code\n```\n```python\nb = a + 1\n```\n"
    )
    assert python_blocks(page) == [(2, "a = 1\n"), (9, "b = a + 1\n")]
    # The README and the how-to pages must keep runnable examples.
    names = {page.relative_to(ROOT).as_posix() for page in PAGES_WITH_CODE}
    assert {"README.md", "docs/getting-started.md"} <= names


def _from_rotoropt_or_example(message: warnings.WarningMessage, example_files: set[str]) -> bool:
    category = type(message.message)
    return (
        category.__module__.split(".")[0] == "rotoropt"
        or Path(message.filename).resolve().is_relative_to(PACKAGE)
        or message.filename in example_files
    )


@pytest.mark.parametrize(
    "page", PAGES_WITH_CODE, ids=[p.relative_to(ROOT).as_posix() for p in PAGES_WITH_CODE]
)
def test_page_examples_run(page, tmp_path, monkeypatch):
    import matplotlib

    matplotlib.use("Agg")  # the figures go to files; no display on CI
    monkeypatch.setenv("MPLBACKEND", "Agg")
    monkeypatch.chdir(tmp_path)  # examples write flight.png, gains.toml, ... here
    namespace: dict = {"__name__": "__main__"}
    example_files: set[str] = set()
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        for line, source in python_blocks(page):
            filename = f"{page.relative_to(ROOT).as_posix()}:{line}"
            example_files.add(filename)
            exec(compile(source, filename, "exec"), namespace)  # noqa: S102
    import matplotlib.pyplot as plt

    plt.close("all")
    bad = [w for w in caught if _from_rotoropt_or_example(w, example_files)]
    assert not bad, "\n".join(
        f"{w.filename}:{w.lineno}: {w.category.__name__}: {w.message}" for w in bad
    )
