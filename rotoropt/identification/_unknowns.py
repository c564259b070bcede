"""Which entries of the model's parameter vector ``p`` a fit frees, and how.

A fitted parameter ``theta_j`` drives a group of entries of ``p``
(:mod:`rotoropt.model._parameters`): ``p[i] = ratio_i theta_j`` for every ``i`` of the group,
with the ratios of the nominal values, so a shared ``k_thrust`` keeps the rotors'
nominal proportions and the reported value is that of the group's first entry. Every
other entry stays at its nominal (known) value.

Names (``fit=[...]``):

``k_thrust``, ``k_torque``, ``k_e``, ``resistance``, ``k_df``, ``rotor_inertia``
    One value shared by all rotors; ``NAME[i]`` frees rotor ``i`` (0-based) alone and
    ``NAME[:]`` every rotor separately. ``k_e`` moves the torque constant with it where
    the vehicle file gives none (``k_tau = k_e``, an ideal BLDC).
``inertia``
    ``I_xx, I_yy, I_zz``; ``inertia_products``: ``I_xy, I_xz, I_yz``; each also alone.
``mass``, ``drag`` (``drag_x, drag_y, drag_z``, each also alone), ``rotor_drag``.
"""

from __future__ import annotations

import difflib
import re
from dataclasses import dataclass

import numpy as np

from rotoropt.model._parameters import ParameterLayout

__all__ = ["FITTABLE", "Unknowns", "fittable_entries", "unknowns"]

_PER_ROTOR = ("k_thrust", "k_torque", "k_e", "resistance", "k_df", "rotor_inertia")
_GROUPS = {
    "inertia": ("I_xx", "I_yy", "I_zz"),
    "inertia_products": ("I_xy", "I_xz", "I_yz"),
    "drag": ("drag_x", "drag_y", "drag_z"),
}
_SINGLE = ("mass", "rotor_drag", *_GROUPS["inertia"], *_GROUPS["inertia_products"])
_SINGLE += _GROUPS["drag"]
FITTABLE = (*_PER_ROTOR, *_GROUPS, *_SINGLE)
"""Every name :func:`unknowns` accepts (per-rotor ones also as ``NAME[i]``, ``NAME[:]``)."""

# Typical magnitudes for parameters whose nominal value is zero (a frictionless motor, a
# vehicle without drag): they set the scaling of the unknown, not its value.
_ZERO_SCALE = {"k_df": 1e-7, "I_xy": 1e-5, "I_xz": 1e-5, "I_yz": 1e-5, "rotor_drag": 1e-5}
_ZERO_SCALE.update({name: 1e-3 for name in _GROUPS["drag"]})
_SIGNED = set(_GROUPS["inertia_products"])


@dataclass(frozen=True)
class Unknowns:
    """The fitted parameters and their map into the model's parameter vector."""

    names: tuple[str, ...]
    """One name per unknown, e.g. ``"k_thrust"`` (shared), ``"k_thrust[2]"``, ``"I_xx"``."""
    nominal: np.ndarray
    """(m,) starting values, SI units (the vehicle's values)."""
    scale: np.ndarray
    """(m,) typical magnitudes: the fit works on ``theta / scale``."""
    matrix: np.ndarray
    """(len(p), m): ``p = fixed + matrix @ theta``."""
    fixed: np.ndarray
    """(len(p),) the known entries of ``p``, zero where an unknown enters."""
    lower: np.ndarray
    """(m,) lower bounds (0 for physical magnitudes, -inf for products of inertia)."""
    upper: np.ndarray
    entries: tuple[tuple[str, ...], ...]
    """The names of the entries of ``p`` each unknown drives."""

    def __len__(self) -> int:
        return len(self.names)

    def parameter_vector(self, theta) -> np.ndarray:
        """The full ``p`` (len(p),) for unknowns ``theta`` (m,)."""
        return self.fixed + self.matrix @ np.asarray(theta, dtype=float)


