"""Write tests/data/rotorpy_hummingbird.csv: a flight that another simulator flew.

    /work/venv-bench/bin/python tests/data/make_rotorpy_log.py

rotorpy 3.0.0 (its own Multirotor, scipy solve_ivp integration, SE3 controller, its own
z-up world and FLU body frames, quaternion [i, j, k, w]) flies its AscTec Hummingbird
(``rotorpy/vehicles/hummingbird_params.py``) along a sum of sines for 12 s. Two effects
rotoropt does not model are switched off in rotorpy's parameters, and said so here:
translational lift ``k_h`` and the vertical induced-inflow drag ``k_z`` (set to 0). Body
drag ``c_D`` and rotor drag ``k_d`` stay on (rotoropt has both, in the same form).

The log is converted to rotoropt's conventions (docs/conventions.md): world z-up -> NED
by ``(x, y, z) -> (x, -y, -z)``, body FLU -> FRD by the same flip ``D = diag(1, -1, -1)``,
so ``R_ned_frd = D R_world_flu D``; ZYX Euler angles from that matrix; body velocity
``D R^T v_world``; rates ``(p, q, r) = (w_x, -w_y, -w_z)``. Rotor speeds are the mean over
each 10 ms interval of rotorpy's 1 ms motor states, as ESC telemetry reports them. The
rotors keep rotorpy's order (r1 front-left ... r4 rear-left), the order of the
hummingbird preset's [[rotors]].
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from rotorpy.controllers.quadrotor_control import SE3Control
from rotorpy.vehicles.hummingbird_params import quad_params
from rotorpy.vehicles.multirotor import Multirotor
from scipy.spatial.transform import Rotation

OUT = Path(__file__).with_name("rotorpy_hummingbird.csv")
DT, LOG_EVERY, DURATION = 0.001, 10, 12.0
D = np.diag([1.0, -1.0, -1.0])

# (axis, amplitude m or rad, frequency Hz) per sine; yaw last.
SINES = {
    0: [(0.4, 0.35), (0.15, 0.9)],
    1: [(0.4, 0.45), (0.12, 1.1)],
    2: [(0.3, 0.25), (0.08, 0.8)],
    3: [(0.5, 0.2), (0.2, 0.7)],
}


def flat(t: float) -> dict:
    out = np.zeros((4, 5))  # value and four derivatives per axis
    for axis, sines in SINES.items():
        for a, f in sines:
            w = 2 * np.pi * f
            ramp = min(t / 2.0, 1.0)  # half the amplitude at 1 s: starts near hover
            out[axis] += ramp * a * np.array(
                [np.sin(w * t), w * np.cos(w * t), -(w**2) * np.sin(w * t),
                 -(w**3) * np.cos(w * t), w**4 * np.sin(w * t)]
            )  # fmt: skip
    return {
        "x": out[:3, 0], "x_dot": out[:3, 1], "x_ddot": out[:3, 2], "x_dddot": out[:3, 3],
        "x_ddddot": out[:3, 4], "yaw": out[3, 0], "yaw_dot": out[3, 1], "yaw_ddot": out[3, 2],
    }  # fmt: skip


def rotoropt_row(state: dict) -> np.ndarray:
    r_flu = Rotation.from_quat(state["q"]).as_matrix()  # body FLU -> world z-up
    r_frd = D @ r_flu @ D  # body FRD -> NED
    psi, theta, phi = Rotation.from_matrix(r_frd).as_euler("ZYX")
    position = D @ state["x"]
    velocity = D @ r_flu.T @ state["v"]
    rates = D @ state["w"]
    return np.concatenate([position, velocity, [phi, theta, psi], rates])


def main() -> None:
    params = dict(quad_params, k_h=0.0, k_z=0.0)
    vehicle = Multirotor(params)
    controller = SE3Control(params)
    state = {
        "x": np.zeros(3), "v": np.zeros(3), "q": np.array([0.0, 0.0, 0.0, 1.0]),
        "w": np.zeros(3), "wind": np.zeros(3), "rotor_speeds": np.full(4, 1788.53),
    }  # fmt: skip
    steps = int(round(DURATION / DT))
    rows, speeds = [], []
    for k in range(steps + 1):
        t = k * DT
        if k % LOG_EVERY == 0:
            rows.append(rotoropt_row(state))
        speeds.append(state["rotor_speeds"].copy())
        if k == steps:
            break
        if k % 5 == 0:  # the controller at 200 Hz
            control = controller.update(t, state, flat(t))
        state = vehicle.step(state, control, DT)
    speeds = np.array(speeds)
    # The mean over each 10 ms interval of the 1 ms samples (trapezoid on the 11 points).
    blocks = [
        np.trapezoid(speeds[i : i + LOG_EVERY + 1], dx=DT, axis=0) / (LOG_EVERY * DT)
        for i in range(0, len(speeds) - LOG_EVERY, LOG_EVERY)
    ]
    blocks.append(speeds[-1])
    time = np.arange(len(rows)) * DT * LOG_EVERY
    data = np.column_stack([time, np.array(rows), np.array(blocks)])
    names = ["time", "x", "y", "z", "u", "v", "w", "phi", "theta", "psi", "p", "q", "r"]
    names += [f"Omega_{i + 1}" for i in range(4)]
    np.savetxt(OUT, data, delimiter=",", header=",".join(names), comments="", fmt="%.9g")
    print(f"wrote {OUT} ({len(rows)} rows)")


if __name__ == "__main__":
    main()
