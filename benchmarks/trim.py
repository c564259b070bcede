"""Hover trim and linearisation: rotoropt against python-control on the same model.

``trim_linearise(quick) -> rows`` (the row format of :mod:`benchmarks.speed`).
python-control is a dependency of rotoropt, so this section needs no bench extra.
"""

from __future__ import annotations

import warnings

import numpy as np

import rotoropt

from .speed import VEHICLE, _row, _vehicle, measure

__all__ = ["trim_linearise"]


def trim_linearise(*, quick: bool = False) -> list[dict]:
    """Hover trim + linearisation per second: rotoropt.trim/linearize vs python-control's.

    python-control works on the same model: a ``NonlinearIOSystem`` whose update
    function evaluates ``Model.dynamics``; ``find_operating_point`` solves for the
    rotor speeds with the state fixed at hover, ``linearize`` differentiates it
    numerically.
    """
    import control

    runs = 3 if quick else 7
    repeats = 1 if quick else 10
    vehicle = _vehicle()
    model = rotoropt.Model(vehicle)
    what = f"{VEHICLE} hover trim + linearisation"
    trimmer = rotoropt.analysis.Trimmer(model)

    def ours() -> int:
        for _ in range(repeats):
            rotoropt.linearize(model, rotoropt.trim(model))
        return repeats

    def ours_reused() -> int:
        for _ in range(repeats):
            rotoropt.linearize(model, rotoropt.trim(trimmer))
        return repeats

    system = control.NonlinearIOSystem(
        lambda t, x, u, params: np.asarray(model.dynamics(x, u), dtype=float).ravel(),
        None,
        inputs=model.n_rotors,
        states=12,
        outputs=12,
        name=VEHICLE,
    )
    guess = 1.1 * rotoropt.analysis.hover_rotor_speeds(model)

    def theirs() -> int:
        for _ in range(repeats):
            with warnings.catch_warnings():
                # python-control counts the 12 fixed states as constraints on the 4 free
                # inputs and warns; the 4 free derivatives (w, p, q, r) fix the 4 inputs.
                warnings.filterwarnings("ignore", "number of constraints", UserWarning)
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

    return [
        _row(what, "rotoropt.trim + linearize", "per s", measure(ours, runs=runs)),
        _row(
            what,
            "rotoropt.trim (Trimmer built once) + linearize",
            "per s",
            measure(ours_reused, runs=runs),
        ),
        _row(
            what,
            "python-control find_operating_point + linearize",
            "per s",
            measure(theirs, runs=runs),
            peer=True,
        ),
    ]
