"""The docs site's structure: the API reference covers the public API and nothing else.

``mkdocs build --strict`` (CI, the ``docs`` extra) checks links, the nav and the docstrings;
these checks need only the package, so they run with the test suite.
"""

from __future__ import annotations

import importlib
import re
import types
from pathlib import Path

import rotoropt

ROOT = Path(__file__).resolve().parents[1]
REFERENCE = ROOT / "docs" / "reference"
DIRECTIVE = re.compile(r"^::: *([\w.]+)\s*$", re.MULTILINE)


def reference_targets() -> dict[str, str]:
    """``module -> page`` for every ``::: module`` directive of the reference pages."""
    targets = {}
    for page in sorted(REFERENCE.glob("*.md")):
        for name in DIRECTIVE.findall(page.read_text(encoding="utf-8")):
            assert name not in targets, f"{name} is documented twice ({targets.get(name)}, {page})"
            targets[name] = page.name
    return targets


def public_subpackages() -> set[str]:
    return {
        f"rotoropt.{name}"
        for name in rotoropt.__all__
        if isinstance(getattr(rotoropt, name), types.ModuleType)
    }


def test_reference_documents_every_public_subpackage_and_no_private_module():
    targets = reference_targets()
    private = [name for name in targets if any(p.startswith("_") for p in name.split("."))]
    assert not private, f"reference pages render private modules: {private}"
    assert set(targets) == {"rotoropt"} | public_subpackages(), (
        "one reference page per public subpackage (rotoropt.__all__), and no other"
    )


def test_every_reference_page_is_in_the_nav():
    nav = (ROOT / "mkdocs.yml").read_text(encoding="utf-8")
    missing = [p for p in reference_targets().values() if f"reference/{p}" not in nav]
    assert not missing, f"reference pages missing from the mkdocs.yml nav: {missing}"


def test_top_level_page_lists_every_core_name_where_it_is_defined():
    """docs/reference/rotoropt.md links each top-level name to the page of its subpackage."""
    text = (REFERENCE / "rotoropt.md").read_text(encoding="utf-8")
    rows = dict(re.findall(r"^\| \[`(\w+)`\]\[(rotoropt\.[\w.]+)\]", text, re.MULTILINE))
    core = {
        name
        for name in rotoropt.__all__
        if name != "__version__" and not isinstance(getattr(rotoropt, name), types.ModuleType)
    }
    assert set(rows) == core
    for name, target in rows.items():
        package = target.rsplit(".", 1)[0]
        assert target == f"{package}.{name}" and package in public_subpackages()
        assert getattr(importlib.import_module(package), name) is getattr(rotoropt, name)


def test_nav_lists_every_page_and_only_pages_that_exist():
    """mkdocs --strict refuses a page missing from the nav and a nav entry without a page;
    a page a study or a helper adds (docs/sweeps.md, ...) needs its nav entry."""
    docs = ROOT / "docs"
    nav = set(
        re.findall(
            r"^\s+- (?:[^:\n]+: )?([\w./-]+\.md)\s*$", (ROOT / "mkdocs.yml").read_text(), re.M
        )
    )
    pages = {
        p.relative_to(docs).as_posix()
        for p in docs.rglob("*.md")
        if not p.relative_to(docs).as_posix().startswith("_")
    }
    assert pages - nav == set(), "pages missing from the mkdocs.yml nav"
    assert nav - pages == set(), "nav entries without a page"
