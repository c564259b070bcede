"""The multiple-shooting structure: the model's own Functions stepped between log samples.

The state at every log sample is a node. One RK4 step over the sample interval, through
the model's parametric dynamics (:attr:`Model.dynamics_param` with the rotors'
acceleration reaction, or :attr:`Model.dynamics_motors_param` when logged voltages drive
the rotors), links each node to the next, at the parameter vector
``p = fixed + matrix @ (scale * z)`` (:mod:`._unknowns`). The compiled step Functions take
every fittable entry of ``p`` (:func:`fittable_entries`) as an input and the sensitivity
``d x_next / dz`` as forward derivatives along seed directions that are an input too (the
columns of ``matrix * scale``, zero-padded to a multiple of :data:`SEEDS`): one library
then serves every fit set and every starting value of a vehicle at a sample interval,
where baking the fit set into the C took one gcc run per fit set. The log is cut into segments of
``M`` samples; each segment is a short simulation from its own free first node, which
also holds the segment's wind (:data:`WIND_NAMES`). Nothing here is physics: every
derivative is the model's, and CasADi gives the exact ones.
"""

from __future__ import annotations

import os
from dataclasses import dataclass

import casadi as ca
import numpy as np

from rotoropt._util.codegen import compile_function
from rotoropt._util.fast_call import BoundFunction
from rotoropt.model._integrators import RK4, explicit_rk_step
from rotoropt.model._model import Model
from rotoropt.physics._rigid_body import N_BODY_STATES, STATE_NAMES

from ._log import FlightLog
from ._unknowns import Unknowns, fittable_entries

__all__ = ["SEEDS", "WIND_NAMES", "Shooting", "shooting"]

#: Seed directions come in blocks of this many: the default fit set (kT, kQ and the inertia
#: diagonal) is 5, and a smaller one padded to 5 costs at most 4 more of the ~20 forward
#: directions of a step Jacobian, cheaper than compiling another library (1-2 min of gcc).
SEEDS = 5

WIND_NAMES = ("wind_n", "wind_e", "wind_d")
"""The last three states: a constant wind (NED m/s) per segment, estimated with its node.
Turbulence slower than a segment then acts on the drag as it does in the flight, instead
of showing up as correlated residuals that bias the fit and shrink its intervals."""


@dataclass(frozen=True)
class Shooting:
    """The step Functions and the data they are compared with (N samples, N - 1 steps)."""

    motors: bool
    """True: the state carries the rotor speeds, driven by voltages."""
    signal_names: tuple[str, ...]
    """Names of the ``nx`` states compared with the log."""
    step: ca.Function
    """``(x[nx], u[nu], q[nq]) -> x_next[nx]``, one step over the sample interval at the
    fittable entries ``q`` of ``p`` (:meth:`fittable`)."""
    step_jacobian: ca.Function
    """``(x, u, q, seeds[nq, S]) -> (x_next, d x_next / dx, d x_next / dq @ seeds)``."""
    batch_step: BoundFunction
    """:attr:`step` mapped over the K segments (compiled when possible)."""
    batch_jacobian: BoundFunction
    """:attr:`step_jacobian` mapped over the K segments (compiled when possible)."""
    inputs: np.ndarray
    """(N - 1, nu) the input of each step."""
    data: np.ndarray
    """(N, nx) logged signals, 0 where missing."""
    mask: np.ndarray
    """(N, nx) 1 where a sample was logged, else 0."""
    time: np.ndarray
    """(N,) s."""
    samples: int
    """M, samples per segment."""
    entries: np.ndarray
    """(nq,) indices into ``p`` of :attr:`step`'s input ``q``."""
    fixed: np.ndarray
    """(nq,) ``q`` where ``z = 0``."""
    seeds: np.ndarray
    """(nq, S) ``d q / dz``, zero columns beyond the ``m`` unknowns."""

    def fittable(self, z: np.ndarray) -> np.ndarray:
        """(nq,) the step Functions' parameter input ``q`` at the scaled unknowns ``z``."""
        return self.fixed + self.seeds[:, : np.size(z)] @ np.asarray(z, dtype=float)

    @property
    def starts(self) -> np.ndarray:
        """Sample index of each segment's first node."""
        return np.arange(0, self.time.size, self.samples)

    @property
    def linked(self) -> np.ndarray:
        """(N - 1,) True for the steps inside a segment."""
        return (np.arange(1, self.time.size) % self.samples) != 0

    @property
    def chained_speeds(self) -> bool:
        """Unlogged rotor speeds (motors) are simulated along the log for the start."""
        return self.motors and not np.any(self.mask[:, N_BODY_STATES:-3])


