"""Pieces shared by the linear and the nonlinear MPC: options, reference preview, hover model.

Both controllers work in *heading coordinates*: inertial vectors are expressed in
the frame turned by the vehicle's current yaw (``Rz(psi)``, the first rotation of
``R_nb``), positions relative to the vehicle, and yaw relative to the current yaw.
Near hover the dynamics in these coordinates do not depend on the yaw, so one
linearisation at ``psi = 0`` serves every heading.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, field

import casadi as ca
import control
import numpy as np

from rotoropt.analysis._linearise import linearize
from rotoropt.analysis._trim import trim
from rotoropt.model import N_BODY_STATES, PHI, POSITION, PSI, RATES, ROTOR_SPEEDS, THETA, VELOCITY
from rotoropt.model._model import Model
from rotoropt.mpc._actuator import actuator_lag
from rotoropt.mpc._preview import ReferencePreview as ReferencePreview
from rotoropt.mpc._records import MpcStatistics as MpcStatistics
from rotoropt.mpc._records import statistics as statistics
from rotoropt.physics._frames import rot_z, rotation_inertial_from_body, wrap_angle
from rotoropt.references import REF_ACCELERATION, REF_POSITION, REF_VELOCITY, REF_YAW, REF_YAW_RATE

__all__ = ["MpcConfig", "MpcStatistics", "MpcWeights", "ReferencePreview"]

# The north and east entries of a vector in NED, and the down entry.
_HORIZONTAL, _DOWN = slice(0, 2), 2
# Rows of the 12-state vector where an unknown constant acceleration can enter the
# disturbance model: body accelerations (u, v, w) and angular accelerations (p, q, r).
DISTURBANCE_ROWS = (*range(N_BODY_STATES)[VELOCITY], *range(N_BODY_STATES)[RATES])


@dataclass(frozen=True)
class MpcWeights:
    """Diagonal tracking weights of the MPC cost.

    States are deviations from the reference in heading coordinates (SI units, rad;
    the velocity is the inertial velocity in the heading frame);
    inputs are rotor speed-squared deviations from the reference, relative to the
    hover value: ``(Omega_i^2 - Omega_ref,i^2) / Omega_hover,i^2`` (dimensionless).
    """

    position: tuple[float, float, float] = (200.0, 200.0, 200.0)
    """On the position error (1/m^2)."""
    velocity: tuple[float, float, float] = (10.0, 10.0, 10.0)
    """On the body velocity error ((s/m)^2)."""
    attitude: tuple[float, float, float] = (1.0, 1.0, 20.0)
    """On roll, pitch and yaw errors (1/rad^2)."""
    rates: tuple[float, float, float] = (0.05, 0.05, 0.5)
    """On the body rate errors ((s/rad)^2)."""
    input: float = 1.0
    """On each relative speed-squared deviation."""
    slack: float = 1e5
    """On the squared relative violation of the soft limits, ``sigma_k^2`` (``sigma_k``
    the largest violation at step k as a fraction of its limit)."""
    slack_linear: float = 1e2
    """On ``sigma_k`` itself: an L1 penalty. It is exact (the limit holds whenever it
    can) once it exceeds the limit's multiplier, measured at up to 5e3 on 2 m steps;
    that large a weight needs ten times more OSQP iterations and, at the real-time
    tolerance, leaves the QP inexact enough to excite a 3 Hz wobble on the circle.
    With 1e2 plus the quadratic the 2 m step plans stay within 0.3 deg of the limit."""

    def __post_init__(self) -> None:
        values = [*self.position, *self.velocity, *self.attitude, *self.rates]
        if len(values) != N_BODY_STATES or not all(math.isfinite(v) and v >= 0 for v in values):
            raise ValueError(f"state weights must be 12 finite numbers >= 0, got {values!r}")
        if not (math.isfinite(self.input) and self.input > 0):
            raise ValueError(f"input weight must be finite and > 0, got {self.input!r}")
        if not (math.isfinite(self.slack) and self.slack > 0):
            raise ValueError(f"slack weight must be finite and > 0, got {self.slack!r}")
        if not (math.isfinite(self.slack_linear) and self.slack_linear >= 0):
            raise ValueError(f"slack_linear must be finite and >= 0, got {self.slack_linear!r}")

    def state_matrix(self) -> np.ndarray:
        """The diagonal state weight ``Q`` (12, 12)."""
        return np.diag([*self.position, *self.velocity, *self.attitude, *self.rates])


@dataclass(frozen=True)
class MpcConfig:
    """Options common to :class:`LinearMpc` and :class:`NonlinearMpc`."""

    horizon: int = 20
    """Prediction steps ``N``."""
    rate: float = 50.0
    """Control rate (Hz); the prediction step is ``1 / rate``."""
    weights: MpcWeights = field(default_factory=MpcWeights)
    max_tilt: float = math.radians(35.0)
    """Soft limit on ``|roll|`` and ``|pitch|`` (rad)."""
    max_speed: float = 8.0
    """Soft limit on each horizontal velocity component in the heading frame (m/s)."""
    max_vertical_speed: float = 3.0
    """Soft limit on the climb and descent rate ``|z_dot|`` (m/s)."""
    omega_min: float = 0.0
    """Lowest rotor speed (rad/s); the highest is :attr:`Model.omega_max`."""
    disturbance_time_constant: float | None = 0.1
    """Time constant (s) of the disturbance estimate that makes the MPC offset-free;
    ``None`` turns the estimate off."""
    max_iter: int = 200
    """Iteration budget of the QP solver per control step: the only cap by default, so a
    simulated flight is a function of its inputs, whatever the machine's speed or load."""
    real_time: float | None = None
    """Opt-in real-time mode: a wall-clock cap (s) on each QP solve, as on a flight
    computer. Flights then depend on the machine and its load; the statistics count the
    steps the cap stopped (``time_limited``). ``None`` (default): no wall-clock cap."""
    time_limit: float | None = None
    """Deprecated alias of :attr:`real_time` (0 meant none); kept for one release."""
    tolerance: float = 1e-3
    """Absolute and relative tolerance of the QP solver (OSQP)."""
    rho: float = 0.01
    """OSQP's ADMM penalty at the start. The linear MPC lets OSQP adapt it within a solve
    that has run 50 iterations (a refactorisation; smooth steps never get there)."""
    actuator_lag: bool = True
    """Model ``fly``'s closed speed loop (rotor states, lag, voltage rows; see
    docs/mpc.md, "Linear MPC"); ``False`` assumes the rotors follow at once, which holds
    only for a plant without motor dynamics (``fly(..., motors=False)``): flying a plant
    with them, the lag-free NMPC diverged on the Crazyflie's 1 m circle at 1.6 s."""
    speed_loop_gain: float | None = None
    """The speed loop's gain (``motor_p``); ``None``: what ``fly`` uses without gains
    (the rule of ``default_gains``: ``clip(tau / (5 dt) - 1, 0, 10)``, ``tau`` the slowest
    motor's time constant, ``dt`` fly's physics step)."""

    def __post_init__(self) -> None:
        if not (isinstance(self.horizon, int) and self.horizon >= 1):
            raise ValueError(f"horizon = {self.horizon!r}: must be an integer >= 1")
        for name in ("rate", "max_tilt", "max_speed", "max_vertical_speed", "tolerance", "rho"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"{name} = {value!r}: must be finite and > 0")
        if not self.max_tilt < math.pi / 2:
            raise ValueError(f"max_tilt = {self.max_tilt!r} rad: must be below pi/2")
        if not (math.isfinite(self.omega_min) and self.omega_min >= 0):
            raise ValueError(f"omega_min = {self.omega_min!r} rad/s: must be >= 0")
        tau = self.disturbance_time_constant
        if tau is not None and not (math.isfinite(tau) and tau > 0):
            raise ValueError(f"disturbance_time_constant = {tau!r} s: must be > 0 or None")
        if not (isinstance(self.max_iter, int) and self.max_iter >= 1):
            raise ValueError(f"max_iter = {self.max_iter!r}: must be an integer >= 1")
        if self.time_limit is not None:
            warnings.warn(
                "MpcConfig(time_limit=...) is deprecated: the MPC has no wall-clock cap by "
                "default; use real_time=seconds for an opt-in real-time cap",
                DeprecationWarning,
                stacklevel=3,
            )
            if not (math.isfinite(self.time_limit) and self.time_limit >= 0):
                raise ValueError(f"time_limit = {self.time_limit!r} s: must be >= 0")
            if self.time_limit > 0 and self.real_time is None:
                object.__setattr__(self, "real_time", float(self.time_limit))
            object.__setattr__(self, "time_limit", None)
        if self.real_time is not None and not (
            math.isfinite(self.real_time) and self.real_time > 0
        ):
            raise ValueError(
                f"real_time = {self.real_time!r} s: must be a positive wall-clock cap or None"
            )

    @property
    def dt(self) -> float:
        """Prediction and control step (s)."""
        return 1.0 / self.rate

    @property
    def estimate_gain(self) -> float:
        """The disturbance estimate's filter gain per step, ``1 - exp(-dt / tau)`` with
        ``tau`` = :attr:`disturbance_time_constant`; 0 without the estimate."""
        tau = self.disturbance_time_constant
        return 0.0 if tau is None else 1.0 - math.exp(-self.dt / tau)

    def osqp_settings(self, **extra) -> dict:
        """OSQP settings for the MPC's QPs: warm start, no polishing, the iteration budget
        (and the wall-clock cap only in the :attr:`real_time` mode); rho fixed unless
        ``extra`` turns on its adaptation (by iteration count, never by time)."""
        settings = {
            "verbose": False,
            "eps_abs": self.tolerance,
            "eps_rel": self.tolerance,
            "rho": self.rho,
            "max_iter": self.max_iter,
            # OSQP wants a positive limit; "none" is a limit no solve reaches.
            "time_limit": self.real_time if self.real_time is not None else 1e10,
            "warm_starting": True,
            "polishing": False,
            "adaptive_rho": False,
            "check_termination": 5,
        }
        settings.update(extra)
        return settings

    def soft_limits(self) -> np.ndarray:
        """Limits (7,) of the soft rows of :meth:`soft_matrix`: four tilt faces, then the
        three velocities."""
        face = self.tilt_faces()[0, 0] * self.max_tilt
        speed, vertical = self.max_speed, self.max_vertical_speed
        return np.array([face, face, face, face, speed, speed, vertical])

    def tilt_faces(self) -> np.ndarray:
        """Rows (4, 2) on ``(roll, pitch)`` of the octagon inscribed in the tilt limit.

        The combined tilt ``acos(cos(phi) cos(theta))`` is at most ``max_tilt`` on the
        octagon with vertices ``(+-T, 0)``, ``(0, +-T)`` and ``(+-a, +-a)``, ``cos(a)^2 =
        cos(T)`` (the limit set is convex, so its chords lie inside); a box on roll and
        pitch would allow 48 deg at 35 deg. Each face is ``|a phi +- (T - a) theta| <= a
        T`` or the same with roll and pitch swapped.
        """
        t = self.max_tilt
        a = math.acos(math.sqrt(math.cos(t)))
        return np.array([[a, t - a], [a, a - t], [t - a, a], [t - a, -a]])

    def soft_matrix(self, n_states: int) -> np.ndarray:
        """The soft rows (7, n_states) on a state in heading coordinates: the tilt faces
        on roll and pitch (:meth:`tilt_faces`) and the three velocities."""
        c = np.zeros((7, n_states))
        c[:4, [PHI, THETA]] = self.tilt_faces()
        c[4:, VELOCITY] = np.eye(3)
        return c


