"""Shared fixtures: the presets, their models (built once per session), test vehicle files."""

from pathlib import Path

import pytest

import rotoropt

DATA = Path(__file__).parent / "data"
PRESETS = rotoropt.preset_names()


@pytest.fixture(scope="session")
def models():
    """``name -> Model`` for every preset and test vehicle, built on first use."""
    cache: dict[str, rotoropt.Model] = {}

    def get(name: str) -> rotoropt.Model:
        if name not in cache:
            path = DATA / f"{name}.toml"
            source = path if path.exists() else name
            cache[name] = rotoropt.Model(rotoropt.load_vehicle(source))
        return cache[name]

    return get
