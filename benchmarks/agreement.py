"""Physical agreement with the peers: hover speeds and 2 s open-loop trajectories.

The peers model no rotor inertia, so rotoropt's side is ``Model(vehicle, rotor_inertia=False)``.

Every case starts from the same state (nonzero velocities, attitude and body
rates, far from gimbal lock) and holds the same constant rotor speeds (a small
differential pattern about hover, so the vehicle translates and tumbles slowly).
rotoropt's side is integrated with cvodes at ``rtol = atol = 1e-12``; the peer
side with its own integrator at its finest setting, and, for multirotor, also
its public state derivative integrated at tight tolerance (its own stepper
rounds the state to 4 decimals, see ``docs/peers.md``). States are compared
after conversion to rotoropt's frames, every 10 ms.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.integrate import solve_ivp

import rotoropt

from . import peers

__all__ = [
    "DURATION",
    "INITIAL_STATE",
    "SAMPLE",
    "Agreement",
    "hover_speeds",
    "multirotor_trajectory",
    "rotoropt_trajectory",
    "rotorpy_trajectory",
    "rounded_rk4_trajectory",
    "run_all",
    "trajectory_difference",
]

DURATION = 2.0
"""Length of every compared run (s)."""
SAMPLE = 0.01
"""Comparison interval (s)."""
INITIAL_STATE = np.array([0.3, -0.2, -1.0, 1.0, -0.5, 0.3, 0.2, -0.3, 0.7, 0.4, -0.3, 0.5])
"""NED position (m), FRD body velocity (m/s), roll/pitch/yaw (rad), body rates (rad/s)."""


def rotor_pattern(model: rotoropt.Model, *, spread: float = 2e-3) -> np.ndarray:
    """Constant rotor speeds (n,), rad/s: hover times ``1 + spread * pattern``.

    The pattern ``cos(1.3 i + 0.4)`` has no symmetry, so every moment axis is
    driven; ``spread`` is small enough that the vehicle stays far from gimbal lock
    for :data:`DURATION`.
    """
    i = np.arange(model.n_rotors)
    return rotoropt.analysis.hover_rotor_speeds(model) * (1 + spread * np.cos(1.3 * i + 0.4))


def _times() -> np.ndarray:
    return np.arange(int(round(DURATION / SAMPLE)) + 1) * SAMPLE


def rotoropt_trajectory(model: rotoropt.Model, x0, omega) -> np.ndarray:
    """(N + 1, 12) states every :data:`SAMPLE` s, cvodes at 1e-12."""
    step = rotoropt.model.cvodes_step(model.dynamics_wind, SAMPLE)
    states = [np.asarray(x0, dtype=float)]
    wind = np.zeros(3)
    for _ in range(len(_times()) - 1):
        states.append(np.asarray(step(states[-1], omega, wind), dtype=float).ravel())
    return np.array(states)


def rotorpy_trajectory(vehicle: rotoropt.Vehicle, x0, omega, *, aero: bool) -> np.ndarray:
    """(N + 1, 12) rotoropt-frame states from rotorpy's ``Multirotor.step`` (DOP853, 1e-12).

    The rotors start at the commanded speeds, so rotorpy's motor lag
    ``(cmd - Omega) / tau_m`` is zero throughout.
    """
    sim = peers.rotorpy_vehicle(vehicle, aero=aero)
    state = peers.to_rotorpy_state(x0, omega)
    control = {"cmd_motor_speeds": np.asarray(omega, dtype=float)}
    states = [peers.from_rotorpy_state(state)]
    for _ in range(len(_times()) - 1):
        state = sim.step(state, control, SAMPLE)
        states.append(peers.from_rotorpy_state(state))
    return np.array(states)


def multirotor_trajectory(
    vehicle: rotoropt.Vehicle, x0, omega, *, own_stepper: bool, dt: float = 1e-3
) -> np.ndarray:
    """(N + 1, 12) rotoropt-frame states from multirotor, rotors at constant speed.

    ``own_stepper=False`` integrates multirotor's public ``dxdt_speeds`` with
    scipy's DOP853 at 1e-12 (``SimulationParams.dt = 1e-12`` so that its
    derivative rounding, to ``1 - log10(dt)`` decimals, is below 1e-12).
    ``own_stepper=True`` uses ``Multirotor.step_speeds`` at step ``dt`` (odeint at
    rtol = atol = 1e-4, state rounded to 4 decimals every step).
    """
    times = _times()
    x_mr = peers.to_multirotor_state(x0)
    if not own_stepper:
        sim = peers.multirotor_vehicle(vehicle, dt=1e-12)
        sol = solve_ivp(
            lambda t, s: sim.dxdt_speeds(t, s, omega),
            (0.0, DURATION),
            x_mr,
            method="DOP853",
            t_eval=times,
            rtol=1e-12,
            atol=1e-12,
        )
        return np.array([peers.from_multirotor_state(s) for s in sol.y.T])
    sim = peers.multirotor_vehicle(vehicle, dt=dt)
    sim.state = x_mr.copy()
    per_sample = int(round(SAMPLE / dt))
    states = [peers.from_multirotor_state(sim.state)]
    for _ in range(len(times) - 1):
        for _ in range(per_sample):
            sim.step_speeds(np.asarray(omega, dtype=float))
        states.append(peers.from_multirotor_state(sim.state))
    return np.array(states)


def rounded_rk4_trajectory(
    model: rotoropt.Model, x0, omega, *, dt: float, decimals: int = 4
) -> np.ndarray:
    """rotoropt's RK4 at step ``dt`` with the state rounded to ``decimals`` after every step.

    Reproduces, with rotoropt's physics, what multirotor's ``step_speeds`` does to its
    state (``np.around(state, 4)``), to show that rounding explains its error.
    """
    step = rotoropt.model.explicit_rk_step(model.dynamics, dt)
    per_sample = int(round(SAMPLE / dt))
    x = np.asarray(x0, dtype=float)
    states = [x]
    for _ in range(len(_times()) - 1):
        for _ in range(per_sample):
            x = np.round(np.asarray(step(x, omega), dtype=float).ravel(), decimals)
        states.append(x)
    return np.array(states)


@dataclass(frozen=True)
class Agreement:
    """Largest differences between two trajectories over the run."""

    position: float
    """max |r_a - r_b| (m)."""
    attitude: float
    """max angle of R_a^T R_b (rad)."""
    velocity: float
    """max |v_a - v_b| (m/s), body axes."""
    rates: float
    """max |omega_a - omega_b| (rad/s)."""
    max_pitch: float
    """largest |theta| reached (rad), to show the run stays away from gimbal lock."""
    travel: float
    """distance from the start at the end (m), for scale."""


def trajectory_difference(ours: np.ndarray, theirs: np.ndarray) -> Agreement:
    """Compare two (N + 1, 12) rotoropt-frame trajectories."""
    return Agreement(
        position=float(np.max(np.linalg.norm(ours[:, 0:3] - theirs[:, 0:3], axis=1))),
        attitude=max(
            peers.attitude_difference(a, b)
            for a, b in zip(ours[:, 6:9], theirs[:, 6:9], strict=True)
        ),
        velocity=float(np.max(np.linalg.norm(ours[:, 3:6] - theirs[:, 3:6], axis=1))),
        rates=float(np.max(np.linalg.norm(ours[:, 9:12] - theirs[:, 9:12], axis=1))),
        max_pitch=float(np.max(np.abs(ours[:, 7]))),
        travel=float(np.linalg.norm(ours[-1, 0:3] - ours[0, 0:3])),
    )


def hover_speeds(vehicle: rotoropt.Vehicle, peer: str) -> tuple[np.ndarray, np.ndarray]:
    """(rotoropt, peer) hover rotor speeds (n,), rad/s, each from the tool's own allocation.

    rotorpy: its ``SE3Control`` asked to hold the current position, level, at rest.
    multirotor: ``Multirotor.allocate_control(weight, zero moments)``.
    """
    ours = rotoropt.analysis.hover_rotor_speeds(rotoropt.Model(vehicle, rotor_inertia=False))
    if peer == "rotorpy":
        from rotorpy.controllers.quadrotor_control import SE3Control

        control = SE3Control(peers.rotorpy_params(vehicle))
        state = peers.to_rotorpy_state(np.zeros(12), ours)
        flat = {
            "x": np.zeros(3),
            "x_dot": np.zeros(3),
            "x_ddot": np.zeros(3),
            "x_dddot": np.zeros(3),
            "x_ddddot": np.zeros(3),
            "yaw": 0.0,
            "yaw_dot": 0.0,
        }
        theirs = control.update(0.0, state, flat)["cmd_motor_speeds"]
    elif peer == "multirotor":
        sim = peers.multirotor_vehicle(vehicle, dt=1e-3)
        theirs = sim.allocate_control(sim.weight, np.zeros(3))
    else:
        raise ValueError(f"peer = {peer!r}: expected 'rotorpy' or 'multirotor'")
    return ours, np.asarray(theirs, dtype=float)


CASES = (
    ("crazyflie", "rotorpy", "aero off"),
    ("hummingbird", "rotorpy", "aero off"),
    ("hummingbird", "rotorpy", "drag matched"),
    ("tarot-t18", "multirotor", "dxdt_speeds, DOP853 1e-12"),
    ("tarot-t18", "multirotor", "own step_speeds, dt 1 ms"),
    ("tarot-t18", "multirotor", "own step_speeds, dt 10 ms"),
)
"""(preset, peer, how) for every compared run."""


def run_case(preset: str, peer: str, how: str) -> tuple[Agreement, np.ndarray, np.ndarray]:
    """One row of :data:`CASES`: the agreement and both hover-speed vectors."""
    vehicle = peers.as_peers_model_it(rotoropt.load_vehicle(preset))
    if how == "aero off" or peer == "multirotor":
        # multirotor has no drag model; the T18 preset has none either.
        vehicle = vehicle.replace(aero=rotoropt.vehicle.Aero())
    model = rotoropt.Model(vehicle, rotor_inertia=False)
    omega = rotor_pattern(model)
    ours = rotoropt_trajectory(model, INITIAL_STATE, omega)
    if peer == "rotorpy":
        theirs = rotorpy_trajectory(vehicle, INITIAL_STATE, omega, aero=how != "aero off")
    elif how.startswith("dxdt"):
        theirs = multirotor_trajectory(vehicle, INITIAL_STATE, omega, own_stepper=False)
    else:
        dt = 1e-3 if "1 ms" in how else 1e-2
        theirs = multirotor_trajectory(vehicle, INITIAL_STATE, omega, own_stepper=True, dt=dt)
    hover_ours, hover_theirs = hover_speeds(vehicle, peer)
    return trajectory_difference(ours, theirs), hover_ours, hover_theirs


def run_all() -> list[dict]:
    """Every case of :data:`CASES` as a dict (for ``docs/benchmarks.md``)."""
    rows = []
    for preset, peer, how in CASES:
        agreement, hover_ours, hover_theirs = run_case(preset, peer, how)
        rows.append(
            {
                "vehicle": preset,
                "peer": peer,
                "how": how,
                "hover_rotoropt": float(np.mean(hover_ours)),
                "hover_rel_diff": float(np.max(np.abs(hover_theirs / hover_ours - 1))),
                **agreement.__dict__,
            }
        )
    return rows
