"""Every preset loads, builds a model and balances its weight exactly in hover."""

import numpy as np
import pytest

import rotoropt


@pytest.mark.parametrize("name", rotoropt.preset_names())
def test_preset_hovers(name):
    model = rotoropt.Model(rotoropt.load_vehicle(name))
    omega = rotoropt.analysis.hover_rotor_speeds(model)
    xdot = np.asarray(model.dynamics(np.zeros(12), omega)).ravel()
    # Hover is an exact equilibrium: residual at the level of double rounding of g.
    assert np.max(np.abs(xdot)) < 1e-9
