"""Griffe extension: a package's public API is what its modules export at run time.

rotoropt's modules name their public objects in ``__all__`` (the top level computes it,
because it imports lazily) or re-export them as ``from ._x import y as y``. Griffe reads
the source without running it, so it cannot evaluate a computed ``__all__`` and, by
default, counts every imported name as private. This extension imports each public
module once and marks a member public exactly when the running module exports it: listed
in ``__all__``, or, without ``__all__``, a non-underscore name. Private modules
(``_model``, ``_util``, ...) are never public, so the reference pages, rendered with the
``public`` filter, show the API a user imports and nothing else.
"""

from __future__ import annotations

import importlib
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


class PublicApi(griffe.Extension):
    """Mark module members public as the imported module exports them."""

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
