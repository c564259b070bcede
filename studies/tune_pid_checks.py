"""Held-out checks of the tune_pid study: flights none of which is in the tuning objective,
default against tuned gains, with a verdict (tuned at most 10 % worse) and, where it fails,
its cause measured by putting each loop group of the tuned gains back to the defaults.

Used by ``studies/tune_pid.py`` (``off_objective``); see docs/tuning.md, "Held-out checks".
"""

from __future__ import annotations

import numpy as np

import rotoropt

CENTER = (0.0, 0.0, -1.0)
# Held-out checks: a tuned flight may be at most this much worse than the default one.
WORSE = 1.10


def checks(name: str, scale: float) -> list[tuple]:
    """``(label, vehicle, reference, duration, disturbances, steady_after, judged)``
    off-objective flights, none of them in the objective; ``judged`` is the figure the
    held-out verdict compares (``rmse_mm``, ``steady_rmse_mm`` or ``settling_s``); ``scale``
    shortens them (the short setting). Every flight uses the preset's own aerodynamics but
    the first (the drag-free acceptance circle of the PID-vs-MPC study)."""
    vehicle = rotoropt.load_vehicle(name)
    calm = vehicle.replace(aero=rotoropt.vehicle.Aero())
    heavy = rotoropt.Disturbances(mismatch=rotoropt.disturbances.Mismatch(mass_scale=1.2))
    inertia = rotoropt.Disturbances(mismatch=rotoropt.disturbances.Mismatch(inertia_scale=1.2))
    circle = rotoropt.references.circle(1.0, 5.0, center=CENTER)
    step = rotoropt.references.step((2.0, 0.0, -1.0), start=CENTER)
    # The PID-vs-MPC study's figure-eight: 13.7 m/s^2 sideways at the turns, twice what the
    # 35 deg tilt limit allows.
    eight = rotoropt.references.figure_eight(1.0, 2.4, center=CENTER)
    fast = rotoropt.references.circle(1.0, 2.6, center=CENTER)
    out = [
        ("circle 0.2 Hz, no drag", calm, circle, 15, None, 5, "rmse_mm"),
        ("2 m step", vehicle, step, 6, None, 3, "settling_s"),
        ("circle, mass +20 %", vehicle, circle, 15, heavy, 5, "rmse_mm"),
        ("circle 2.6 s", vehicle, fast, 10.4, None, 2.6, "rmse_mm"),
        ("figure-eight at the tilt limit", vehicle, eight, 9.6, None, 2.4, "rmse_mm"),
        ("2 m step, inertia +20 %", vehicle, step, 6, inertia, 3, "settling_s"),
    ]
    if vehicle.n_rotors > 4:
        fault = rotoropt.Disturbances(faults=(rotoropt.disturbances.RotorFault(0, at=1.0),))
        hold = rotoropt.references.hold(CENTER)
        out.append(("rotor 1 fails at 1 s", vehicle, hold, 6, fault, 1, "steady_rmse_mm"))
    return [(a, b, c, d * scale, e, f * scale, g) for a, b, c, d, e, f, g in out]


def _peak_tilt_deg(flight) -> float:
    """Largest angle (deg) between the body z axis and the vertical over the flight."""
    phi, theta = flight.state[:, 6], flight.state[:, 7]
    return float(np.degrees(np.max(np.arccos(np.clip(np.cos(phi) * np.cos(theta), -1, 1)))))


# Loop groups whose tuned gains a failed check puts back to the defaults, one group at a
# time, to find which one costs the flight (the cause the verdict names).
LOOP_GROUPS = {
    "horizontal position/velocity": ("pos_p", "vel_p", "vel_i", "vel_d"),
    "vertical position/velocity": ("pos_p_z", "vel_p_z", "vel_i_z", "vel_d_z"),
    "attitude/rate": ("att_p", "rate_p", "rate_i", "rate_d"),
}


