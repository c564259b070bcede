"""Identification from a log another simulator wrote: rotorpy 3.0.0's Hummingbird.

tests/data/rotorpy_hummingbird.csv was written by tests/data/make_rotorpy_log.py with
rotorpy's own integrator (scipy solve_ivp), controller and frames (z-up world, FLU body,
[i, j, k, w] quaternions), converted to rotoropt's NED/FRD. The values rotorpy flew are
those of its parameter file ``rotorpy/vehicles/hummingbird_params.py``, copied below.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np

import rotoropt as ro
from rotoropt.identification import identify, read_log

LOG = Path(__file__).parent / "data" / "rotorpy_hummingbird.csv"
# rotorpy 3.0.0 hummingbird_params.py: k_eta, k_m, Ixx, Iyy, Izz.
ROTORPY = {"k_thrust": 5.57e-06, "k_torque": 1.36e-07, "I_xx": 3.65e-3, "I_yy": 3.68e-3,
           "I_zz": 7.03e-3}  # fmt: skip


def rotorpy_model() -> ro.Model:
    """rotoropt's hummingbird as rotorpy models it: no rotor inertia (rotorpy's motors
    are a first-order lag on the speed, with no angular momentum) and a torque of
    ``k_m Omega^2`` everywhere (no momentum-theory correction: no diameter); a start
    10 % off in kT and the inertia."""
    base = ro.load_vehicle("hummingbird")
    rotors = tuple(
        dataclasses.replace(
            r,
            propeller=dataclasses.replace(
                r.propeller, diameter=None, k_thrust=1.1 * r.propeller.k_thrust
            ),
        )
        for r in base.rotors
    )
    inertia = tuple(tuple(0.9 * v for v in row) for row in base.inertia)
    return ro.Model(base.replace(rotors=rotors, inertia=inertia), rotor_inertia=False)


def test_rotorpy_log_gives_back_rotorpy_parameters():
    log = read_log(LOG)
    assert log.dt == 0.01 and log.time.size > 1000
    result = identify(None, log, fit=list(("k_thrust", "k_torque", "inertia")),
                      model=rotorpy_model())  # fmt: skip
    fitted = dict(zip(result.names, result.value, strict=True))
    error = {k: fitted[k] / v - 1 for k, v in ROTORPY.items()}
    # Agreement with rotorpy's parameter file within 1 % (measured: see
    # docs/identification.md): two integrators, two frames and a 1 ms -> 10 ms interval
    # mean stand between the two; a frame or sign slip would be off by 10-100 %.
    assert all(abs(e) < 0.01 for e in error.values()), error
    assert np.all(result.std_error > 0) and result.identifiability.rank == 5
