"""Side-by-side speed: rotoropt against multirotor 0.5.0 and rotorpy 3.0.0, same run, same vehicle.

Every section returns a list of rows ``{"what", "tool", "unit", "median", "q1", "q3",
"runs", "group", "peer"}``; :func:`benchmarks.report.speed_table` turns them into
``docs/benchmarks.md``. A figure is the median over ``runs`` repeats, with the
interquartile range; rates are "per second" (higher is better). ``peers_here`` is the set
of peer packages that imported (``multirotor``, ``rotorpy``, ``torch``); rows of a missing
peer are left out. ``quick`` runs tiny sizes, to check that the code runs.
"""

from __future__ import annotations

import tempfile
import time
from collections.abc import Callable, Collection
from pathlib import Path

import casadi as ca
import numpy as np

import rotoropt
from rotoropt.codegen import DEFAULT_FLAGS, compile_function

from . import peers
from .report import summary

__all__ = [
    "OPEN_LOOP_DT",
    "QUICK_FLAGS",
    "closed_loop_peers",
    "compiled_step",
    "measure",
    "open_loop",
]

OPEN_LOOP_DT = 1e-3
"""Step of every open-loop and closed-loop run (s)."""
VEHICLE = "hummingbird"
"""The vehicle all three tools step (a quadrotor, so rotorpy can take it); drag off."""
QUICK_FLAGS = ("-O0", "-shared", "-fPIC")
"""gcc flags of a quick run, which checks that the code runs: a fraction of -O3's compile time."""


def measure(block: Callable[[], int], *, runs: int) -> dict:
    """Run ``block`` (returning how many items it did) ``runs`` times; items per second."""
    block()  # warm-up: JIT (numba), first-call allocations, CasADi's lazy setup
    rates = []
    for _ in range(runs):
        start = time.perf_counter()
        items = block()
        rates.append(items / (time.perf_counter() - start))
    return summary(rates)


def _row(what, tool, unit, stats, *, group="", peer=False) -> dict:
    """A table row; ``group``: the rows a rotoropt row is compared with (same group)."""
    return {"what": what, "tool": tool, "unit": unit, **stats, "group": group, "peer": peer}


def _vehicle() -> rotoropt.Vehicle:
    return rotoropt.load_vehicle(VEHICLE).replace(aero=rotoropt.vehicle.Aero())


def compiled_step(step: ca.Function, directory: Path, *, quick: bool = False) -> ca.Function:
    """``step`` through rotoropt's C code generation and gcc (its flags; -O0 when quick)."""
    compiled = compile_function(
        step, directory=directory, flags=QUICK_FLAGS if quick else DEFAULT_FLAGS
    )
    if compiled is None:
        raise RuntimeError("no C compiler (gcc/cc or $CC): the compiled rows cannot be measured")
    return compiled


def _buffer_loop(step: ca.Function, x0: np.ndarray, u: np.ndarray, steps: int) -> Callable:
    x = x0.copy()
    out = np.zeros_like(x)
    buffer, trigger = step.buffer()
    buffer.set_arg(0, memoryview(x))
    buffer.set_arg(1, memoryview(u))
    buffer.set_res(0, memoryview(out))

    def block(keep=(buffer, u, x0)) -> int:
        # `keep` holds the buffer and the arrays its pointers refer to alive.
        x[:] = x0
        for _ in range(steps):
            trigger()
            x[:] = out
        return steps

    return block


