"""The trim solver, :class:`Trimmer`: the state and rotor speeds of a steady flight condition.

A flight condition fixes the ground velocity (forward speed along a heading,
climb rate), the body yaw, the yaw rate of a coordinated turn and the wind. The
unknowns are roll, pitch and the rotor speeds; the equations are ``v_dot = 0``
and ``omega_dot = 0`` of :attr:`Model.dynamics_wind`. Position, Euler angles and
body velocity follow from the condition, so the position rate (and the yaw rate
of a turn) is prescribed, not zero.

Four rotors give six equations in six unknowns, solved by Newton's method
(``casadi.rootfinder``). More rotors leave the trim under-determined; the one
with the least electrical power is chosen: Newton on its optimality (KKT)
conditions when no limit is active, else IPOPT with the exact Hessian and the
voltage and speed bounds. The problems are built once per :class:`Trimmer` and
take the condition as a parameter, so repeated trims only solve.
"""

from __future__ import annotations

import math
import time

import casadi as ca
import numpy as np

from rotoropt.analysis._trim_point import FlightCondition, Trim
from rotoropt.errors import TrimError
from rotoropt.model._model import Model
from rotoropt.model._resolve import as_model
from rotoropt.model._simulate import evaluation_failure
from rotoropt.physics._frames import GIMBAL_MARGIN, rotation_body_from_inertial
from rotoropt.physics._rigid_body import N_BODY_STATES, RATES, VELOCITY
from rotoropt.vehicle._parts import Vehicle

__all__ = ["Trimmer"]

# Trim residuals are accelerations (m/s^2, rad/s^2); 1e-12 is ~1e-13 g, far below 1e-9.
_TOLERANCE = 1e-12
# How close to +-90 deg of pitch or roll a trim may be before it is refused (ZYX singularity).
_TILT_LIMIT = math.pi / 2 - GIMBAL_MARGIN
_CONTINUATION_STEPS = (0.25, 0.5, 0.75, 1.0)