def motor_substeps(model: Model, dt: float) -> int:
    """RK4 substeps per sample interval that keep ``h <= tau / 4`` for the fastest motor
    (``tau = -1 / (d Omega_dot / d Omega)`` at hover, from the model's exact Jacobian);
    at ``h = tau / 4`` RK4's error on the motor's decay is 1e-5 of the step's change,
    while a 100 Hz log of a 12 ms motor in one step would err by 2e-3 and bias the fit."""
    from rotoropt.analysis._allocation import hover_rotor_speeds

    hover = hover_rotor_speeds(model)
    x = np.concatenate([np.zeros(N_BODY_STATES), hover])
    torque = model.wrench(x[:N_BODY_STATES], hover, np.zeros(3))[3]
    volts = model.hold_voltage(hover, torque)
    a = np.asarray(model.dynamics_motors_wind_jacobian(x, volts, np.zeros(3))[0])
    tau = -1.0 / np.diag(a)[N_BODY_STATES:]
    return max(1, int(np.ceil(4.0 * dt / tau.min())))


def _step(model: Model, dt: float, motors: bool, z, p) -> ca.Function:
    """One RK4 step ``(x, u, z) -> x_next`` of the model at ``p(z)`` (``z`` the symbols
    ``p`` is made of): voltages ``u`` held over the step, or the rotors along the
    interval's speed profile ``u[:3n]`` with the excess variance ``u[3n:]`` about it
    (:func:`speed_profile`). The state ends with the wind (NED m/s), constant over a
    segment."""
    n = model.n_rotors
    if motors:
        x, volts = ca.SX.sym("x", N_BODY_STATES + n + 3), ca.SX.sym("u", n)
        wind = x[N_BODY_STATES + n :]
        xdot = ca.vertcat(
            model.dynamics_motors_param(x[: N_BODY_STATES + n], volts, wind, p), 0, 0, 0
        )
        f = ca.Function("f", [x, volts, z], [xdot], ["x", "u", "z"], ["xdot"])
        return explicit_rk_step(f, dt, RK4, substeps=motor_substeps(model, dt))
    # The time fraction tau of the step rides along as the last state (tau_dot = 1/dt,
    # which RK4 integrates exactly), so each stage sees the rotor speed of its time: the
    # quadratic through the interval with mean u[:n], slope u[n:2n] and curvature
    # u[2n:3n] at the interval's middle (see :func:`speed_profile`).
    xa, u = ca.SX.sym("x", 16), ca.SX.sym("u", 4 * n)
    mean, slope, curvature, excess = u[:n], u[n : 2 * n], u[2 * n : 3 * n], u[3 * n :]
    s = (xa[15] - 0.5) * dt  # time from the interval's middle
    speed = mean + s * slope + (s**2 - dt**2 / 12) * curvature
    acceleration = slope + 2 * s * curvature
    # The rotors' acceleration reacts on the airframe (rotor inertia); the model's accel
    # form is dynamics_param when the acceleration is zero.
    body = model._dynamics_accel_param(
        xa[:N_BODY_STATES], speed, acceleration, xa[N_BODY_STATES : N_BODY_STATES + 3], p
    )
    # The jitter's term is one input of every stage, built once (not once per stage).
    jitter = ca.SX.sym("jitter", N_BODY_STATES)
    f = ca.Function("f", [xa, u, z, jitter], [ca.vertcat(body + jitter, 0, 0, 0, 1 / dt)])
    augmented = explicit_rk_step(f, dt, RK4)
    x = ca.SX.sym("x", 15)
    term = jitter_term(model, mean, excess, p)
    return ca.Function("step", [x, u, z], [augmented(ca.vertcat(x, 0), u, z, term)[:15]])