def _group_names(group: str) -> list[str]:
    """Gain names of a loop group (the horizontal group: x and y, the vertical one: z)."""
    prefixes = LOOP_GROUPS[group]
    names = rotoropt.pid.GAIN_NAMES
    if group.startswith("horizontal"):
        return [n for n in names if n.rsplit("_", 1)[0] in prefixes and n[-2:] in ("_x", "_y")]
    if group.startswith("vertical"):
        return [n for n in names if n in prefixes]
    return [n for n in names if n.rsplit("_", 1)[0] in prefixes]


def _figures(flight, steady: float) -> dict:
    error = flight.position_error
    metrics = flight.metrics()
    return {
        "rmse_mm": 1e3 * metrics.rmse,
        "steady_rmse_mm": 1e3 * float(np.sqrt(np.mean(error[flight.time >= steady] ** 2))),
        "settling_s": metrics.settling_time,
        "saturated": metrics.saturated_fraction,
        "peak_tilt_deg": _peak_tilt_deg(flight),
    }


def _worse(row: dict) -> bool:
    key = row["judged"]
    d, t = row["default"][key], row["tuned"][key]
    if d is None or t is None:
        return t is None and d is not None
    return t > WORSE * d and (key == "settling_s" or t >= 0.1)


def verdict(row: dict) -> str:
    """``ok`` when the tuned figure is within 10 % of the default one (or under 0.1 mm), else
    by how much it is worse and why, measured: the loop group whose tuned gains, put back to
    the defaults, recover the default figure (``row["swaps"]``), with its largest gain
    ratio; else the best of those partial swaps."""
    if not _worse(row):
        return "ok"
    key = row["judged"]
    d, t = row["default"][key], row["tuned"][key]
    head = "tuned never settles" if t is None else f"worse by {100 * (t / d - 1):.0f} %"
    swaps = {g: v for g, v in row.get("swaps", {}).items() if v["value"] is not None}
    if not swaps:
        return head
    group, best = min(swaps.items(), key=lambda item: item[1]["value"])
    ratio = f"{best['gain']} {best['tuned_gain']:.3g} against {best['default_gain']:.3g}"
    if best["value"] <= WORSE * d:
        return (f"{head}: the tuned {group} gains ({ratio}); with them at the defaults the "
                f"tuned gains give {best['value']:.3g}")  # fmt: skip
    return (f"{head}: no one loop group explains it; the {group} gains at the defaults give "
            f"{best['value']:.3g} ({ratio})")  # fmt: skip


def _swap_flights(tuned, default, fly) -> dict:
    """The judged figure with each loop group of ``tuned`` put back to ``default``."""
    out = {}
    for group in LOOP_GROUPS:
        names = _group_names(group)
        gains = tuned.with_values(**{n: default[n] for n in names})
        ratios = {n: tuned[n] / default[n] for n in names if default[n] > 0}
        top = max(ratios, key=lambda n: abs(np.log(ratios[n]))) if ratios else names[0]
        out[group] = {
            "value": fly(gains),
            "gain": top,
            "tuned_gain": tuned[top],
            "default_gain": default[top],
        }
    return out


def off_objective(name: str, tuned, scale: float) -> list[dict]:
    """Position RMSE (whole flight and after ``steady_after``), 2 % settling, saturated
    fraction and peak tilt, per check, and the held-out verdict; a failed check is flown
    again with each loop group put back to the defaults, to name the cause.

    "default" are the gains ``rotoropt.fly`` uses without ``gains=`` (``default_gains`` at
    its 1 ms step: stronger than the 2 ms defaults the tuner starts from).
    """
    rows = []
    for label, vehicle, reference, duration, disturbances, steady, judged in checks(name, scale):
        model = rotoropt.Model(vehicle)
        row = {"check": label, "judged": judged}
        default = rotoropt.default_gains(model)

        def fly(gains, model=model, reference=reference, duration=duration, dist=disturbances):
            return rotoropt.fly(model, reference, gains=gains, duration=duration, disturbances=dist)

        for which, gains in (("default", default), ("tuned", tuned)):
            row[which] = _figures(fly(gains), steady)
        if _worse(row):
            row["swaps"] = _swap_flights(
                tuned, default, lambda g, s=steady, j=judged: _figures(fly(g), s)[j]
            )
        row["verdict"] = verdict(row)
        rows.append(row)
    return rows
