"""The NMPC's reference solver: its NLP solved to convergence by ipopt (``solver="ipopt"``)."""

from __future__ import annotations

import casadi as ca
import numpy as np

__all__ = ["IpoptReference"]


class IpoptReference:
    """The multiple-shooting NLP of :class:`~rotoropt.mpc.NonlinearMpc` with ipopt.

    ``w``, ``p``: the variable and parameter symbols; ``objective``; ``equality`` (the
    initial state and the defects) and ``soft_rows`` (per step the soft quantities over
    their limits minus and plus the slack, then the voltage rows); ``sizes`` the NMPC's
    ``(n_x, n_s, n_soft, n_eq, n_soft_rows)``.
    """

    def __init__(self, w, p, objective, equality, soft_rows, sizes) -> None:
        nlp = {"x": w, "p": p, "f": objective, "g": ca.vertcat(equality, soft_rows)}
        options = {"ipopt.print_level": 0, "print_time": False, "ipopt.tol": 1e-10}
        self._nlp = ca.nlpsol("nmpc_ipopt", "ipopt", nlp, options)
        self._sizes = sizes

    def solve(self, guess, params, health, config, lag):
        """``(w, success, iterations)`` from ``guess`` under the rotor ``health`` plan
        (its box and failed rotors), ``config`` (:class:`MpcConfig`) and the actuator
        ``lag`` (or ``None``); ``w`` is ``guess`` when ipopt fails."""
        n_x, n_s, _, n_eq, _ = self._sizes
        horizon = config.horizon
        low, high = np.full(guess.size, -np.inf), np.full(guess.size, np.inf)
        low[n_x : n_x + n_s] = np.tile(health.low, horizon)
        high[n_x : n_x + n_s] = np.tile(health.high, horizon)
        low[n_x + n_s :] = 0.0
        # Soft rows per step: c / limit - sigma <= 1 and c / limit + sigma >= -1; then the
        # voltage rows.
        n_c, inf = len(config.soft_limits()), np.inf
        soft_low = np.tile(np.concatenate([np.full(n_c, -inf), -np.ones(n_c)]), horizon)
        soft_high = np.tile(np.concatenate([np.ones(n_c), np.full(n_c, inf)]), horizon)
        if lag is not None:
            _, _, v_low, v_high = lag.voltage_rows()
            v_low = np.where(health.failed, -inf, v_low)
            v_high = np.where(health.failed, inf, v_high)
            soft_low = np.concatenate([soft_low, np.tile(v_low, horizon)])
            soft_high = np.concatenate([soft_high, np.tile(v_high, horizon)])
        g_low = np.concatenate([np.zeros(n_eq), soft_low])
        g_high = np.concatenate([np.zeros(n_eq), soft_high])
        result = self._nlp(x0=guess, p=params, lbx=low, ubx=high, lbg=g_low, ubg=g_high)
        stats = self._nlp.stats()
        ok = bool(stats["success"])
        w = np.asarray(result["x"], dtype=float).ravel()
        return (w if ok else guess), ok, int(stats.get("iter_count", 0))