class HoverModel:
    """The vehicle linearised at hover (level, ``psi = 0``), discrete with the MPC step.

    Inputs are the relative speed-squared deviations ``s_i = Omega_i^2 / Omega_h,i^2 - 1``,
    so thrust and moments are linear in them and rotor speed limits are box limits.
    The continuous model is :func:`rotoropt.linearize` at :func:`rotoropt.trim`'s hover,
    extended by a constant acceleration disturbance ``d`` (6,) on the rows
    :data:`DISTURBANCE_ROWS`, and discretised with a zero-order hold over ``dt``.

    With ``lag`` the state has ``12 + n`` entries: the last ``n`` are the rotor states ``s``
    and the inputs are the commands ``s_c``, with ``ds/dt = (s_c - s) / tau_cl``
    (:attr:`lag`, the closed speed loop's lag with gain ``speed_loop_gain``). The rotors'
    acceleration ``dOmega/dt = (Omega_h / 2) ds/dt`` then reacts on the airframe through
    :attr:`Model.dynamics_accel` (rotor inertia), so the commands also enter the rate rows
    directly. :attr:`continuous` holds the continuous ``(A, B)`` of this state and input.
    """

    def __init__(
        self, model: Model, dt: float, *, lag: bool = False, speed_loop_gain: float | None = None
    ) -> None:
        self.model, self.dt = model, dt
        n = model.n_rotors
        self.n_inputs = n
        self.trim = trim(model)
        self.lag = actuator_lag(model, self.trim, gain=speed_loop_gain) if lag else None
        self.n_states = nx = N_BODY_STATES + n if lag else N_BODY_STATES
        self.omega_hover = self.trim.rotor_speed.copy()
        continuous = linearize(model, self.trim, inputs="rotor_speed")
        # d Omega / d s = Omega_h / 2 at s = 0.
        b_s = np.asarray(continuous.B) * (self.omega_hover / 2.0)[None, :]
        a_full, b_full = np.zeros((nx, nx)), np.zeros((nx, n))
        a_full[:N_BODY_STATES, :N_BODY_STATES] = continuous.A
        if self.lag is None:
            b_full[:N_BODY_STATES] = b_s
        else:
            a_s, b_lag = self.lag.continuous()
            # The rotors' acceleration dOmega/dt = (Omega_h / 2) ds/dt reacts on the
            # airframe (Model.dynamics_accel; zero without rotor inertia).
            reaction = _acceleration_jacobian(model, self.trim) * (self.omega_hover / 2.0)
            a_full[:N_BODY_STATES, N_BODY_STATES:] = b_s + reaction @ a_s
            b_full[:N_BODY_STATES] = reaction @ b_lag
            a_full[N_BODY_STATES:, N_BODY_STATES:], b_full[ROTOR_SPEEDS] = a_s, b_lag
        self.continuous = (a_full, b_full)
        inject = np.zeros((nx, 6))
        inject[list(DISTURBANCE_ROWS), range(6)] = 1.0
        augmented = control.ss(a_full, np.hstack([b_full, inject]), np.eye(nx), 0)
        discrete = control.c2d(augmented, dt, method="zoh")
        self.a_cont, self.b_cont, self.e_cont = np.asarray(continuous.A), b_s, inject
        self.a = np.asarray(discrete.A)
        self.b = np.asarray(discrete.B)[:, :n]
        self.e = np.asarray(discrete.B)[:, n:]
        self.inject = inject
        # Attitude and inputs that give a wanted acceleration and no angular
        # acceleration on the continuous linear model: [phi, theta, s] = M @ [acc - ...; 0].
        rows = list(DISTURBANCE_ROWS)
        lhs = np.hstack([self.a_cont[rows][:, [PHI, THETA]], self.b_cont[rows]])
        self.feedforward = np.linalg.pinv(lhs)
        self.drag = self.a_cont[rows][:, VELOCITY]

    def input_bounds(self, omega_min: float) -> tuple[np.ndarray, np.ndarray]:
        """Box on ``s`` (n,) from ``[omega_min, omega_max]``."""
        h2 = self.omega_hover**2
        lower = np.minimum(omega_min, self.model.omega_max) ** 2 / h2 - 1.0
        upper = self.model.omega_max**2 / h2 - 1.0
        return lower, upper

    def speeds(self, s: np.ndarray) -> np.ndarray:
        """Rotor speeds (n,) rad/s from relative speed-squared deviations ``s``."""
        return self.omega_hover * np.sqrt(np.maximum(1.0 + s, 0.0))

    def targets_expr(self, state, rows, disturbance, health=None):
        """Initial state, state and input references in heading coordinates (CasADi).

        Parameters
        ----------
        state : (12, 1) measured state
        rows : (N + 1, 11) reference rows (REFERENCE_FIELDS order)
        disturbance : (6, 1) estimated constant accelerations (body axes)
        health : (feedforward, offset, pinned), optional
            The rotor-health parameters of :meth:`feedforward_expr`.

        Returns
        -------
        x0 : (12, 1) the state in heading coordinates (position 0, yaw 0)
        x_ref : (N + 1, 12) state references
        s_ref : (N + 1, n) input references: the attitude and inputs that make the
            continuous linear model follow the reference acceleration (drag and the
            disturbance included); body rates from the attitude differences.
        """
        n_rows = rows.shape[0]
        psi = state[PSI]
        rot = rot_z(psi)[:2, :2]
        x0 = heading_state(state)
        position = rows[:, REF_POSITION]
        position = ca.horzcat(
            (position[:, _HORIZONTAL] - ca.repmat(state[POSITION][_HORIZONTAL].T, n_rows, 1))
            @ rot.T,
            position[:, _DOWN] - state[POSITION][_DOWN],
        )
        velocity, accel = rows[:, REF_VELOCITY], rows[:, REF_ACCELERATION]
        velocity = ca.horzcat(velocity[:, _HORIZONTAL] @ rot.T, velocity[:, _DOWN])
        accel = ca.horzcat(accel[:, _HORIZONTAL] @ rot.T, accel[:, _DOWN])
        yaw = [wrap_angle(rows[0, REF_YAW] - psi)]
        for k in range(1, n_rows):
            yaw.append(yaw[-1] + wrap_angle(rows[k, REF_YAW] - rows[k - 1, REF_YAW]))
        attitude, rates, inputs = self.feedforward_expr(velocity, accel, disturbance, health)
        yaw_rate = rows[:, REF_YAW_RATE]
        x_ref = ca.horzcat(position, velocity, attitude, ca.vertcat(*yaw), rates, yaw_rate)
        return x0, x_ref, inputs

    def feedforward_expr(self, velocity, accel, disturbance, health=None):
        """Roll, pitch, body rates and inputs that make the continuous linear model follow
        the wanted accelerations (CasADi; rows are time steps ``dt`` apart).

        ``velocity``, ``accel`` (K, 3) in the heading frame, ``disturbance`` (6, 1).
        ``health`` is ``(feedforward, offset, pinned)``, the symbols of a
        rotor-health plan (``LinearMpc.health``; (2 + n, 6), (6, 1), (n, 1)): the
        references over the healthy rotors, the failed ones' inputs pinned; without it
        every rotor is healthy. Returns ``attitude`` (K, 2), ``rates`` (K, 2) (roll and
        pitch rates from differences of the attitude) and ``inputs`` (K, n).
        """
        n_rows = velocity.shape[0]
        need = ca.horzcat(
            accel - velocity @ ca.DM(self.drag[:3].T), -velocity @ ca.DM(self.drag[3:].T)
        ) - ca.repmat(disturbance.T, n_rows, 1)
        if health is None:
            solution = need @ ca.DM(self.feedforward.T)
        else:
            feedforward, offset, pinned = health
            solution = (need - ca.repmat(offset.T, n_rows, 1)) @ feedforward.T
            solution[:, 2:] = solution[:, 2:] + ca.repmat(pinned.T, n_rows, 1)
        attitude = solution[:, 0:2]
        if n_rows > 1:
            diff = (attitude[1:, :] - attitude[:-1, :]) / self.dt
            rates = ca.vertcat(diff[0, :], diff)
        else:
            rates = ca.DM.zeros(1, 2)
        return attitude, rates, solution[:, 2:]


def _acceleration_jacobian(model: Model, point) -> np.ndarray:
    """``d xdot / d Omega_dot`` (12, n) of :attr:`Model.dynamics_accel` at the trim ``point``."""
    sym = ca.SX if model.symbol is ca.SX else ca.MX
    accel = sym.sym("omega_dot", model.n_rotors)
    xdot = model.dynamics_accel(ca.DM(point.state), ca.DM(point.rotor_speed), accel)
    jacobian = ca.Function("reaction", [accel], [ca.jacobian(xdot, accel)])
    return np.asarray(jacobian(np.zeros(model.n_rotors)), dtype=float)


def heading_state(state):
    """The 12-state in heading coordinates (CasADi): position 0, yaw 0, and the velocity
    in the heading frame, ``Rz(psi) R_bn v_b = R_bn(phi, theta, 0) v_b``, so that the
    position rate is exactly the velocity state (body velocities differ from it at
    second order in the tilt, which biases the height on a steady curve)."""
    velocity = rotation_inertial_from_body(state[PHI], state[THETA], 0) @ state[VELOCITY]
    return ca.vertcat(ca.DM.zeros(3, 1), velocity, state[PHI:PSI], 0, state[RATES])
