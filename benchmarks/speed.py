"""Side-by-side speed: rotoropt against multirotor 0.5.0 and rotorpy 3.0.0, same run, same vehicle.

Every section returns a list of rows ``{"section", "what", "tool", "unit", "median",
"q1", "q3", "runs", "peer_ratio"...}``; :mod:`benchmarks.run` turns them into
``docs/benchmarks.md``. A figure is the median over ``runs`` repeats, with the
interquartile range; rates are "per second" (higher is better), times in seconds.
"""

from __future__ import annotations

import importlib.util
import subprocess
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import casadi as ca
import numpy as np

import rotoropt
from rotoropt._fast_call import BoundFunction

from . import peers

__all__ = [
    "OPEN_LOOP_DT",
    "batched",
    "closed_loop_peers",
    "compiled_step",
    "measure",
    "open_loop",
    "trim_linearise",
]

OPEN_LOOP_DT = 1e-3
"""Step of every open-loop and closed-loop run (s)."""
VEHICLE = "hummingbird"
"""The vehicle all three tools step (a quadrotor, so rotorpy can take it); drag off."""


def measure(block: Callable[[], int], *, runs: int) -> dict:
    """Run ``block`` (returning how many items it did) ``runs`` times; items per second."""
    block()  # warm-up: JIT (numba), first-call allocations, CasADi's lazy setup
    rates = []
    for _ in range(runs):
        start = time.perf_counter()
        items = block()
        rates.append(items / (time.perf_counter() - start))
    q1, median, q3 = np.percentile(rates, [25, 50, 75])
    return {
        "median": median,
        "q1": q1,
        "q3": q3,
        "min": min(rates),
        "max": max(rates),
        "runs": runs,
    }


def _row(section, what, tool, unit, stats, **extra) -> dict:
    return {"section": section, "what": what, "tool": tool, "unit": unit, **stats, **extra}


def _vehicle() -> rotoropt.Vehicle:
    return rotoropt.load_vehicle(VEHICLE).replace(aero=rotoropt.Aero())


def compiled_step(step: ca.Function, directory: Path) -> ca.Function:
    """``step`` through CasADi C code generation, compiled with ``gcc -O2``, loaded back."""
    try:
        from rotoropt import _codegen  # the C export (issue 7), when it exists
    except ImportError:
        _codegen = None
    if _codegen is not None and hasattr(_codegen, "compile_function"):
        return _codegen.compile_function(step, directory=directory)
    generator = ca.CodeGenerator(f"{step.name()}.c")
    generator.add(step)
    source = directory / f"{step.name()}.c"
    generator.generate(f"{directory}/")  # the prefix is a directory: nothing lands in the cwd
    target = directory / f"{step.name()}.so"
    subprocess.run(["gcc", "-O2", "-fPIC", "-shared", str(source), "-o", str(target)], check=True)
    return ca.external(step.name(), str(target))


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


def open_loop(*, quick: bool = False) -> list[dict]:
    """Open-loop dynamics steps per second (rotor speeds held, ideal actuators)."""
    runs = 3 if quick else 7
    steps = 200 if quick else 2000
    vehicle = _vehicle()
    model = rotoropt.Model(vehicle)
    omega = rotoropt.hover_rotor_speeds(model) * np.array([1.001, 0.999, 1.0005, 0.9995])
    x0 = np.zeros(12)
    x0[2] = -1.0
    step = rotoropt.explicit_rk_step(model.dynamics, OPEN_LOOP_DT)
    what = f"{VEHICLE}, RK4 dt = {OPEN_LOOP_DT * 1e3:g} ms"
    rows = []

    def per_call() -> int:
        x = x0
        for _ in range(steps):
            x = step(x, omega)
        return steps

    rows.append(_row("open", what, "rotoropt, per call", "steps/s", measure(per_call, runs=runs)))
    rows.append(
        _row(
            "open",
            what,
            "rotoropt, Function.buffer",
            "steps/s",
            measure(_buffer_loop(step, x0, omega.copy(), steps), runs=runs),
        )
    )
    long = 100 * steps
    accumulated = step.mapaccum("run", long)
    u_all = np.tile(omega[:, None], (1, long))

    def mapaccum() -> int:
        accumulated(x0, u_all)
        return long

    rows.append(_row("open", what, "rotoropt, mapaccum", "steps/s", measure(mapaccum, runs=runs)))
    with tempfile.TemporaryDirectory() as tmp:
        compiled = compiled_step(step, Path(tmp))
        rows.append(
            _row(
                "open",
                what,
                "rotoropt, compiled C + buffer",
                "steps/s",
                measure(_buffer_loop(compiled, x0, omega.copy(), 10 * steps), runs=runs),
            )
        )
        compiled_run = compiled.mapaccum("run", long)

        def compiled_mapaccum() -> int:
            compiled_run(x0, u_all)
            return long

        rows.append(
            _row(
                "open",
                what,
                "rotoropt, compiled C + mapaccum",
                "steps/s",
                measure(compiled_mapaccum, runs=runs),
            )
        )

    mr = peers.multirotor_vehicle(vehicle, dt=OPEN_LOOP_DT)
    x_mr = peers.to_multirotor_state(x0)

    def multirotor_block() -> int:
        mr.state = x_mr.copy()
        for _ in range(steps):
            mr.step_speeds(omega)
        return steps

    rows.append(
        _row(
            "open",
            what.replace("RK4", "own stepper"),
            "multirotor (odeint)",
            "steps/s",
            measure(multirotor_block, runs=runs),
        )
    )
    rp = peers.rotorpy_vehicle(vehicle, method="RK45", rtol=None)
    control = {"cmd_motor_speeds": omega}

    def rotorpy_block() -> int:
        state = peers.to_rotorpy_state(x0, omega)
        for _ in range(steps):
            state = rp.step(state, control, OPEN_LOOP_DT)
        return steps

    rows.append(
        _row(
            "open",
            what.replace("RK4", "own stepper"),
            "rotorpy (solve_ivp RK45, its default)",
            "steps/s",
            measure(rotorpy_block, runs=runs),
        )
    )
    return rows


