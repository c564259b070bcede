"""Objects built once from an owner (a Model, a ClosedLoop) and kept with it."""

from __future__ import annotations

from collections.abc import Callable, Hashable
from typing import TypeVar

T = TypeVar("T")

__all__ = ["derived"]


def derived(owner: object, key: Hashable, build: Callable[[], T]) -> T:
    """``build()`` on first use of ``key``, kept in ``owner``'s ``_derived`` store.

    ``build`` must depend on nothing but the owner and ``key``, and the object must not
    change between uses, so that reusing it never changes a result.
    """
    store = owner.__dict__.setdefault("_derived", {})
    if key not in store:
        store[key] = build()
    return store[key]
