"""The tuning objective as a CasADi Function that ipopt can call, evaluated numerically.

ipopt (through ``nlpsol``) asks for the cost, the constraints, the cost gradient and the
constraint Jacobian at the same point one after the other. Differentiating the unrolled
closed loop inside ``nlpsol`` would build (and, for speed, JIT-compile) new derivative
Functions every run. Instead :class:`SimulationFunction` wraps the two precompiled
Functions of :class:`rotoropt.tuning._objective.TuningObjective` (cost only, and cost with
its reverse-mode gradient) in a :class:`casadi.Callback` whose Jacobian is a second
Callback; both read a small cache keyed by the decision vector, so one simulation with its
reverse sweep serves the four requests of an iteration, and a line-search trial point
costs one forward simulation only.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from rotoropt.tuning._objective import TuningObjective

__all__ = ["SimulationFunction"]


class _Jacobian(ca.Callback):
    """``(theta, J, headroom) -> (dJ/dtheta (1, n), dheadroom/dtheta (1, n))`` from the cache."""

    def __init__(self, owner: SimulationFunction, name: str, opts: dict):
        ca.Callback.__init__(self)
        self._owner = owner
        self.construct(name, opts)

    def get_n_in(self):
        return 3

    def get_n_out(self):
        return 2

    def get_sparsity_in(self, i):
        return ca.Sparsity.dense(self._owner.n, 1) if i == 0 else ca.Sparsity.dense(1, 1)

    def get_sparsity_out(self, i):
        return ca.Sparsity.dense(1, self._owner.n)

    def eval(self, arg):
        d_cost, d_headroom = self._owner.derivatives(np.asarray(arg[0], float).ravel())
        return [ca.DM(d_cost).T, ca.DM(d_headroom).T]


class SimulationFunction(ca.Callback):
    """``theta (n,) -> (J, headroom)``: the scenario cost and soft-max headroom excess.

    Parameters
    ----------
    objective : TuningObjective
        The unrolled scenarios (its numeric :meth:`~TuningObjective.evaluate` and
        :meth:`~TuningObjective.gradient`).
    base, mapping : arrays
        ``gains = base + mapping @ theta`` (the decision variables are scaled gain groups).
    term_weights : (3,) array
        Weights of tracking, effort and smoothness in ``J``.
    """

    def __init__(self, objective: TuningObjective, base, mapping, term_weights):
        ca.Callback.__init__(self)
        self._objective = objective
        self._base = np.asarray(base, float)
        self._mapping = np.asarray(mapping, float)
        self._weights = np.asarray(term_weights, float)
        self.n = self._mapping.shape[1]
        self._values: dict[bytes, tuple[float, float, np.ndarray]] = {}
        self._derivatives: dict[bytes, tuple[np.ndarray, np.ndarray]] = {}
        self.simulations = 0
        """Forward simulations run (cost only)."""
        self.gradients = 0
        """Simulations with the reverse sweep run."""
        self._jacobian = None
        self.construct("tuning_simulation", {"enable_fd": False})

    def get_n_in(self):
        return 1

    def get_n_out(self):
        return 2

    def get_sparsity_in(self, i):
        return ca.Sparsity.dense(self.n, 1)

    def get_sparsity_out(self, i):
        return ca.Sparsity.dense(1, 1)

    @property
    def objective(self) -> TuningObjective:
        """The wrapped scenarios (numeric cost and gradient of the full gain vector)."""
        return self._objective

    def gains(self, theta) -> np.ndarray:
        return self._base + self._mapping @ np.asarray(theta, float).ravel()

    def _remember(self, store: dict, key: bytes, value) -> None:
        if len(store) > 16:
            store.pop(next(iter(store)))
        store[key] = value

    def values(self, theta: np.ndarray) -> tuple[float, float, np.ndarray]:
        """``(J, headroom, terms (3,))`` at ``theta`` (one forward simulation unless cached)."""
        key = np.asarray(theta, float).tobytes()
        if key not in self._values:
            self.simulations += 1
            self._remember(
                self._values, key, self._objective.evaluate(self.gains(theta), self._weights)
            )
        return self._values[key]

    def derivatives(self, theta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(dJ/dtheta, dheadroom/dtheta)`` (one simulation with its reverse sweep)."""
        key = np.asarray(theta, float).tobytes()
        if key not in self._derivatives:
            self.gradients += 1
            j, h, terms, dj, dh = self._objective.gradient(self.gains(theta), self._weights)
            self._remember(self._values, key, (j, h, terms))
            self._remember(self._derivatives, key, (dj @ self._mapping, dh @ self._mapping))
        return self._derivatives[key]

    def eval(self, arg):
        j, h, _ = self.values(np.asarray(arg[0], float).ravel())
        return [j, h]

    def has_jacobian(self):
        return True

    def get_jacobian(self, name, inames, onames, opts):
        self._jacobian = _Jacobian(self, name, opts)
        return self._jacobian