def closed_loop_peers(*, quick: bool = False) -> list[dict]:
    """Hover hold with each peer's own controller, steps per second, with/without motor lag."""
    runs = 3 if quick else 5
    steps = 200 if quick else 2000
    vehicle = _vehicle()
    model = rotoropt.Model(vehicle)
    hover = rotoropt.hover_rotor_speeds(model)
    rows = []
    what = f"{VEHICLE} hover hold, dt = {OPEN_LOOP_DT * 1e3:g} ms"

    from multirotor.controller import Controller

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
                "closed",
                what + (", motors" if motors else ", ideal rotors"),
                "multirotor (Controller.make_for)",
                "steps/s",
                measure(multirotor_block, runs=runs),
            )
        )

    from rotorpy.controllers.quadrotor_control import SE3Control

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
                "closed",
                what + (", motors (tau_m lag)" if motors else ", ideal rotors"),
                "rotorpy (SE3Control)",
                "steps/s",
                measure(rotorpy_block, runs=runs),
            )
        )
    return rows


def batched(*, quick: bool = False) -> list[dict]:
    """Vehicle-steps per second for 1, 100, 1,000, 10,000 vehicles stepped together."""
    runs = 3 if quick else 5
    counts = (1, 100, 1000) if quick else (1, 100, 1000, 10000)
    vehicle = _vehicle()
    model = rotoropt.Model(vehicle)
    omega = rotoropt.hover_rotor_speeds(model)
    step = rotoropt.explicit_rk_step(model.dynamics, OPEN_LOOP_DT)
    rows = []
    torch_ok = importlib.util.find_spec("torch") is not None
    for n in counts:
        steps = max(5, min(200, 20000 // n))
        what = f"{n} x {VEHICLE}, RK4 dt = {OPEN_LOOP_DT * 1e3:g} ms"
        mapped = step.map(n, "thread", 2)
        x0 = np.zeros((12, n))
        u = np.tile(omega[:, None], (1, n))

        def ours(mapped=mapped, x0=x0, u=u, steps=steps, n=n) -> int:
            x = x0
            for _ in range(steps):
                x = mapped(x, u)
            return steps * n

        rows.append(
            _row(
                "batch",
                what,
                "rotoropt, Function.map (2 threads)",
                "vehicle-steps/s",
                measure(ours, runs=runs),
                vehicles=n,
            )
        )
        # The same map, called through bound numpy buffers (no DM conversion per call).
        bound = BoundFunction(mapped)

        def ours_bound(bound=bound, x0=x0, u=u, steps=steps, n=n) -> int:
            x = x0
            for _ in range(steps):
                x = bound(x, u)[0]
            return steps * n

        # Every step of every vehicle in one call: the steps mapaccum'd, mapped over the
        # vehicles (what fly_batch does with the closed loop).
        whole = BoundFunction(step.mapaccum("run", steps).map(n, "thread", 2))

        u_steps = np.repeat(u, steps, axis=1)  # flight-major: each vehicle's steps together

        def ours_whole(whole=whole, x0=x0, u_steps=u_steps, steps=steps, n=n) -> int:
            whole(x0, u_steps)
            return steps * n

        for label, block in (
            ("rotoropt, Function.map (2 threads) + bound buffers", ours_bound),
            ("rotoropt, mapaccum mapped (2 threads) + bound buffers", ours_whole),
        ):
            rows.append(
                _row("batch", what, label, "vehicle-steps/s", measure(block, runs=runs), vehicles=n)
            )
        if torch_ok:
            rows.append(
                _row(
                    "batch",
                    what,
                    "rotorpy BatchedMultirotor (torch CPU, rk4)",
                    "vehicle-steps/s",
                    measure(_rotorpy_batched(vehicle, omega, n, steps), runs=runs),
                    vehicles=n,
                )
            )
    if not torch_ok:
        rows.append(
            _row(
                "batch",
                "rotorpy batched",
                "rotorpy BatchedMultirotor",
                "vehicle-steps/s",
                {"median": float("nan"), "runs": 0},
                note="not run: torch is not installed",
            )
        )
    return rows


def _rotorpy_batched(vehicle, omega, n, steps) -> Callable[[], int]:
    import torch
    from rotorpy.vehicles.multirotor import BatchedMultirotor, BatchedMultirotorParams

    device = torch.device("cpu")
    params = BatchedMultirotorParams([peers.rotorpy_params(vehicle)] * n, n, device)
    start = peers.to_rotorpy_state(np.zeros(12), omega)
    states = {
        k: torch.tensor(np.tile(v, (n, 1)), dtype=torch.float64, device=device)
        for k, v in start.items()
    }
    sim = BatchedMultirotor(params, n, states, device, aero=False, integrator="rk4")
    control = {"cmd_motor_speeds": torch.tensor(np.tile(omega, (n, 1)), dtype=torch.float64)}

    def block() -> int:
        state = {k: v.clone() for k, v in states.items()}
        for _ in range(steps):
            state = sim.step(state, control, OPEN_LOOP_DT)
        return steps * n

    return block


def trim_linearise(*, quick: bool = False) -> list[dict]:
    """Hover trim + linearisation time: rotoropt.trim/linearize vs python-control's.

    python-control works on the same model: a ``NonlinearIOSystem`` whose update
    function evaluates ``Model.dynamics``; ``find_operating_point`` solves for the
    rotor speeds with the state fixed at hover, ``linearize`` differentiates it
    numerically. Rows are operations per second.
    """
    import control

    runs = 3 if quick else 7
    repeats = 3 if quick else 10
    vehicle = _vehicle()
    model = rotoropt.Model(vehicle)
    n = model.n_rotors
    rows = []

    def ours() -> int:
        for _ in range(repeats):
            rotoropt.linearize(model, rotoropt.trim(model))
        return repeats

    rows.append(
        _row(
            "trim",
            f"{VEHICLE} hover trim + linearisation",
            "rotoropt.trim + linearize",
            "per s",
            measure(ours, runs=runs),
        )
    )
    trimmer = rotoropt.Trimmer(model)

    def ours_reused() -> int:
        for _ in range(repeats):
            rotoropt.linearize(model, rotoropt.trim(trimmer))
        return repeats

    rows.append(
        _row(
            "trim",
            f"{VEHICLE} hover trim + linearisation",
            "rotoropt.trim (Trimmer built once) + linearize",
            "per s",
            measure(ours_reused, runs=runs),
        )
    )
    system = control.NonlinearIOSystem(
        lambda t, x, u, params: np.asarray(model.dynamics(x, u), dtype=float).ravel(),
        None,
        inputs=n,
        states=12,
        outputs=12,
        name=VEHICLE,
    )
    guess = 1.1 * rotoropt.hover_rotor_speeds(model)

    def theirs() -> int:
        for _ in range(repeats):
            # Hover: every state fixed; the non-trivial derivatives w, p, q, r held at zero.
            point = control.find_operating_point(
                system,
                np.zeros(12),
                guess,
                state_indices=list(range(12)),
                deriv_indices=[5, 9, 10, 11],
                return_result=True,
            )
            if not point.result.success:
                raise RuntimeError(f"python-control found no hover trim: {point.result.message}")
            system.linearize(point.states, point.inputs)
        return repeats

    rows.append(
        _row(
            "trim",
            f"{VEHICLE} hover trim + linearisation",
            "python-control find_operating_point + linearize",
            "per s",
            measure(theirs, runs=runs),
        )
    )
    return rows