class Trimmer:
    """Trim problems of one model, built once; :meth:`solve` takes any flight condition.

    Parameters
    ----------
    model : Model
    """

    def __init__(self, model: Model | Vehicle | str) -> None:
        model = as_model(model)
        self.model = model
        n = self.n = model.n_rotors
        sym = model.symbol
        z = sym.sym("z", 2 + n)  # phi, theta, rotor speeds
        c = sym.sym("c", 8)  # psi, ground velocity (3), psi_dot, wind (3)
        phi, theta, psi, omega, wind = z[0], z[1], c[0], z[2:], c[5:8]
        r_nb = rotation_body_from_inertial(phi, theta, psi)
        state = ca.vertcat(
            ca.DM.zeros(3, 1), r_nb @ c[1:4], phi, theta, psi, r_nb @ ca.vertcat(0, 0, c[4])
        )
        xdot = model.dynamics_wind(state, omega, wind)
        residual = ca.vertcat(xdot[VELOCITY], xdot[RATES])
        _, _, thrust, torque = model.wrench(state, omega, wind)
        volts = model.hold_voltage(omega, torque)
        current, power = model.electrical(ca.vertcat(state, omega), volts)
        self._z, self._c, self._residual, self._volts, self._power = z, c, residual, volts, power
        self._point = ca.Function(
            "trim_point",
            [z, c],
            [state, xdot, thrust, volts, current, power],
            ["z", "c"],
            ["x", "xdot", "thrust", "v", "current", "power"],
        )
        self._newton = None
        self._kkt = None
        self._nlp = None
        self._scaled = None
        self._guess = self._hover_guess()

    # ------------------------------------------------------------------ solvers
    def _hover_guess(self) -> np.ndarray:
        """Level attitude and the minimum ``sum Omega^2`` rotor speeds that carry the weight."""
        model = self.model
        squared = np.linalg.pinv(model.allocation) @ np.array([model.vehicle.weight, 0, 0, 0])
        return np.concatenate([[0.0, 0.0], np.sqrt(np.maximum(squared, 0.0))])

    def _newton_solver(self):
        if self._newton is None:
            f = ca.Function("trim_residual", [self._z, self._c], [self._residual])
            self._newton = ca.rootfinder(
                "trim_newton",
                "newton",
                f,
                {"abstol": _TOLERANCE, "max_iter": 50, "error_on_fail": False},
            )
        return self._newton

    def _scaled_problem(self):
        """Power (relative to hover), residual and voltages in scaled variables ``w``."""
        if self._scaled is None:
            # Rotor speeds and power scaled to order one, so that tolerances mean alike.
            self._omega_ref = np.maximum(self._guess[2:], 1.0)
            w = self.model.symbol.sym("w", 2 + self.n)
            c = self._c
            z_of_w = ca.vertcat(w[:2], ca.DM(self._omega_ref) * w[2:])
            res = ca.Function("r", [self._z, c], [self._residual, self._volts, self._power])
            residual, volts, power = res(z_of_w, c)
            hover_power = float(self._point(self._guess, np.zeros(8))[5])
            self._scaled = (w, c, power / max(hover_power, 1e-9), residual, volts)
        return self._scaled

    def _kkt_solver(self):
        """Newton on the optimality conditions of min power s.t. equilibrium (no bounds)."""
        if self._kkt is None:
            w, c, f, residual, _ = self._scaled_problem()
            lam = self.model.symbol.sym("lam", 6)
            grad = ca.gradient(f + ca.dot(lam, residual), w)
            kkt = ca.Function("trim_kkt", [ca.vertcat(w, lam), c], [ca.vertcat(grad, residual)])
            self._kkt = ca.rootfinder(
                "trim_kkt_newton",
                "newton",
                kkt,
                {"abstol": _TOLERANCE, "max_iter": 50, "error_on_fail": False},
            )
            self._multiplier_guess = ca.Function(
                "trim_kkt_guess", [w, c], [ca.gradient(f, w), ca.jacobian(residual, w)]
            )
        return self._kkt

    def _nlp_solver(self):
        if self._nlp is None:
            w, c, f, residual, volts = self._scaled_problem()
            options = {
                "ipopt.print_level": 0,
                "ipopt.sb": "yes",
                "print_time": False,
                "ipopt.tol": 1e-10,
                "ipopt.constr_viol_tol": 1e-11,
            }
            if self.model.symbol is ca.MX:
                options["ipopt.hessian_approximation"] = "limited-memory"
            problem = {"x": w, "p": c, "f": f, "g": ca.vertcat(residual, volts)}
            self._nlp = ca.nlpsol("trim_min_power", "ipopt", problem, options)
        return self._nlp

    # -------------------------------------------------------------------- solve
    def solve(self, condition: FlightCondition, *, omega_upper: np.ndarray | None = None) -> Trim:
        """Trim at ``condition``.

        Parameters
        ----------
        condition : FlightCondition
        omega_upper : (n,) array, rad/s, optional
            Upper bounds on the rotor speeds (e.g. 0 for a failed rotor); forces the
            minimum-power solver also for four rotors. The voltages always stay below
            ``v_max``.

        Raises
        ------
        TrimError
            When no steady trim within the motor limits exists; the message gives the numbers.
        """
        condition.check()
        start = time.perf_counter()
        c = condition.parameter_vector()
        try:
            if self.n == 4 and omega_upper is None:
                z, iterations = self._solve_newton(c, condition)
                solver = "newton"
            else:
                found = self._solve_kkt(c) if omega_upper is None else None
                if found is not None:
                    (z, iterations), solver = found, "newton-kkt"
                else:
                    z, iterations = self._solve_nlp(c, condition, omega_upper)
                    solver = "ipopt"
        except RuntimeError as error:
            # CasADi raises when a model evaluation fails (the blade-element inflow solve
            # has no root in the vortex-ring state); say so with the condition.
            raise TrimError(
                evaluation_failure(self.model, error, f"trim for {condition.describe()}")
            ) from error
        elapsed = time.perf_counter() - start
        return self._result(z, c, condition, iterations, elapsed, solver, omega_upper)

    def _solve_newton(self, c: np.ndarray, condition: FlightCondition):
        newton = self._newton_solver()
        z = np.asarray(newton(self._guess, c), dtype=float).ravel()
        iterations = int(newton.stats()["iter_count"])
        if not (newton.stats()["success"] and np.all(np.isfinite(z))):
            # Large tilts: walk the condition out from hover in a few steps.
            z = self._guess
            for fraction in _CONTINUATION_STEPS:
                z = np.asarray(newton(z, c * _continuation_mask(fraction)), dtype=float).ravel()
                iterations += int(newton.stats()["iter_count"])
                if not (newton.stats()["success"] and np.all(np.isfinite(z))):
                    raise TrimError(
                        f"{self.model.vehicle.name}: no trim found for {condition.describe()} "
                        f"(Newton failed at {fraction:.0%} of the condition)"
                    )
        return z, iterations

    def _solve_kkt(self, c):
        """The minimum-power trim when no limit is active, or None (then IPOPT decides)."""
        kkt = self._kkt_solver()
        w0 = np.concatenate([[0.0, 0.0], np.ones(self.n)])
        gradient, jacobian = (np.asarray(v, float) for v in self._multiplier_guess(w0, c))
        lam0 = -np.linalg.lstsq(jacobian.T, gradient.ravel(), rcond=None)[0]
        sol = np.asarray(kkt(np.concatenate([w0, lam0]), c), dtype=float).ravel()
        if not (kkt.stats()["success"] and np.all(np.isfinite(sol))):
            return None
        w = sol[: 2 + self.n]
        z = np.concatenate([w[:2], w[2:] * self._omega_ref])
        volts = np.asarray(self._point(z, c)[3], float).ravel()
        if (
            np.any(z[2:] <= 0)
            or np.any(volts > self.model.v_max)
            or np.any(volts < 0)
            or np.any(np.abs(z[:2]) > 1.5)
        ):
            return None
        return z, int(kkt.stats()["iter_count"])

    def _solve_nlp(self, c, condition, omega_upper, *, voltage_limit: bool = True):
        nlp = self._nlp_solver()
        n = self.n
        upper = np.full(n, np.inf) if omega_upper is None else np.asarray(omega_upper, float)
        if upper.shape != (n,) or np.any(upper < 0):
            raise TrimError(f"omega_upper = {upper.tolist()}: needs {n} non-negative speeds")
        v_max = self.model.v_max if voltage_limit else np.full(n, np.inf)
        v_min = np.zeros(n) if voltage_limit else np.full(n, -np.inf)
        lbx = np.concatenate([[-_TILT_LIMIT] * 2, np.zeros(n)])
        ubx = np.concatenate([[_TILT_LIMIT] * 2, upper / self._omega_ref])
        guess = np.concatenate([[0.0, 0.0], np.minimum(np.ones(n), ubx[2:])])
        sol = nlp(
            x0=guess,
            p=c,
            lbx=lbx,
            ubx=ubx,
            lbg=np.concatenate([np.zeros(6), v_min]),
            ubg=np.concatenate([np.zeros(6), v_max]),
        )
        stats = nlp.stats()
        w = np.asarray(sol["x"], dtype=float).ravel()
        z = np.concatenate([w[:2], w[2:] * self._omega_ref])
        if not stats["success"]:
            if voltage_limit:
                self._explain_infeasible(c, condition, omega_upper)
            raise TrimError(
                f"{self.model.vehicle.name}: no trim for {condition.describe()}: "
                f"IPOPT says {stats['return_status']}"
            )
        return z, int(stats["iter_count"])

    def _explain_infeasible(self, c, condition, omega_upper) -> None:
        """Re-solve without the voltage limit to say what the condition would need."""
        try:
            z, _ = self._solve_nlp(c, condition, omega_upper, voltage_limit=False)
        except TrimError:
            return
        self._check_motors(z, c, condition)

    def _check_motors(self, z, c, condition) -> None:
        """Every trim keeps ``0 <= v <= v_max``; :class:`TrimError` names the limit."""
        model = self.model
        _, _, thrust, volts, current, _ = (np.asarray(v, float).ravel() for v in self._point(z, c))
        # A negative voltage would drive current back into the supply to brake a rotor
        # the air spins up (windmilling in steep descent); the supply cannot do that.
        # 1e-9 of v_max absorbs the solvers' rounding at an active bound.
        under = int(np.argmin(volts))
        if volts[under] < -1e-9 * model.v_max[under]:
            raise TrimError(
                f"{model.vehicle.name} cannot trim for {condition.describe()}: rotor "
                f"{under + 1} needs v = {volts[under]:.4g} V ({current[under]:.3g} A, "
                f"{z[2 + under]:.1f} rad/s), below the lower limit v >= 0 V: the air drives "
                "the rotor (windmill state) and only a braking supply could hold it"
            )
        over = volts / model.v_max
        worst = int(np.argmax(over))
        if over[worst] <= 1 + 1e-9:
            return
        level = np.zeros(N_BODY_STATES)
        _, _, max_thrust, _ = model.wrench(level, model.omega_max, np.zeros(3))
        max_thrust = np.asarray(max_thrust, float).ravel()
        raise TrimError(
            f"{model.vehicle.name} cannot trim for {condition.describe()}: rotor {worst + 1} "
            f"needs {thrust[worst]:.3g} N ({z[2 + worst]:.1f} rad/s, {volts[worst]:.3g} V; "
            f"roll {math.degrees(z[0]):.1f} deg, pitch {math.degrees(z[1]):.1f} deg), "
            f"the motors give at most {max_thrust[worst]:.3g} N at v_max = "
            f"{model.v_max[worst]:.3g} V"
        )

    def _result(self, z, c, condition, iterations, elapsed, solver, omega_upper) -> Trim:
        model = self.model
        name = model.vehicle.name
        if np.any(np.abs(z[:2]) >= _TILT_LIMIT):
            raise TrimError(
                f"{name}: the trim for {condition.describe()} needs roll "
                f"{math.degrees(z[0]):.1f} deg, pitch {math.degrees(z[1]):.1f} deg, at the "
                "ZYX Euler singularity (gimbal lock)"
            )
        if np.any(z[2:] < 0):
            raise TrimError(
                f"{name}: the only trim for {condition.describe()} has negative rotor speeds "
                f"{np.round(z[2:], 1).tolist()} rad/s"
            )
        self._check_motors(z, c, condition)
        state, xdot, thrust, volts, current, power = (
            np.asarray(v, float).ravel() for v in self._point(z, c)
        )
        rate = np.zeros(N_BODY_STATES)
        rate[0:3] = c[1:4]
        rate[8] = c[4]
        limits = [f"v_{i + 1} = v_max" for i in range(self.n) if volts[i] >= model.v_max[i] - 1e-6]
        limits += [f"v_{i + 1} = 0" for i in range(self.n) if volts[i] <= 1e-6]
        upper = np.full(self.n, np.inf) if omega_upper is None else np.asarray(omega_upper)
        for i in range(self.n):
            if z[2 + i] <= 1e-6 * model.omega_max[i]:
                limits.append(f"Omega_{i + 1} = 0")
            elif z[2 + i] >= upper[i] * (1 - 1e-6):
                limits.append(f"Omega_{i + 1} = {upper[i]:.1f} rad/s (bound)")
        return Trim(
            state=state,
            rotor_speed=z[2:].copy(),
            voltage=volts,
            current=current,
            thrust=thrust,
            power=float(power[0]),
            residual=float(np.linalg.norm(xdot - rate)),
            active_limits=tuple(limits),
            condition=condition,
            state_rate=rate,
            iterations=iterations,
            wall_time=elapsed,
            solver=solver,
            names=(name, *model.state_names),
        )


def _continuation_mask(fraction: float) -> np.ndarray:
    """Scale the velocity, yaw rate and wind of a condition vector, keeping the yaw."""
    return np.array([1.0] + [fraction] * 7)
