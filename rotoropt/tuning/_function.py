"""The tuning objective as a CasADi Function that ipopt can call, evaluated numerically.

ipopt (through ``nlpsol``) asks for the cost, the constraints, the cost gradient and the
constraint Jacobian at the same point one after the other. Differentiating the unrolled
closed loop inside ``nlpsol`` would build (and, for speed, JIT-compile) new derivative
Functions every run. Instead :class:`SimulationFunction` wraps the two precompiled
Functions of :class:`rotoropt.tuning._objective.TuningObjective` (cost only, and cost with
its reverse-mode gradient) in a :class:`casadi.Callback` whose Jacobian is a second
Callback; both read a small cache keyed by the decision vector, and ipopt's cost request
runs the simulation with its reverse sweep, so one call serves the cost and the gradient
requests at a point.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from rotoropt.tuning._objective import TuningObjective

__all__ = ["SimulationFunction"]


class _Jacobian(ca.Callback):
    """``(theta, J) -> dJ/dtheta (1, n)`` from the owner's cache."""

    def __init__(self, owner: SimulationFunction, name: str, opts: dict):
        ca.Callback.__init__(self)
        self._owner = owner
        self.construct(name, opts)

    def get_n_in(self):
        return 2

    def get_n_out(self):
        return 1

    def get_sparsity_in(self, i):
        return ca.Sparsity.dense(self._owner.n, 1) if i == 0 else ca.Sparsity.dense(1, 1)

    def get_sparsity_out(self, i):
        return ca.Sparsity.dense(1, self._owner.n)

    def eval(self, arg):
        return [ca.DM(self._owner.derivatives(np.asarray(arg[0], float).ravel())).T]


class SimulationFunction(ca.Callback):
    """``theta (n,) -> J``: the scenario cost of the decision vector.

    Parameters
    ----------
    objective : TuningObjective
        The unrolled scenarios (its numeric :meth:`~TuningObjective.evaluate` and
        :meth:`~TuningObjective.gradient`).
    base, mapping : arrays
        ``gains = base + mapping @ u(theta)``, ``u_j = exp(theta_j)`` where ``log[j]`` (a
        log-gain) and ``theta_j`` otherwise (the decision variables are scaled gain groups).
    term_weights : (4,) array
        Weights of tracking, effort, smoothness and saturation in ``J``.
    log : (n,) bool array, optional
        Which variables are log-gains (none by default).
    """

    def __init__(self, objective: TuningObjective, base, mapping, term_weights, log=None):
        ca.Callback.__init__(self)
        self._objective = objective
        self._base = np.asarray(base, float)
        self._mapping = np.asarray(mapping, float)
        self._weights = np.asarray(term_weights, float)
        self.n = self._mapping.shape[1]
        self._log = np.zeros(self.n, bool) if log is None else np.asarray(log, bool)
        self._values: dict[bytes, tuple[float, float, np.ndarray]] = {}
        self._derivatives: dict[bytes, np.ndarray] = {}
        self.simulations = 0
        """Forward simulations run (cost only)."""
        self.gradients = 0
        """Simulations with the reverse sweep run."""
        self._jacobian = None
        self.construct("tuning_simulation", {"enable_fd": False})

    def get_n_in(self):
        return 1

    def get_n_out(self):
        return 1

    def get_sparsity_in(self, i):
        return ca.Sparsity.dense(self.n, 1)

    def get_sparsity_out(self, i):
        return ca.Sparsity.dense(1, 1)

    @property
    def objective(self) -> TuningObjective:
        """The wrapped scenarios (numeric cost and gradient of the full gain vector)."""
        return self._objective

    def unscaled(self, theta) -> np.ndarray:
        """``u(theta)``: the gain groups over their scales."""
        theta = np.asarray(theta, float).ravel()
        return np.where(self._log, np.exp(np.where(self._log, theta, 0.0)), theta)

    def gains(self, theta) -> np.ndarray:
        return self._base + self._mapping @ self.unscaled(theta)

    def _remember(self, store: dict, key: bytes, value) -> None:
        if len(store) > 16:
            store.pop(next(iter(store)))
        store[key] = value

    def values(self, theta: np.ndarray) -> tuple[float, float, np.ndarray]:
        """``(J, headroom, terms (4,))`` at ``theta`` (one forward simulation unless cached)."""
        key = np.asarray(theta, float).tobytes()
        if key not in self._values:
            self.simulations += 1
            self._remember(
                self._values, key, self._objective.evaluate(self.gains(theta), self._weights)
            )
        return self._values[key]

    def derivatives(self, theta: np.ndarray) -> np.ndarray:
        """``dJ/dtheta`` (one simulation with its reverse sweep)."""
        key = np.asarray(theta, float).tobytes()
        if key not in self._derivatives:
            self.gradients += 1
            j, h, terms, dj = self._objective.gradient(self.gains(theta), self._weights)
            self._remember(self._values, key, (j, h, terms))
            # Chain rule through u(theta): du/dtheta = u for a log-gain, 1 otherwise.
            u = self.unscaled(theta)
            self._remember(
                self._derivatives, key, (dj @ self._mapping) * np.where(self._log, u, 1.0)
            )
        return self._derivatives[key]

    def eval(self, arg):
        # The cost alone: ipopt asks for it at every line-search trial and for the gradient
        # only where it accepts one (on the Crazyflie's defaults 47 distinct costs, 34
        # gradients), and the reverse sweep costs about five forward simulations (165
        # against 30 ms), so the gradient is simulated only where ipopt asks for it.
        return [self.values(np.asarray(arg[0], float).ravel())[0]]

    def has_jacobian(self):
        return True

    def get_jacobian(self, name, inames, onames, opts):
        self._jacobian = _Jacobian(self, name, opts)
        return self._jacobian
