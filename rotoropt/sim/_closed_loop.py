"""Plant and controller assembled into one CasADi Function per control period.

``ClosedLoop.period`` advances one outer period: one outer update (position and
velocity loops), ``inner_per_outer`` inner updates (attitude, rate, allocation), each
followed by ``steps_per_inner`` physics steps (speed loop + explicit RK of the model), with
every controller output held in between (zero-order hold). ``period.mapaccum(N)``
runs N periods in one call. Gains, plant parameters ``p`` and the controller's own
model parameters ``p_ctrl`` are inputs, so one Function (and one compiled library)
serves every gain vector, dispersion, mismatch and fault.

``ClosedLoop.plant_period`` is the same without the PID: a rotor-speed command is
held for ``steps`` physics steps, for controllers written in Python.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Callable, Hashable
from dataclasses import dataclass
from functools import cached_property
from typing import TypeVar

import casadi as ca

from rotoropt._util.memo import derived
from rotoropt.model._integrators import ButcherTableau, as_tableau, explicit_rk_step
from rotoropt.model._model import Model
from rotoropt.physics._rigid_body import N_BODY_STATES, ROTOR_SPEEDS
from rotoropt.pid._feedforward import drag_feedforward
from rotoropt.pid._gains import GAIN_NAMES, PidGains
from rotoropt.pid._law import (
    INTERNAL_NAMES,
    InnerOutput,
    OuterOutput,
    controller_state_size,
    inner_update,
    outer_update,
    speed_loop_voltage,
)

__all__ = ["ClosedLoop", "LOG_COLUMNS", "TOTAL_NAMES", "whole_multiple"]

TOTAL_NAMES = ("energy", "saturated_time")
"""Accumulated along a run: electrical energy (J) and time with the allocation saturated (s)."""

LOG_COLUMNS = ("state", "voltage", "current", "power", "omega_cmd", "saturated", "internals")
"""Groups of rows of the per-step log, in order."""

_OPTIONS = {"cse": True}

T = TypeVar("T")


def whole_multiple(period: float, dt: float, what: str) -> int:
    """``period / dt`` as an int; ``ValueError`` if it is not a whole number."""
    ratio = period / dt
    k = int(round(ratio))
    if k < 1 or abs(ratio - k) > 1e-6 * max(1.0, ratio):
        raise ValueError(f"{what} = {period:g} s is not a whole multiple of dt = {dt:g} s")
    return k


@dataclass(frozen=True)
class _Sizes:
    nx: int
    nc: int
    n_rotors: int
    n_params: int
    n_internal: int


class ClosedLoop:
    """The PID closed loop of ``model`` at the given rates, as CasADi Functions.

    Parameters
    ----------
    model : Model
    outer_rate, inner_rate : float, Hz
        Rates of the position/velocity and the attitude/rate loops.
    dt : float, s
        Physics step (RK4); ``1 / inner_rate`` must be a whole multiple of it.
    motors : bool
        With BLDC motor dynamics (voltages from the speed loop) or ideal actuators
        (rotor speeds follow the command at once).
    log : bool
        Whether :attr:`period` also returns the per-step log (``False`` for batches).
    integrator : str or ButcherTableau
        Integrator of the physics step: ``"heun"`` (the default), ``"euler"``, ``"rk3"``,
        ``"rk4"`` or a :class:`~rotoropt.model.ButcherTableau`; ``docs/closed-loop.md``
        has the measured accuracy of each. ``tableau=`` is its deprecated former name.
    """

    def __init__(
        self,
        model: Model,
        *,
        outer_rate: float = 100.0,
        inner_rate: float = 500.0,
        dt: float = 1e-3,
        motors: bool = True,
        log: bool = True,
        integrator: ButcherTableau | str = "heun",
        tableau: ButcherTableau | str | None = None,
    ) -> None:
        if not (dt > 0 and math.isfinite(dt)):
            raise ValueError(f"dt = {dt!r}: the step must be a positive time in seconds")
        self.model = model
        self.dt = float(dt)
        self.motors = bool(motors)
        self.log = bool(log)
        if tableau is not None:
            warnings.warn(
                "ClosedLoop(tableau=...) is deprecated; use integrator=",
                DeprecationWarning,
                stacklevel=2,
            )
            integrator = tableau
        self.tableau = as_tableau(integrator)
        self.steps_per_inner = whole_multiple(1 / inner_rate, dt, "the inner period")
        self.inner_per_outer = whole_multiple(1 / outer_rate, 1 / inner_rate, "the outer period")
        self.steps = self.steps_per_inner * self.inner_per_outer
        """Physics steps per outer period."""
        n = model.n_rotors
        self.sizes = _Sizes(
            nx=N_BODY_STATES + n if motors else N_BODY_STATES,
            nc=controller_state_size(n),
            n_rotors=n,
            n_params=len(model.parameters.names),
            n_internal=sum(len(cols) for _, cols in INTERNAL_NAMES),
        )

    @classmethod
    def for_gains(cls, model: Model, gains: PidGains, **options) -> ClosedLoop:
        return cls(model, outer_rate=gains.outer_rate, inner_rate=gains.inner_rate, **options)

    @property
    def period_time(self) -> float:
        return self.steps * self.dt

    @property
    def log_rows(self) -> int:
        s = self.sizes
        return s.nx + 3 * s.n_rotors + 2 + s.n_internal

    def log_layout(self) -> dict[str, slice]:
        """``group -> rows`` of the log (see :data:`LOG_COLUMNS`)."""
        s = self.sizes
        sizes = (s.nx, s.n_rotors, s.n_rotors, 1, s.n_rotors, 1, s.n_internal)
        out, k = {}, 0
        for name, size in zip(LOG_COLUMNS, sizes, strict=True):
            out[name] = slice(k, k + size)
            k += size
        return out

    # -------------------------------------------------------------- pieces
    @cached_property
    def _rk(self) -> ca.Function:
        f = self.model.dynamics_motors_param if self.motors else self.model.dynamics_param
        return explicit_rk_step(f, self.dt, self.tableau)

    @cached_property
    def motor_inverse(self) -> ca.Function:
        """``(omega[n], p) -> (v_hold[n], dv/domega[n], omega_max[n])`` from the model."""
        sym, n, model = self.model.symbol, self.model.n_rotors, self.model
        omega = sym.sym("omega", n)
        p = sym.sym("p", self.sizes.n_params)
        torque = model.wrench_param(ca.DM.zeros(N_BODY_STATES), omega, ca.DM.zeros(3), p)[3]
        hold = model.hold_voltage_param(omega, torque, p)
        slope = ca.diag(ca.jacobian(hold, omega))
        omega_max = model.omega_max_param(p)
        return ca.Function(
            "motor_inverse",
            [omega, p],
            [hold, slope, omega_max],
            ["omega", "p"],
            ["v_hold", "slope", "omega_max"],
        )

    def _physics_step(self, x, omega_cmd, motor_gain, wind, p, pc):
        """One physics step under a held speed command; returns (x_next, log pieces)."""
        if self.motors:
            hold, slope, _ = self.motor_inverse(omega_cmd, pc)
            v_max = self.model.parameters.unpack(p).v_max
            volts = speed_loop_voltage(omega_cmd, x[ROTOR_SPEEDS], motor_gain, hold, slope, v_max)
            x_motor = x
            x_next = self._rk(x, volts, wind, p)
        else:
            volts = self.motor_inverse(omega_cmd, p)[0]
            x_motor = ca.vertcat(x, omega_cmd)
            x_next = self._rk(x, omega_cmd, wind, p)
        current, power = self.model.electrical_param(x_motor, volts, p)
        return x_next, volts, current, power

    def rotor_bounds(self, gains, pc):
        """Bounds ``(lower, upper)`` (n,) on ``Omega^2`` that the allocation keeps: idle and
        the steady speed at ``v_max`` of the controller's model ``pc``."""
        _, _, omega_max = self.motor_inverse(ca.DM.ones(self.model.n_rotors), pc)
        idle = gains[GAIN_NAMES.index("idle")]
        return (idle * omega_max) ** 2, omega_max**2

    def outer(self, measured, ref, gains, pc, xc) -> OuterOutput:
        """The outer (position/velocity) update at this loop's rate, for the controller's
        model ``pc``; expressions in, expressions out."""
        gravity = self.model.parameters.unpack(pc).gravity
        feedforward = drag_feedforward(self.model)

        def drag(velocity, wanted, velocity_rate, psi):
            out = feedforward(velocity, wanted, psi, pc, velocity_rate)
            return out[0], out[4]

        return outer_update(
            measured, ref, gains, gravity, xc, self.model.n_rotors, self.period_time, drag
        )

    def inner(self, measured, xc, gains, pc, health) -> InnerOutput:
        """One inner (attitude/rate/allocation) update at this loop's inner rate, for the
        controller's model ``pc``."""
        ctrl = self.model.parameters.unpack(pc)
        lower, upper = self.rotor_bounds(gains, pc)
        return inner_update(
            measured,
            gains,
            xc,
            self.model.allocation_param(pc),
            health,
            ctrl.mass,
            ctrl.gravity,
            ctrl.inertia,
            lower,
            upper,
            self.steps_per_inner * self.dt,
        )

    # ------------------------------------------------------------ Functions
    @cached_property
    def period(self) -> ca.Function:
        """One outer period: ``(x, xc, totals, ref, gains, p, p_ctrl, wind, health, noise)``
        -> ``(x_next, xc_next, totals_next[, log])``.

        Shapes: ``x`` (nx,), ``xc`` (nc,), ``totals`` (2,), ``ref`` (11,), ``gains``
        (n_gains,), ``p``, ``p_ctrl`` (n_p,), ``wind`` (3 steps,) stacked per step,
        ``health`` (n,), ``noise`` (12 inner_per_outer,) stacked per inner update;
        ``log`` (log_rows, steps), one column per physics step.
        """
        sym, s = self.model.symbol, self.sizes
        x_in = sym.sym("x", s.nx)
        xc = sym.sym("xc", s.nc)
        totals = sym.sym("totals", 2)
        ref = sym.sym("ref", 11)
        gains = sym.sym("gains", len(GAIN_NAMES))
        p = sym.sym("p", s.n_params)
        pc = sym.sym("p_ctrl", s.n_params)
        wind = sym.sym("wind", 3 * self.steps)
        health = sym.sym("health", s.n_rotors)
        noise = sym.sym("noise", N_BODY_STATES * self.inner_per_outer)
        motor_gain = gains[GAIN_NAMES.index("motor_p")]

        x = x_in
        outer = self.outer(x[:N_BODY_STATES] + noise[:N_BODY_STATES], ref, gains, pc, xc)
        xc_k, energy, sat_time = outer.state, totals[0], totals[1]
        columns = []
        for j in range(self.inner_per_outer):
            measured = x[:N_BODY_STATES] + noise[N_BODY_STATES * j : N_BODY_STATES * (j + 1)]
            inner = self.inner(measured, xc_k, gains, pc, health)
            xc_k = inner.state
            internals = ca.vertcat(
                outer.velocity_ref,
                outer.acceleration_ref,
                inner.attitude_ref,
                inner.rate_ref,
                inner.thrust_ref,
                inner.moment_ref,
                inner.scales,
            )
            for _ in range(self.steps_per_inner):
                k = len(columns)
                x, volts, current, power = self._physics_step(
                    x, inner.omega_cmd, motor_gain, wind[3 * k : 3 * k + 3], p, pc
                )
                energy = energy + power * self.dt
                sat_time = sat_time + inner.saturated * self.dt
                columns.append(
                    ca.vertcat(
                        x, volts, current, power, inner.omega_cmd, inner.saturated, internals
                    )
                )
        names_in = ["x", "xc", "totals", "ref", "gains", "p", "p_ctrl", "wind", "health", "noise"]
        ins = [x_in, xc, totals, ref, gains, p, pc, wind, health, noise]
        outs = [x, xc_k, ca.vertcat(energy, sat_time)]
        names_out = ["x_next", "xc_next", "totals_next"]
        if self.log:
            outs.append(ca.horzcat(*columns))
            names_out.append("log")
        return ca.Function(self._name("pid_period"), ins, outs, names_in, names_out, _OPTIONS)

    def plant_log_layout(self) -> dict[str, slice]:
        """``group -> rows`` of the log of :meth:`plant_period`."""
        s = self.sizes
        out, k = {}, 0
        for name, size in zip(
            ("state", "voltage", "current", "power", "omega_cmd"),
            (s.nx, s.n_rotors, s.n_rotors, 1, s.n_rotors),
            strict=True,
        ):
            out[name] = slice(k, k + size)
            k += size
        return out

    def plant_period(self, steps: int) -> ca.Function:
        """``steps`` physics steps under a held rotor-speed command (for Python controllers).

        ``(x, omega_cmd[n], motor_gain, p, p_ctrl, wind[3 steps]) -> (x_next, log)``, the
        log (rows of :meth:`plant_log_layout`, steps).
        """
        return self.derived(("plant_period", steps), lambda: self._plant_period(steps))

    def _plant_period(self, steps: int) -> ca.Function:
        sym, s = self.model.symbol, self.sizes
        x_in = sym.sym("x", s.nx)
        omega_cmd = sym.sym("omega_cmd", s.n_rotors)
        gain = sym.sym("motor_gain")
        p = sym.sym("p", s.n_params)
        pc = sym.sym("p_ctrl", s.n_params)
        wind = sym.sym("wind", 3 * steps)
        x, columns = x_in, []
        for k in range(steps):
            x, volts, current, power = self._physics_step(
                x, omega_cmd, gain, wind[3 * k : 3 * k + 3], p, pc
            )
            columns.append(ca.vertcat(x, volts, current, power, omega_cmd))
        return ca.Function(
            self._name(f"plant_x{steps}"),
            [x_in, omega_cmd, gain, p, pc, wind],
            [x, ca.horzcat(*columns)],
            ["x", "omega_cmd", "motor_gain", "p", "p_ctrl", "wind"],
            ["x_next", "log"],
            _OPTIONS,
        )

    def derived(self, key: Hashable, build: Callable[[], T]) -> T:
        """An object built from this loop alone (a mapped or compiled form of one of its
        Functions), built on first use of ``key`` and kept with the loop.

        ``build`` must depend on nothing but the loop and ``key``; reusing the object
        never changes a result.
        """
        return derived(self, key, build)

    def _name(self, kind: str) -> str:
        kind = f"{kind}_{self.model.n_rotors}r_{'motors' if self.motors else 'ideal'}"
        return kind if self.tableau.name == "rk4" else f"{kind}_{self.tableau.name}"
