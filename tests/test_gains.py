"""Gains: flat vector layout, TOML round trip and errors, defaults derived from the vehicle."""

import math

import numpy as np
import pytest

import rotoropt
from rotoropt.errors import GainsError
from rotoropt.pid._gains import (
    GAIN_NAMES,
    PidGains,
    default_gains,
    gain_layout,
)
from rotoropt.pid._gains_file import load_gains, save_gains

VEHICLES = [*rotoropt.preset_names(), "fly_uneven_quad", "fly_hex_ppnnpn", "fly_octo"]


@pytest.mark.parametrize("name", VEHICLES)
def test_defaults_are_finite_positive_and_nested(models, name):
    gains = default_gains(models(name))
    v = gains.vector()
    assert v.shape == (len(GAIN_NAMES),) and np.all(np.isfinite(v)) and np.all(v >= 0)
    # Each loop is slower than the one inside it (cascade separation).
    assert gains["rate_p_roll"] > 2 * gains["att_p_roll"] > 4 * gains["vel_p_x"] > 0
    assert gains["vel_p_x"] > 2 * gains["pos_p_x"]
    layout = gains.layout()
    assert np.all(layout.lower <= v) and np.all(v <= layout.upper)


def test_vector_round_trip_and_with_values():
    gains = default_gains(rotoropt.load_vehicle("hummingbird"))
    again = PidGains.from_vector(gains.vector())
    assert again == gains
    changed = gains.with_values(pos_p_x=1.25)
    assert changed["pos_p_x"] == 1.25
    assert changed.vector()[gain_layout().index("pos_p_x")] == 1.25
    with pytest.raises(KeyError, match="no gain 'pos_p_q'"):
        gains.with_values(pos_p_q=1.0)


def test_toml_round_trip_is_exact(tmp_path):
    gains = default_gains(rotoropt.load_vehicle("crazyflie"), outer_rate=50.0, inner_rate=250.0)
    path = save_gains(gains, tmp_path / "g.toml")
    text = path.read_text()
    assert "[velocity]" in text and "tilt_deg" in text
    loaded = load_gains(path)
    # Degrees are converted back to radians: equal to rounding of the conversion.
    np.testing.assert_allclose(loaded.vector(), gains.vector(), rtol=1e-15, atol=0)
    assert (loaded.outer_rate, loaded.inner_rate) == (50.0, 250.0)


def test_partial_file_takes_the_rest_from_base(tmp_path):
    base = default_gains(rotoropt.load_vehicle("hummingbird"))
    path = tmp_path / "g.toml"
    path.write_text("[position]\np = [1.0, 1.1, 1.2]\n[limits]\ntilt_deg = 20\n")
    gains = load_gains(path, base=base)
    assert gains["pos_p_y"] == 1.1 and gains["vel_p_x"] == base["vel_p_x"]
    assert math.isclose(gains["max_tilt"], math.radians(20))
    with pytest.raises(GainsError, match="missing gains"):
        load_gains(path)


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("[position]\nq = 1\n", "unknown key 'q' in \\[position\\]"),
        ("[speed]\np = 1\n", "unknown table \\[speed\\]"),
        ("[position]\np = 1.0\n", "expected a list of 3"),
        ("[velocity]\nd_tau = 'x'\n", "is not a number"),
        ("[velocity]\nd_tau = -1.0\n", "must be finite and >= 0"),
        ("[timing]\ninner_rate = 130.0\n", "whole multiple"),
        ("[position\n", "cannot read"),
    ],
)
def test_bad_files_name_the_problem(tmp_path, text, message):
    path = tmp_path / "bad.toml"
    path.write_text(text)
    base = default_gains(rotoropt.load_vehicle("hummingbird"))
    with pytest.raises(GainsError, match=message):
        load_gains(path, base=base)


def test_wrong_vector_length():
    with pytest.raises(GainsError, match=f"needs {len(GAIN_NAMES)} values"):
        PidGains((1.0, 2.0))
