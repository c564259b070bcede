"""Flights with a controller written in Python (see :class:`rotoropt.sim.Controller`).

The controller is called at its own rate; between calls the plant (speed loop and
RK4 steps under the held command) runs as one CasADi Function, compiled when possible.
"""

from __future__ import annotations

import numpy as np

from rotoropt._util.fast_call import BoundFunction
from rotoropt._util.threads import one_blas_thread
from rotoropt.errors import SimulationError
from rotoropt.model._simulate import first_bad_row
from rotoropt.physics._rigid_body import N_BODY_STATES, THETA
from rotoropt.sim._closed_loop import whole_multiple
from rotoropt.sim._results import FlightResult
from rotoropt.sim._setup import (
    build_result,
    controller_info,
    evaluation_guard,
    initial_state,
    loop_for,
    model_default_gains,
    raise_diverged,
    runner,
    sample_inputs,
    start_row,
)


@one_blas_thread()
def fly_python(
    model,
    reference,
    controller,
    gains,
    disturbances,
    duration,
    dt,
    motors,
    x0,
    compiled,
    integrator,
) -> FlightResult:
    """:func:`rotoropt.fly` for a Python :class:`~rotoropt.sim.Controller` (same arguments).

    The flight runs with one BLAS thread (:mod:`rotoropt._util.threads`), so that it does not
    depend on the machine's core count."""
    rate = _check_controller(controller)
    steps = whole_multiple(1 / rate, dt, "the controller period 1/rate")
    gains = gains if gains is not None else model_default_gains(model, dt)
    loop = loop_for(model, gains, dt, motors, log=True, integrator=integrator)
    periods = max(1, int(round(duration * rate)))
    time, ref, dist = sample_inputs(model, reference, disturbances, periods * steps, dt)
    x_start = initial_state(model, x0, start_row(reference, ref[0]), motors)
    plant = BoundFunction(
        runner(loop, f"plant_{steps}", lambda: loop.plant_period(steps), compiled)
    )
    if callable(getattr(controller, "set_reference", None)):
        controller.set_reference(reference)
    controller.reset(model, x_start.copy())
    log, saturated = _run_controller(
        model, loop, plant, controller, gains, time, ref, dist, x_start, periods, steps
    )
    states = np.vstack([x_start, log[:, : loop.sizes.nx]])
    bad = first_bad_row(states)
    if bad is not None:
        raise_diverged(model.vehicle.name, time, states, bad[0], bad[1])
    return build_result(
        model,
        type(controller).__name__,
        time,
        ref,
        x_start,
        log,
        loop.plant_log_layout(),
        loop,
        saturated=saturated,
        idle=0.0,
        reference=reference,
        info=controller_info(controller),
    )


def _check_controller(controller) -> float:
    """The controller's rate (Hz), once it is known to be a usable :class:`Controller`."""
    rate = float(getattr(controller, "rate", 0.0))
    if not (rate > 0 and np.isfinite(rate)):
        raise ValueError(f"controller.rate = {rate!r}: must be a positive rate in Hz")
    if not callable(controller) or not callable(getattr(controller, "reset", None)):
        raise TypeError("controller must be callable and have reset(model, x0) (see Controller)")
    return rate


def _run_controller(
    model, loop, plant, controller, gains, time, ref, dist, x_start, periods, steps
):
    """Alternate controller calls and ``plant`` runs (``steps`` physics steps under the
    held command) for ``periods`` control periods; returns the (steps, rows) plant log
    and, per step, whether the command was clipped."""
    omega_max = model.omega_max
    motor_gain, pc = gains["motor_p"], model.parameters.values
    wind = dist.wind.reshape(periods, 3 * steps)
    logs, saturated = [], np.zeros(periods * steps, dtype=bool)
    set_health = getattr(controller, "set_rotor_health", None)
    health = None
    x = x_start
    for j in range(periods):
        k = j * steps
        if callable(set_health) and (health is None or np.any(dist.rotor_health[k] != health)):
            health = dist.rotor_health[k].copy()
            set_health(health.copy())
        measured = x.copy()
        measured[:N_BODY_STATES] += dist.noise[k]
        command = _command(controller, float(time[k]), measured, ref[k].copy(), model.n_rotors)
        clipped = np.clip(command, 0.0, omega_max)
        saturated[k : k + steps] = np.any(clipped != command)
        with evaluation_guard(model, time[k], x, wind[j][:3]):
            out = plant(x, clipped, motor_gain, dist.parameters[k], pc, wind[j])
        log = out[1].copy()  # the bound buffers are reused by the next call
        x = out[0].ravel().copy()
        logs.append(log)
        if not (np.all(np.isfinite(x)) and abs(x[THETA]) < 1.5):
            # A cheap check each period stops a broken flight early; the full check
            # (runaway included) runs on the whole log at the end.
            states = np.vstack([x_start, np.hstack(logs)[: loop.sizes.nx].T])
            bad = first_bad_row(states)
            if bad is not None:
                raise_diverged(model.vehicle.name, time, states, bad[0], bad[1])
    return np.hstack(logs).T, saturated


def _command(controller, t: float, measured, reference_row, n: int) -> np.ndarray:
    """The controller's rotor-speed command (n,) rad/s at ``t``, checked."""
    command = np.asarray(controller(t, measured, reference_row), dtype=float).ravel()
    if command.shape != (n,) or not np.all(np.isfinite(command)):
        raise SimulationError(
            f"controller returned {command.tolist()} at t = {t:.4g} s; expected "
            f"{n} finite rotor speeds (rad/s)",
            time=t,
        )
    return command
