"""The symbolic model: one set of CasADi expressions, wrapped as named Functions.

Every numeric result in rotoropt (simulation, trim, linearisation, control)
evaluates these Functions; nothing else computes the vehicle's physics.
"""

from __future__ import annotations

from collections.abc import Callable
from functools import cached_property
from pathlib import Path
from typing import TypeVar

import casadi as ca
import numpy as np

from rotoropt._util.memo import derived
from rotoropt.model._functions import build_functions
from rotoropt.model._loads import rotor_terms
from rotoropt.model._parameters import ModelParameters, ParameterLayout, parameter_layout
from rotoropt.physics._inflow import NEWTON_STEPS
from rotoropt.physics._propeller import bemt_rotor
from rotoropt.physics._rigid_body import STATE_NAMES, STATE_UNITS
from rotoropt.vehicle._parts import Vehicle

__all__ = ["Model"]

T = TypeVar("T")

# Reference speed for the static coefficients of blade-element rotors; at zero inflow
# their thrust scales exactly with Omega^2, so any positive speed gives the same ratio.
_BEMT_REFERENCE_SPEED = 1000.0


class Model:
    """The CasADi model of a vehicle.

    Parameters
    ----------
    vehicle : Vehicle, preset name or vehicle file path
        Each call builds a new Model; :func:`rotoropt.fly` and the other entry points
        reuse one per Vehicle instead.
    rotor_inertia : bool
        Include the rotors' angular momentum ``sum_i spin_i J_i Omega_i b3`` (``J`` the
        motor's ``rotor_inertia``) in the body equation: the gyroscopic moment
        ``-omega x h`` in every Function and, with motor states, the reaction
        ``-sum_i spin_i J_i Omega_dot_i b3`` to the rotors' acceleration
        (CONVENTIONS.md, "Rotor inertia"). ``False`` gives the plain rigid body of the
        seed article (the peer simulators' equations).
    inflow_steps : int
        Newton steps on Glauert's inflow equation of momentum-theory rotors
        (:data:`rotoropt.physics._inflow.NEWTON_STEPS`, converged everywhere, by default). 0 keeps
        only its closed-form start, exact in hover and axial climb (the nonlinear MPC's
        prediction model; its accuracy is in :mod:`rotoropt.mpc._nmpc_model`).

    Notes
    -----
    The Functions below are built once, on construction. Their argument order is
    always ``(x, u, wind, p)``; the short forms drop trailing arguments and use
    no wind and the nominal parameters. ``n`` is the number of rotors.

    ``dynamics(x[12], omega[n]) -> xdot[12]``
        Rigid body with ideal actuators; rotor speeds (rad/s) are the inputs.
    ``dynamics_accel(x[12], omega[n], omega_dot[n]) -> xdot[12]``
        The rigid body under prescribed rotor speeds and accelerations (rad/s^2), for
        models that drive the rotors without motor states (the MPCs' lagged rotors);
        ``dynamics`` is this at ``omega_dot = 0``.
    ``dynamics_motors(x[12+n], v[n]) -> xdot[12+n]``
        With BLDC motor dynamics; voltages (V) are the inputs, rotor speeds the
        extra states. Voltages are not clipped here: callers keep them in
        ``[0, v_max]``.
    ``dynamics_wind``, ``dynamics_motors_wind``
        The same with a third input ``wind[3]``, the wind velocity in NED (m/s).
    ``dynamics_param``, ``dynamics_motors_param``
        The same with a fourth input ``p`` (see :attr:`parameters`).
    ``wrench(x[12], omega[n], wind[3]) -> (force[3], moment[3], thrust[n], torque[n])``
        Body force and moment without gravity (N, N m), per-rotor thrust (N) and
        aerodynamic drag moment (N m).
    ``electrical(x[12+n], v[n]) -> (current[n], power)``
        Motor currents (A) and total electrical power ``sum v_i i_i`` (W).
    ``hold_voltage(omega[n], torque[n]) -> v[n]``
        Voltages that hold the rotor speeds steady against the given loads.
    ``omega_max_param(p) -> omega_max[n]``
        The steady rotor speeds at ``v_max`` (rad/s): the one definition of the rotor speed
        limit (:attr:`omega_max` at the nominal parameters).
    ``inflow(x[12], omega[n], wind[3]) -> (induced[n], hover_induced[n], axial[n])``
        Per rotor ``v_i``, ``v_h``, ``v_perp`` (m/s, ``docs/model.md`` section 5a); 0 without it.
    """

    def __init__(
        self,
        vehicle: Vehicle | str | Path,
        *,
        rotor_inertia: bool = True,
        inflow_steps: int = NEWTON_STEPS,
    ) -> None:
        if not isinstance(rotor_inertia, bool):
            raise TypeError(f"rotor_inertia = {rotor_inertia!r}: must be True or False")
        if not (isinstance(inflow_steps, int) and not isinstance(inflow_steps, bool)
                and inflow_steps >= 0):  # fmt: skip
            raise ValueError(f"inflow_steps = {inflow_steps!r}: must be an integer >= 0")
        self.inflow_steps = inflow_steps
        if not isinstance(vehicle, Vehicle):  # a preset name or a vehicle file path
            from rotoropt.model._resolve import as_vehicle

            vehicle = as_vehicle(vehicle)
        self.vehicle = vehicle
        self.rotor_inertia = rotor_inertia
        self.n_rotors = vehicle.n_rotors
        self.spin = tuple(rotor.spin for rotor in vehicle.rotors)
        self._bemt = {
            i: bemt_rotor(rotor.propeller.geometry, name=f"bemt_{i}")
            for i, rotor in enumerate(vehicle.rotors)
            if rotor.propeller.model == "bemt"
        }
        self.momentum_rotors = tuple(
            i for i, r in enumerate(vehicle.rotors) if r.propeller.momentum
        )
        # A rootfinder cannot live inside an SX graph; blade-element vehicles use MX.
        self.symbol = ca.MX if self._bemt else ca.SX
        k_thrust, k_torque = self._static_coefficients()
        self.parameters: ParameterLayout = parameter_layout(vehicle, k_thrust, k_torque)
        build_functions(self)

    # ------------------------------------------------------------------ names
    @property
    def state_names(self) -> tuple[str, ...]:
        """Names of the 12 rigid-body states."""
        return STATE_NAMES

    @property
    def state_units(self) -> tuple[str, ...]:
        return STATE_UNITS

    @property
    def rotor_speed_names(self) -> tuple[str, ...]:
        """``Omega_1 .. Omega_n``."""
        return tuple(f"Omega_{i + 1}" for i in range(self.n_rotors))

    @property
    def voltage_names(self) -> tuple[str, ...]:
        return tuple(f"v_{i + 1}" for i in range(self.n_rotors))

    @property
    def motor_state_names(self) -> tuple[str, ...]:
        """Names of the 12 + n states of :attr:`dynamics_motors`."""
        return STATE_NAMES + self.rotor_speed_names

    # -------------------------------------------------------------- numbers
    @cached_property
    def allocation(self) -> np.ndarray:
        """Allocation matrix ``A`` (4, n): ``[T_total, M_x, M_y, M_z] = A @ Omega^2``."""
        return np.asarray(self.allocation_param(self.parameters.values), dtype=float)

    @cached_property
    def k_thrust(self) -> np.ndarray:
        """Static thrust coefficients in use (n,), N/(rad/s)^2."""
        return self._nominal("k_thrust")

    @cached_property
    def k_torque(self) -> np.ndarray:
        """Static torque coefficients in use (n,), N m/(rad/s)^2."""
        return self._nominal("k_torque")

    @cached_property
    def omega_max(self) -> np.ndarray:
        """Largest steady rotor speeds (n,), rad/s: the motors at ``v_max`` against ``k_torque``."""
        return np.asarray(self.omega_max_param(self.parameters.values), dtype=float).ravel()

    @cached_property
    def v_max(self) -> np.ndarray:
        """Supply voltages (n,), V."""
        return self._nominal("v_max")

    @cached_property
    def rotor_positions(self) -> np.ndarray:
        """Rotor positions (n, 3) in body axes, m."""
        return np.asarray(self._positions_fun(self.parameters.values), dtype=float).T

    def derived(self, key: str, build: Callable[[], T]) -> T:
        """An object that a later layer builds from this model alone (a trimmer, say),
        built on first use and kept with the model so repeated calls do not rebuild it.

        ``build`` must depend on nothing but the model and ``key``, and the object must
        not change between uses, so that reusing it never changes a result.
        """
        return derived(self, key, build)

    @cached_property
    def dynamics_wind_jacobian(self) -> ca.Function:
        """Exact Jacobians of :attr:`dynamics_wind`, built once:
        ``(x[12], omega[n], wind[3]) -> (A = dxdot/dx, B = dxdot/domega, xdot)``."""
        return _jacobian_function(self.dynamics_wind)

    @cached_property
    def dynamics_motors_wind_jacobian(self) -> ca.Function:
        """Exact Jacobians of :attr:`dynamics_motors_wind`, built once:
        ``(x[12+n], v[n], wind[3]) -> (A = dxdot/dx, B = dxdot/dv, xdot)``."""
        return _jacobian_function(self.dynamics_motors_wind)

    def _nominal(self, field: str) -> np.ndarray:
        values = self.parameters.values
        return np.array(
            [values[self.parameters.index(f"{field}[{i}]")] for i in range(self.n_rotors)]
        )

    # ---------------------------------------------------------- expressions
    def _static_coefficients(self):
        if not self._bemt:
            return None, None
        k_thrust = [r.propeller.k_thrust for r in self.vehicle.rotors]
        k_torque = [r.propeller.k_torque for r in self.vehicle.rotors]
        w = _BEMT_REFERENCE_SPEED
        for i, rotor_fun in self._bemt.items():
            thrust, torque, _ = rotor_fun(w, 0.0)
            k_thrust[i], k_torque[i] = float(thrust) / w**2, float(torque) / w**2
        return k_thrust, k_torque

    def rotor_loads(self, state, speed, wind, params: ModelParameters):
        """Per-rotor thrust and drag moment (N, N m), and the total body force and moment.

        Returns ``(force[3], moment[3], thrust[n], torque[n])``, body axes, gravity excluded.
        Works on any CasADi symbol type; used to build every Function of this model.
        """
        return rotor_terms(self, state, speed, wind, params)[:4]

    def __repr__(self) -> str:
        kind = "blade-element" if self._bemt else "quadratic"
        inertia = "" if self.rotor_inertia else ", no rotor inertia"
        return f"Model({self.vehicle.name!r}, {self.n_rotors} rotors, {kind} propellers{inertia})"


def _jacobian_function(f: ca.Function) -> ca.Function:
    """``f(x, u, wind) -> xdot`` as ``(x, u, wind) -> (dxdot/dx, dxdot/du, xdot)``."""
    sym = ca.MX if f.is_a("MXFunction") else ca.SX
    x, u, wind = (sym.sym(f.name_in(k), f.sparsity_in(k)) for k in range(3))
    xdot = f(x, u, wind)
    return ca.Function(
        f"{f.name()}_jacobian",
        [x, u, wind],
        [ca.jacobian(xdot, x), ca.jacobian(xdot, u), xdot],
        [f.name_in(0), f.name_in(1), f.name_in(2)],
        ["A", "B", "xdot"],
    )
