"""Many vehicles stepped together: rotoropt's mapped step against rotorpy's batched simulator.

``batched(quick, peers_here) -> rows`` (the row format of :mod:`benchmarks.speed`);
rotorpy's ``BatchedMultirotor`` rows need rotorpy and torch (CPU build).
"""

from __future__ import annotations

from collections.abc import Callable, Collection

import numpy as np

import rotoropt
from rotoropt.codegen import BoundFunction

from . import peers
from .speed import OPEN_LOOP_DT, VEHICLE, _row, _vehicle, measure

__all__ = ["batched"]


def batched(*, quick: bool = False, peers_here: Collection[str] = ()) -> list[dict]:
    """Vehicle-steps per second for 1, 100, 1,000, 10,000 vehicles (quick: 1 and 10)."""
    runs = 3 if quick else 5
    counts = (1, 10) if quick else (1, 100, 1000, 10000)
    work = 2000 if quick else 20000  # vehicle-steps per repeat, at most 200 steps
    vehicle = _vehicle()
    model = rotoropt.Model(vehicle)
    omega = rotoropt.analysis.hover_rotor_speeds(model)
    step = rotoropt.model.explicit_rk_step(model.dynamics, OPEN_LOOP_DT)
    rows = []
    torch_ok = {"rotorpy", "torch"} <= set(peers_here)
    for n in counts:
        steps = max(5, min(200, work // n))
        what = f"{n} x {VEHICLE}, RK4 dt = {OPEN_LOOP_DT * 1e3:g} ms"
        mapped = step.map(n, "thread", 2)
        x0 = np.zeros((12, n))
        u = np.tile(omega[:, None], (1, n))

        def ours(mapped=mapped, x0=x0, u=u, steps=steps, n=n) -> int:
            x = x0
            for _ in range(steps):
                x = mapped(x, u)
            return steps * n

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
            ("rotoropt, Function.map (2 threads)", ours),
            ("rotoropt, Function.map (2 threads) + bound buffers", ours_bound),
            ("rotoropt, mapaccum mapped (2 threads) + bound buffers", ours_whole),
        ):
            rows.append(_row(what, label, "vehicle-steps/s", measure(block, runs=runs), group=n))
        if torch_ok:
            rows.append(
                _row(
                    what,
                    "rotorpy BatchedMultirotor (torch CPU, rk4)",
                    "vehicle-steps/s",
                    measure(_rotorpy_batched(vehicle, omega, n, steps), runs=runs),
                    group=n,
                    peer=True,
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
