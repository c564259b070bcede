"""Griffe extension: a package's public API is what its modules export at run time.

rotoropt's modules name their public objects in ``__all__`` (the top level computes it,
because it imports lazily) or re-export them as ``from ._x import y as y``. Griffe reads
the source without running it, so it cannot evaluate a computed ``__all__`` and, by
default, counts every imported name as private. This extension imports each public
module once and marks a member public exactly when the running module exports it: listed
in ``__all__``, or, without ``__all__``, a non-underscore name. Private modules
(``_model``, ``_util``, ...) are never public, so the reference pages, rendered with the
``public`` filter, show the API a user imports and nothing else.

The docstrings are numpydoc with Sphinx roles (``:class:`Model` ``); Markdown has no roles,
so the extension turns each role into a code span (``Model``), the way a reader sees it in
``help()``, and an RST simple table (rows between ``=====  =====`` borders) into a Markdown
table.
"""

from __future__ import annotations

import importlib
import re
import types
from typing import Any

import griffe


def _exported(module: types.ModuleType) -> set[str]:
    names = getattr(module, "__all__", None)
    if names is not None:
        return set(names)
    package = module.__name__.split(".")[0]
    return {
        name
        for name, value in vars(module).items()
        if not name.startswith("_")
        # imported helpers (numpy, typing, __future__ features) are not the module's API
        and (
            getattr(value, "__name__", "")
            if isinstance(value, types.ModuleType)
            else getattr(value, "__module__", package)
        ).split(".")[0]
        == package
    }


# :class:`~rotoropt.Model` -> `Model`; :func:`trim` -> `trim`; :attr:`Model.omega_max` stays whole.
_ROLE = re.compile(r":(?:py:)?(?:class|func|meth|attr|data|mod|exc|obj|const):`(~?)([^`]+)`")


def _role_to_code(match: re.Match) -> str:
    target = match.group(2)
    return f"`{target.rsplit('.', 1)[-1] if match.group(1) else target}`"


_BORDER = re.compile(r"^\s*=+(?: +=+)+\s*$")


def _rst_tables_to_markdown(text: str) -> str:
    lines, out, i = text.split("\n"), [], 0
    while i < len(lines):
        if not _BORDER.match(lines[i]):
            out.append(lines[i])
            i += 1
            continue
        starts = [m.start() for m in re.finditer(r"=+", lines[i])]
        end = next((j for j in range(i + 1, len(lines)) if _BORDER.match(lines[j])), len(lines))
        bounds = list(zip(starts, [*starts[1:], None], strict=True))
        rows = [
            [line[a:b].strip() for a, b in bounds] for line in lines[i + 1 : end] if line.strip()
        ]
        out += ["| " + " | ".join([""] * len(starts)) + " |", "|" + "---|" * len(starts)]
        out += ["| " + " | ".join(row) + " |" for row in rows]
        i = end + 1
    return "\n".join(out)


class PublicApi(griffe.Extension):
    """Mark module members public as the imported module exports them."""

    def on_instance(self, *, obj: griffe.Object, **kwargs: Any) -> None:
        if obj.docstring is not None:
            text = _ROLE.sub(_role_to_code, obj.docstring.value)
            obj.docstring.value = _rst_tables_to_markdown(text)

    def on_package(self, *, pkg: griffe.Module, **kwargs: Any) -> None:
        self._mark(pkg)

    def _mark(self, module: griffe.Module) -> None:
        if any(part.startswith("_") for part in module.path.split(".")):
            for member in module.members.values():
                member.public = False
            return
        try:
            exported = _exported(importlib.import_module(module.path))
        except ImportError:  # a module that cannot be imported exports nothing
            exported = set()
        for name, member in module.members.items():
            member.public = name in exported and not name.startswith("_")
        for member in module.modules.values():
            if not member.is_alias:
                self._mark(member)
