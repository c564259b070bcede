"""The tuner's ``|S_ii(j w)| <= Ms_max`` constraints as an MX Function of the decision vector.

:func:`rotoropt.pid._margins_input.input_sensitivity_function` builds ``|S_ii|`` of the four
actuator channels on the frequency grid as one SX expression: one scalar graph per
frequency, 117k instructions on the default 200-point grid. ipopt's constraint Jacobian
(16 forward directions through that graph) then took 1.5 - 3 s to build on every
:func:`rotoropt.tune_pid` call, longer than all its evaluations.

Here the same numbers come from the same expressions, arranged by frequency instead of by
scalar: the loop at the plant input ``L(j w)`` of :func:`rotoropt.pid._margins_input._loop_pairs`
evaluated on MX row vectors (one node per operation for the whole grid), and the inverse
``S = (I + L)^-1`` through its real 8 x 8 embedding, as in ``input_sensitivity_function``,
written once for one frequency (an SX Function, with the entries of ``L`` that the hover
linearisation leaves structurally zero kept zero, so a decoupled vehicle still costs four
divisions) and mapped over the grid. Its Jacobian is built in milliseconds.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from rotoropt.pid._margins_input import _NAMES, _ORDER, _loop_pairs, input_loop_function
from rotoropt.pid._margins_loops import frequency_grid

__all__ = ["input_sensitivity_mx"]

_CHANNELS = 4


def _structure(channels, system, n_gains: int, omega: np.ndarray) -> np.ndarray:
    """(16,) bool: the entries of ``L`` (row-major) that are not structurally zero."""
    loop = input_loop_function(channels, system, n_gains, omega[:1])
    re, im = loop(ca.SX.sym("gains", n_gains))
    return np.array([not (re[0, k].is_zero() and im[0, k].is_zero()) for k in range(_CHANNELS**2)])


def _one_frequency(structure: np.ndarray) -> ca.Function:
    """``(Re L, Im L) (16,) -> |S_ii| (4,)`` at one frequency, ``L`` row-major."""
    re, im = ca.SX.sym("L_re", _CHANNELS**2), ca.SX.sym("L_im", _CHANNELS**2)
    zero = ca.SX(0)
    lr = ca.reshape(ca.vertcat(*[re[k] if structure[k] else zero for k in range(16)]), 4, 4).T
    li = ca.reshape(ca.vertcat(*[im[k] if structure[k] else zero for k in range(16)]), 4, 4).T
    # The complex inverse through its real embedding [[R, -I], [I, R]].
    embedded = ca.blockcat([[ca.DM.eye(4) + lr, -li], [li, ca.DM.eye(4) + lr]])
    inverse = ca.solve(embedded, ca.DM.eye(8))
    values = [ca.sqrt(inverse[i, i] ** 2 + inverse[i + 4, i] ** 2) for i in range(_CHANNELS)]
    return ca.Function("input_sensitivity_at", [re, im], [ca.vertcat(*values)])


def input_sensitivity_mx(
    channels, system, gains: ca.MX, n_gains: int, points: int
) -> tuple[ca.MX, tuple[str, ...]]:
    """``(|S_ii(j w)| (4 points,), labels)``: an MX expression of ``gains`` (n_gains,),
    channel-major and labelled as :func:`rotoropt.pid._margins_input.input_sensitivity_function`
    orders and labels them."""
    omega = frequency_grid(min(c.loops[0].sample_time for c in channels), points=points)
    rows_re, rows_im = _loop_pairs(channels, system, gains, omega)
    re = ca.horzcat(*rows_re)  # (points, 16): row i of L occupies columns 4i..4i+3
    im = ca.horzcat(*rows_im)
    at = _one_frequency(_structure(channels, system, n_gains, omega)).map(omega.size)
    labels = tuple(f"|S_in| {_NAMES[a]} @ {w:.3g} rad/s" for a in _ORDER for w in omega)
    return ca.vec(at(re.T, im.T).T), labels  # (points, 4) -> channel-major