def jitter_term(model: Model, mean, excess, p):
    """The rigid-body derivative's interval mean less its value along the speed profile,
    for rotor speeds that jitter about the profile with the excess variance ``excess``
    (n,) rad^2/s^2: ``1/2 sum_i excess_i d2 f / d Omega_i^2``, from the model's own
    dynamics at a symmetric set of speeds instead of their second derivatives.

    Each rotor's loads depend on its own speed alone, so the dynamics have no cross
    terms between rotors, and the quadratic rotor (``k_T Omega^2``, ``k_Q Omega^2``; rotor
    drag and the rotors' momentum are linear) makes them a quadratic in each speed. For
    such a function the weights ``(1/2, 1/2, -1/2, -1/2)`` on the speeds ``(m + a, m + b,
    m + c, m)`` give the constant term 0, the linear term ``(a + b - c) / 2 = 0`` and the
    quadratic term ``(a^2 + b^2 - c^2) / 2``; ``(a, b, c) = (d, -d, 0)`` makes that
    ``d^2`` and ``(d, d, 2 d)`` makes it ``-d^2``, with ``d = sqrt(|excess|)``, so one set
    of four evaluations serves rotors whose excess has either sign. Exact for the
    quadratic rotor; for momentum-theory inflow or BEMT rotors a symmetric rule whose
    error grows with the jitter's fourth moment.

    The quadratic terms' curvature does not depend on the state (thrust along -b3 at a
    fixed arm, body-axes velocity and rate equations linear in force and moment), so the
    term is taken at the level hover state in still air: the step Jacobian then needs no
    derivative of it by the state (four evaluations at the step's start state cost 1.8 times
    the step Jacobian's instructions, this 1.04 times). What the hover state leaves out is
    the momentum-theory inflow's change of the torque's curvature with airspeed: at 2 m/s
    1e-5 rad/s^2 of a yaw term of 5e-2 for a 0.6 % excess on two rotors.
    """
    n = model.n_rotors
    rest, still = ca.DM.zeros(N_BODY_STATES), ca.DM.zeros(3)
    d = ca.sqrt(ca.fabs(excess))
    positive = excess >= 0
    offsets = (d, ca.if_else(positive, -d, d), ca.if_else(positive, 0, 2 * d), ca.DM.zeros(n))
    values = [model.dynamics_param(rest, mean + o, still, p) for o in offsets]
    return 0.5 * (values[0] + values[1] - values[2] - values[3])


def speed_profile(
    time: np.ndarray,
    mean: np.ndarray,
    variance: np.ndarray | None = None,
    instant: np.ndarray | None = None,
) -> np.ndarray:
    """(N - 1, 4 n): per interval the mean, slope (rad/s^2) and curvature (rad/s^3) of the
    rotor speeds at its middle, from their interval means (N, n), and the excess
    variance (rad^2/s^2) about that profile.

    With the speeds at the sample instants (N, n), the profile in each interval is the
    quadratic with the logged mean through the two instants' speeds: the rotors'
    angular momentum at every sample is then the logged one, and the rotor inertia's
    reaction over the interval exact. A speed loop that answers sensor noise at 1 kHz
    makes the instantaneous speeds jitter about any smooth curve through the means; in
    the study's turbulent flight the yaw-rate residual of the spline below was 3.7
    times the sensor noise and alternated from sample to sample, and I_zz came out
    0.5 % high, while through the instants the residual is the noise's.

    Without them, the interval means fix the rotors' turns at every sample time exactly;
    the cubic spline through those turns (not-a-knot) is C2, so its derivative, the
    speed, is a C1 quadratic in each interval whose mean is the logged one, and its second
    derivative, the rotors' acceleration, is continuous. Central differences of the
    means instead put a kink in the acceleration at every sample and lag it: the rotor
    inertia's reaction on the yaw axis then left the largest residual of a fit.

    The logged ``variance`` (N, n) less the profile's own variance as the RK4 step sees
    it is the excess :func:`jitter_term` adds, so that the step's mean square of each
    speed is the logged one. RK4 weighs a function of time by Simpson's rule, which
    gives the profile ``slope^2 dt^2 / 12 + curvature^2 dt^4 / 72`` (the exact average
    has ``/ 180``). Without a variance (None: ESC telemetry, which counts only the mean)
    the excess is zero and the step is the profile's alone.
    """
    from scipy.interpolate import CubicSpline

    dt = np.diff(time)
    h = dt[:, None]
    if instant is not None:
        # speed(s) = mean + s slope + (s^2 - dt^2/12) curvature is A at s = -dt/2 and B
        # at dt/2 for these two.
        start, end = instant[:-1], instant[1:]
        slope, curvature = (end - start) / h, 3.0 * (start + end - 2.0 * mean[:-1]) / h**2
    else:
        turns = np.vstack([np.zeros(mean.shape[1]), np.cumsum(mean[:-1] * h, axis=0)])
        spline = CubicSpline(time, turns, axis=0, bc_type="not-a-knot")
        middle = time[:-1] + 0.5 * dt
        slope, curvature = spline(middle, 2), 0.5 * spline(middle, 3)
    excess = np.zeros_like(slope)
    if variance is not None:
        excess = variance[:-1] - slope**2 * h**2 / 12 - curvature**2 * h**4 / 72
    return np.hstack([mean[:-1], slope, curvature, excess])