def open_loop(*, quick: bool = False, peers_here: Collection[str] = ()) -> list[dict]:
    """Open-loop dynamics steps per second (rotor speeds held, ideal actuators)."""
    runs = 3 if quick else 7
    steps = 50 if quick else 2000
    vehicle = _vehicle()
    model = rotoropt.Model(vehicle)
    omega = rotoropt.analysis.hover_rotor_speeds(model) * np.array([1.001, 0.999, 1.0005, 0.9995])
    x0 = np.zeros(12)
    x0[2] = -1.0
    step = rotoropt.model.explicit_rk_step(model.dynamics, OPEN_LOOP_DT)
    what = f"{VEHICLE}, RK4 dt = {OPEN_LOOP_DT * 1e3:g} ms"
    peer_what = what.replace("RK4", "own stepper")
    rows = []

    def per_call() -> int:
        x = x0
        for _ in range(steps):
            x = step(x, omega)
        return steps

    long = 100 * steps
    accumulated = step.mapaccum("run", long)
    u_all = np.tile(omega[:, None], (1, long))

    def mapaccum() -> int:
        accumulated(x0, u_all)
        return long

    blocks = [
        ("rotoropt, per call", per_call),
        ("rotoropt, Function.buffer", _buffer_loop(step, x0, omega.copy(), steps)),
        ("rotoropt, mapaccum", mapaccum),
    ]
    with tempfile.TemporaryDirectory() as tmp:
        compiled = compiled_step(step, Path(tmp), quick=quick)
        compiled_run = compiled.mapaccum("run", long)

        def compiled_mapaccum() -> int:
            compiled_run(x0, u_all)
            return long

        blocks += [
            ("rotoropt, compiled C + buffer", _buffer_loop(compiled, x0, omega.copy(), 10 * steps)),
            ("rotoropt, compiled C + mapaccum", compiled_mapaccum),
        ]
        for tool, block in blocks:
            rows.append(_row(what, tool, "steps/s", measure(block, runs=runs)))

    if "multirotor" in peers_here:
        mr = peers.multirotor_vehicle(vehicle, dt=OPEN_LOOP_DT)
        x_mr = peers.to_multirotor_state(x0)

        def multirotor_block() -> int:
            mr.state = x_mr.copy()
            for _ in range(steps):
                mr.step_speeds(omega)
            return steps

        rows.append(
            _row(
                peer_what,
                "multirotor (odeint)",
                "steps/s",
                measure(multirotor_block, runs=runs),
                peer=True,
            )
        )
    if "rotorpy" in peers_here:
        rp = peers.rotorpy_vehicle(vehicle, method="RK45", rtol=None)
        control = {"cmd_motor_speeds": omega}

        def rotorpy_block() -> int:
            state = peers.to_rotorpy_state(x0, omega)
            for _ in range(steps):
                state = rp.step(state, control, OPEN_LOOP_DT)
            return steps

        rows.append(
            _row(
                peer_what,
                "rotorpy (solve_ivp RK45, its default)",
                "steps/s",
                measure(rotorpy_block, runs=runs),
                peer=True,
            )
        )
    return rows


def closed_loop_peers(*, quick: bool = False) -> list[dict]:
    """Hover hold with each peer's own controller, steps per second, with/without motor lag.

    Needs both peers (``multirotor`` and ``rotorpy``); rotoropt's own closed loop is
    :mod:`benchmarks.closed_loop`.
    """
    from multirotor.controller import Controller
    from rotorpy.controllers.quadrotor_control import SE3Control

    runs = 3 if quick else 5
    steps = 50 if quick else 2000
    vehicle = _vehicle()
    model = rotoropt.Model(vehicle)
    hover = rotoropt.analysis.hover_rotor_speeds(model)
    rows = []
    what = f"{VEHICLE} hover hold, dt = {OPEN_LOOP_DT * 1e3:g} ms"

    # Speed signal -> volts, scaled so the hover speed signal holds hover (multirotor's map).
    x_hover = np.zeros(12)
    _, _, _, torque = model.wrench(x_hover, hover, np.zeros(3))
    volts = float(np.mean(np.asarray(model.hold_voltage(hover, torque))))
    for motors in (False, True):
        sim = peers.multirotor_vehicle(
            vehicle, dt=OPEN_LOOP_DT, motors=motors, speed_voltage_scaling=volts / hover[0]
        )
        ctrl = Controller.make_for(sim)

        def multirotor_block(sim=sim, ctrl=ctrl) -> int:
            sim.reset()
            ctrl.reset()
            for _ in range(steps):
                action = ctrl.step(np.zeros(4))
                sim.step_speeds(sim.allocate_control(action[0], action[1:]))
            return steps

        rows.append(
            _row(
                what + (", motors" if motors else ", ideal rotors"),
                "multirotor (Controller.make_for)",
                "steps/s",
                measure(multirotor_block, runs=runs),
                peer=True,
            )
        )

    params = peers.rotorpy_params(vehicle)
    rp = peers.rotorpy_vehicle(vehicle, method="RK45", rtol=None)
    se3 = SE3Control(params)
    flat = {k: np.zeros(3) for k in ("x", "x_dot", "x_ddot", "x_dddot", "x_ddddot")}
    flat.update(yaw=0.0, yaw_dot=0.0)
    for motors in (False, True):

        def rotorpy_block(motors=motors) -> int:
            state = peers.to_rotorpy_state(np.zeros(12), hover)
            for k in range(steps):
                command = se3.update(k * OPEN_LOOP_DT, state, flat)
                if not motors:
                    # Rotors at the commanded speed at once: rotorpy's lag term is zero.
                    state["rotor_speeds"] = np.clip(command["cmd_motor_speeds"], 0, None)
                state = rp.step(state, command, OPEN_LOOP_DT)
            return steps

        rows.append(
            _row(
                what + (", motors (tau_m lag)" if motors else ", ideal rotors"),
                "rotorpy (SE3Control)",
                "steps/s",
                measure(rotorpy_block, runs=runs),
                peer=True,
            )
        )
    return rows
