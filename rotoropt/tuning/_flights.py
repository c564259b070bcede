"""The numeric inputs of the tuning objective's flights: one column per flight (scenario x
plant) of plant and controller parameters, initial states, references, winds and error
scales, as :func:`rotoropt.tuning._objective.build_objective` feeds them to its Functions.
"""

from __future__ import annotations

import numpy as np

from rotoropt.analysis._allocation import hover_rotor_speeds
from rotoropt.sim._closed_loop import ClosedLoop
from rotoropt.sim._setup import initial_controller_state, initial_state, start_row
from rotoropt.tuning._scenarios import Scenario, controller_factors, plant_factors

__all__ = ["DATA_NAMES", "scenario_data"]

DATA_NAMES = ("plants", "p_ctrl", "x0", "xc0", "refs", "winds", "scales", "omega_max", "hover")
"""The inputs of the objective's Functions after the gains and term weights (then
``weights``)."""


def _initial_states(
    loop: ClosedLoop, scenario: Scenario, hover: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Plant and controller state: hover at the reference's start, as :func:`rotoropt.fly`
    starts (the previous acceleration feed-forward is the reference's at t = 0)."""
    path = scenario.path()
    row = start_row(path, np.asarray(path.sample(np.zeros(1)).as_array(), float)[0])
    x0 = initial_state(loop.model, None, row, loop.motors)
    return x0, initial_controller_state(loop, x0, row, hover)


def scenario_data(loop: ClosedLoop, scenarios, plants: np.ndarray, periods: int) -> dict:
    """The numeric inputs of every flight (scenario x plant), one column per flight:
    plants, controller models, initial states, references, winds, error scales, weights."""
    model = loop.model
    nominal = model.parameters.values
    hover = hover_rotor_speeds(model)
    k = plants.shape[1]
    # The wind acts over each physics step from its start (as rotoropt.fly samples it).
    time = np.arange(periods * loop.steps) * loop.dt
    period_start = np.arange(periods) * loop.period_time
    starts = [_initial_states(loop, sc, hover) for sc in scenarios]

    def each(values) -> np.ndarray:  # one column per scenario, repeated for every plant
        return np.column_stack([v for v in values for _ in range(k)])

    return {
        # A scenario's mismatch (and drag switch) scales every plant of the dispersion set.
        "plants": np.hstack([plants * plant_factors(model, sc)[:, None] for sc in scenarios]),
        # The controller's model per flight: nominal, without drag where the scenario has none.
        "p_ctrl": each(nominal * controller_factors(model, sc) for sc in scenarios),
        "x0": each(x for x, _ in starts),
        "xc0": each(xc for _, xc in starts),
        "refs": np.hstack(
            [
                np.asarray(sc.path().sample(period_start).as_array(), float).T
                for sc in scenarios
                for _ in range(k)
            ]
        ),
        "winds": np.hstack(
            [
                sc.wind_at(time).reshape(periods, 3 * loop.steps).T
                for sc in scenarios
                for _ in range(k)
            ]
        ),
        "scales": each([sc.error_scale, sc.yaw_scale, sc.track_after] for sc in scenarios),
        "omega_max": np.asarray(model.omega_max, float).ravel(),
        "hover": hover,
        "weights": np.repeat([sc.weight for sc in scenarios], k) / k,
    }