#: Compiler flags: -O1 compiles the ~80k-instruction step Jacobian in a third of -O3's
#: time and runs it within 20 % of -O3's speed.
_FLAGS = ("-O1", "-ffp-contract=off", "-shared", "-fPIC")


def _compiled(function: ca.Function, compiled: bool | None) -> ca.Function:
    if compiled is False:
        return function
    built = compile_function(function, flags=_FLAGS)
    if built is None and compiled:
        raise RuntimeError("compiled=True but no C compiler (gcc/cc or $CC) was found")
    return function if built is None else built


def _mapped(function: ca.Function, count: int) -> ca.Function:
    """``function`` over ``count`` segments, on every core: the segments are independent,
    and their step Jacobians are nine tenths of a fit's time."""
    threads = min(os.cpu_count() or 1, count)
    if threads < 2:
        return function.map(count)
    return function.map(count, "thread", threads)


def shooting(
    model: Model,
    log: FlightLog,
    unknowns: Unknowns,
    *,
    samples: int,
    motors: bool,
    compiled: bool | None = None,
) -> Shooting:
    """Build the step Functions for ``log`` cut into segments of ``samples`` samples."""
    n, m = model.n_rotors, len(unknowns)
    entries = fittable_entries(model.parameters)
    q = ca.SX.sym("q", entries.size)
    # The known, never-fitted entries (geometry, gravity, air) stay constants in the C.
    p = ca.SX(ca.DM(model.parameters.values))
    for k, i in enumerate(entries):
        p[int(i)] = q[k]
    step = _step(model, log.dt, motors, q, p)
    x, u = (ca.SX.sym(step.name_in(k), step.sparsity_in(k)) for k in range(2))
    seeds = ca.SX.sym("seeds", entries.size, SEEDS * max(1, -(-m // SEEDS)))
    x_next = step(x, u, q)
    jacobian = ca.Function(
        "step_jacobian",
        [x, u, q, seeds],
        [x_next, ca.densify(ca.jacobian(x_next, x)), ca.densify(ca.jtimes(x_next, q, seeds))],
    )
    directions = (unknowns.matrix * unknowns.scale[None, :])[entries]
    if np.any((unknowns.matrix != 0).sum(axis=0) > (directions != 0).sum(axis=0)):
        raise AssertionError("an unknown drives an entry of p outside fittable_entries")
    seed_values = np.zeros((entries.size, seeds.shape[1]))
    seed_values[:, :m] = directions
    if log.time.size < samples:
        raise ValueError(
            f"{log.source}: {log.time.size} samples are fewer than one segment of {samples}"
        )
    signals, names = log.state, STATE_NAMES
    if motors:
        speeds = log.rotor_speed if log.rotor_speed is not None else np.nan * log.voltage
        signals = np.hstack([signals, speeds])
        names = STATE_NAMES + tuple(f"Omega_{i + 1}" for i in range(n))
    # The wind is never logged: each segment estimates its own (a nuisance like the node).
    signals = np.hstack([signals, np.full((log.time.size, 3), np.nan)])
    names = names + WIND_NAMES
    inputs = (
        log.voltage[:-1]
        if motors
        else speed_profile(
            log.time, log.rotor_speed, log.rotor_speed_variance, log.rotor_speed_instant
        )
    )
    mask = np.isfinite(signals).astype(float)
    count = -(-log.time.size // samples)
    return Shooting(
        motors=motors,
        signal_names=names,
        step=step,
        step_jacobian=jacobian,
        # Bound numpy buffers: converting the (15, 15 K) Jacobians to and from DM element
        # by element took a fifth of a 60 s fit.
        batch_step=BoundFunction(_mapped(_compiled(step, compiled), count)),
        batch_jacobian=BoundFunction(_mapped(_compiled(jacobian, compiled), count)),
        inputs=np.ascontiguousarray(inputs),
        data=np.where(mask > 0, signals, 0.0),
        mask=mask,
        time=log.time,
        samples=samples,
        entries=entries,
        fixed=unknowns.fixed[entries],
        seeds=seed_values,
    )