def fittable_entries(layout: ParameterLayout) -> np.ndarray:
    """Indices into ``p`` of every entry some fit can free (the per-rotor constants with
    ``k_tau``, which follows ``k_e``; inertia, mass, drag): the inputs of the shared step
    Functions of :mod:`._shooting`, every other entry a constant in them."""
    per_rotor = (*_PER_ROTOR, "k_tau")
    return np.array(
        [i for i, name in enumerate(layout.names) if name.split("[")[0] in (*per_rotor, *_SINGLE)]
    )


def _expand(name: str, n: int, layout: ParameterLayout) -> list[tuple[str, tuple[str, ...]]]:
    """``[(unknown name, entries of p)]`` for one requested name."""
    if name in _GROUPS:
        return [(entry, (entry,)) for entry in _GROUPS[name]]
    if name in _SINGLE:
        return [(name, (name,))]
    if name in _PER_ROTOR:
        return [(name, tuple(f"{name}[{i}]" for i in range(n)))]
    match = re.fullmatch(r"(\w+)\[(:|\d+)\]", name)
    if match and match.group(1) in _PER_ROTOR:
        base, which = match.groups()
        if which == ":":
            return [(f"{base}[{i}]", (f"{base}[{i}]",)) for i in range(n)]
        if int(which) >= n:
            raise ValueError(f"fit = {name!r}: the vehicle has rotors 0..{n - 1} (counted from 0)")
        return [(name, (name,))]
    close = difflib.get_close_matches(name, FITTABLE, n=1)
    hint = f"; did you mean {close[0]!r}?" if close else ""
    raise ValueError(f"fit = {name!r}: not a fittable parameter{hint} choose from {FITTABLE}")


def unknowns(layout: ParameterLayout, fit, *, ideal_bldc: tuple[bool, ...]) -> Unknowns:
    """The :class:`Unknowns` for the requested names ``fit`` (see the module docstring).

    ``ideal_bldc[i]`` says that rotor ``i``'s vehicle file gives no ``k_tau`` (so it
    follows ``k_e``).
    """
    if isinstance(fit, str):
        fit = [part.strip() for part in fit.split(",") if part.strip()]
    fit = list(fit)
    if not fit:
        raise ValueError("fit = []: name at least one parameter to fit")
    n = layout.n_rotors
    pairs: list[tuple[str, tuple[str, ...]]] = []
    for name in fit:
        if not isinstance(name, str):
            raise ValueError(f"fit holds {name!r}: parameter names are strings")
        pairs += _expand(name, n, layout)
    taken: dict[str, str] = {}
    for unknown, entries in pairs:
        for entry in entries:
            if entry in taken:
                raise ValueError(
                    f"fit names {entry} twice (through {taken[entry]!r} and {unknown!r})"
                )
            taken[entry] = unknown
    values = layout.values
    matrix = np.zeros((len(values), len(pairs)))
    nominal, scale, lower, upper, entry_names = [], [], [], [], []
    for j, (unknown, entries) in enumerate(pairs):
        driven = list(entries)
        for entry in entries:  # an ideal BLDC's torque constant is its k_e
            if entry.startswith("k_e[") and ideal_bldc[int(entry[4:-1])]:
                driven.append("k_tau" + entry[3:])
        first = values[layout.index(entries[0])]
        for entry in driven:
            value = values[layout.index(entry)]
            matrix[layout.index(entry), j] = value / first if first != 0 else 1.0
        base = unknown.split("[")[0]
        nominal.append(first)
        scale.append(abs(first) if first != 0 else _ZERO_SCALE.get(base, 1.0))
        lower.append(-np.inf if base in _SIGNED else 0.0)
        upper.append(np.inf)
        entry_names.append(tuple(driven))
    fixed = values * (matrix.sum(axis=1) == 0)
    return Unknowns(
        names=tuple(u for u, _ in pairs),
        nominal=np.array(nominal),
        scale=np.array(scale),
        matrix=matrix,
        fixed=fixed,
        lower=np.array(lower),
        upper=np.array(upper),
        entries=tuple(entry_names),
    )
