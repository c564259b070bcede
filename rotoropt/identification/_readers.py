"""Flight logs from rotoropt's own results and CSV files, and from CSV with a column map.

rotoropt's CSV (``fly --csv``, :meth:`FlightResult.to_csv`) has the columns ``time``,
the state names, ``Omega_i`` and ``v_i`` in SI units and rotoropt's frames. Any other CSV
is read through a small TOML mapping (docs/identification.md, "Generic CSV")::

    csv = "flight.csv"            # relative to the mapping file
    rotors = 4
    speeds = "held"               # or "instants": how rotor speeds are sampled (resampling)
    [columns]                     # signal = column name; missing signals are left out
    time = "t_us"
    x = "pos_n"  ...  Omega_1 = "rpm1"  ...  v_1 = "volt1"
    [units]                       # per signal or group: a scale to SI, or a unit name
    time = "us"
    Omega = "rpm"
    attitude = "deg"

A mapped CSV must already be in NED/FRD; :mod:`._ulog` converts PX4's own frames.

Speeds at instants (rotoropt's CSV, ``speeds = "instants"``) that are resampled give a log
with their variance over each interval and their values at the sample times; held speeds
(ESC telemetry) give the means alone, and the fit keeps the bias of a speed loop that
jitters inside an interval (docs/identification.md).
"""

from __future__ import annotations

import difflib
import math
import tomllib
from pathlib import Path

import numpy as np

from rotoropt.physics._rigid_body import N_BODY_STATES, STATE_NAMES

from ._log import FlightLog, resample

__all__ = ["log_from_flight", "read_csv", "read_log", "read_mapped_csv"]

_UNITS = {
    "s": 1.0,
    "ms": 1e-3,
    "us": 1e-6,
    "m": 1.0,
    "mm": 1e-3,
    "cm": 1e-2,
    "m/s": 1.0,
    "rad": 1.0,
    "deg": math.pi / 180,
    "rad/s": 1.0,
    "deg/s": math.pi / 180,
    "rpm": 2 * math.pi / 60,
    "V": 1.0,
    "mV": 1e-3,
}
_GROUPS = {
    "position": ("x", "y", "z"),
    "velocity": ("u", "v", "w"),
    "attitude": ("phi", "theta", "psi"),
    "rates": ("p", "q", "r"),
}


def log_from_flight(result, *, rate: float = 100.0, source: str | None = None) -> FlightLog:
    """A :class:`FlightLog` of a :class:`~rotoropt.FlightResult` at ``rate`` Hz.

    States are sampled; rotor speeds (the simulator's states at instants) are averaged
    over each new interval as the integral of their linear interpolant, with their
    variance over it and their values at the new sample times
    (:attr:`FlightLog.rotor_speed_variance`, :attr:`FlightLog.rotor_speed_instant`);
    voltages (held between physics steps) as held signals. The states are the true plant
    states: add sensor noise to the log for a realistic test (as ``studies/identify.py``
    does).
    """
    n = result.n_rotors
    return resample(
        rate=rate,
        state_time=result.time,
        state=result.state[:, :N_BODY_STATES],
        speed_time=result.time,
        rotor_speed=result.rotor_speed,
        voltage_time=result.time,
        voltage=result.voltage[:, :n],
        source=source or f"flight of {result.vehicle}",
        speed_held=False,
    )


def _read_table(path: Path) -> dict[str, np.ndarray]:
    try:
        with open(path, encoding="utf-8") as file:
            header = file.readline().strip().split(",")
    except UnicodeDecodeError:
        raise ValueError(f"{path}: not a text CSV file") from None
    header = [h.strip() for h in header]
    if len(header) < 2 or len(set(header)) != len(header):
        raise ValueError(f"{path}: the first line must name the columns (comma separated)")
    try:
        data = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    except ValueError as error:
        raise ValueError(f"{path}: not a numeric CSV after the header: {error}") from None
    if data.shape[1] != len(header):
        raise ValueError(f"{path}: {data.shape[1]} columns of data, {len(header)} names")
    return {name: data[:, k] for k, name in enumerate(header)}


def _rotor_columns(table: dict, prefix: str) -> list[str]:
    names, i = [], 1
    while f"{prefix}_{i}" in table:
        names.append(f"{prefix}_{i}")
        i += 1
    return names


def _log_from_columns(
    table: dict, source: str, rate: float | None, speed_held: bool = True
) -> FlightLog:
    time = table["time"]
    state = np.column_stack([table.get(name, np.full(time.size, np.nan)) for name in STATE_NAMES])
    speeds = _rotor_columns(table, "Omega")
    volts = _rotor_columns(table, "v")
    rotor_speed = np.column_stack([table[c] for c in speeds]) if speeds else None
    voltage = np.column_stack([table[c] for c in volts]) if volts else None
    if rate is None:
        step = np.diff(time)
        if step.size and np.all(step > 0) and np.ptp(step) <= 0.01 * np.median(step):
            return FlightLog(time, state, rotor_speed, voltage, source)
        rate = 1.0 / float(np.median(step))
    return resample(
        rate=rate,
        state_time=time,
        state=state,
        speed_time=time,
        rotor_speed=rotor_speed,
        voltage_time=time,
        voltage=voltage,
        source=source,
        speed_held=speed_held,
    )


def read_csv(path: str | Path, *, rate: float | None = None) -> FlightLog:
    """A rotoropt CSV (``fly --csv``); resampled to ``rate`` Hz if given or if not uniform."""
    path = Path(path)
    table = _read_table(path)
    if "time" not in table:
        raise ValueError(
            f"{path}: no 'time' column, so not a rotoropt CSV; for another CSV write a "
            "column mapping (docs/identification.md) and pass the mapping .toml"
        )
    # rotoropt's rotor-speed columns are the simulator's states at instants.
    return _log_from_columns(table, str(path), rate, speed_held=False)


def _scale(units: dict, signal: str, where: str) -> float:
    group = next((g for g, members in _GROUPS.items() if signal in members), None)
    base = signal.split("_")[0] if "_" in signal else signal
    value = units.get(signal, units.get(group, units.get(base, 1.0)))
    if isinstance(value, str):
        if value not in _UNITS:
            raise ValueError(f"{where}: units: {value!r} is not one of {sorted(_UNITS)}")
        return _UNITS[value]
    if isinstance(value, bool) or not isinstance(value, int | float) or not value > 0:
        raise ValueError(f"{where}: units of {signal} = {value!r}: a unit name or a scale > 0")
    return float(value)


def read_mapped_csv(mapping: str | Path, *, rate: float | None = None) -> FlightLog:
    """A CSV read through a column mapping (see the module docstring)."""
    mapping = Path(mapping)
    try:
        spec = tomllib.loads(mapping.read_text(encoding="utf-8"))
    except tomllib.TOMLDecodeError as error:
        raise ValueError(f"{mapping}: not valid TOML: {error}") from None
    keys = ["csv", "rotors", "columns", "units", "speeds"]
    for key in spec:
        if key not in keys:
            close = difflib.get_close_matches(key, keys, n=1)
            hint = f"; did you mean {close[0]!r}?" if close else ""
            raise ValueError(f"{mapping}: unknown key {key!r}{hint}")
    if not isinstance(spec.get("csv"), str):
        raise ValueError(f"{mapping}: missing key 'csv' (the CSV file, relative to the mapping)")
    rotors = spec.get("rotors")
    if isinstance(rotors, bool) or not isinstance(rotors, int) or rotors < 1:
        raise ValueError(f"{mapping}: rotors = {rotors!r}: the number of rotors, a whole number")
    speeds = spec.get("speeds", "held")
    if speeds not in ("held", "instants"):
        raise ValueError(
            f"{mapping}: speeds = {speeds!r}: 'held' (each value holds over its interval, "
            "as ESC telemetry) or 'instants' (samples of the continuous speed)"
        )
    columns, units = spec.get("columns", {}), spec.get("units", {})
    signals = ("time", *STATE_NAMES) + tuple(
        f"{p}_{i + 1}" for p in ("Omega", "v") for i in range(rotors)
    )
    for key in columns:
        if key not in signals:
            close = difflib.get_close_matches(key, signals, n=1)
            hint = f"; did you mean {close[0]!r}?" if close else ""
            raise ValueError(f"{mapping}: columns: {key!r} is not a signal{hint}")
    if "time" not in columns:
        raise ValueError(f"{mapping}: columns: 'time' must be mapped")
    raw = _read_table(mapping.parent / spec["csv"])
    table = {}
    for signal, column in columns.items():
        if column not in raw:
            close = difflib.get_close_matches(str(column), list(raw), n=1)
            hint = f"; did you mean {close[0]!r}?" if close else ""
            raise ValueError(f"{mapping}: columns: {signal} = {column!r}: no such column{hint}")
        table[signal] = raw[column] * _scale(units, signal, str(mapping))
    table["time"] = table["time"] - table["time"][0]
    return _log_from_columns(table, str(mapping), rate, speed_held=speeds == "held")


def read_log(path: str | Path, *, rate: float | None = None) -> FlightLog:
    """A log by file type: ``.ulg`` (PX4), ``.toml`` (a CSV's column mapping), a
    ``.csv`` with a ``.toml`` of the same name beside it (mapped), or a rotoropt CSV."""
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"log {str(path)!r}: no such file")
    suffix = path.suffix.lower()
    if suffix == ".ulg":
        from ._ulog import read_ulog

        return read_ulog(path, rate=rate if rate is not None else 100.0)
    if suffix == ".toml":
        return read_mapped_csv(path, rate=rate)
    if suffix == ".csv":
        beside = path.with_suffix(".toml")
        return read_mapped_csv(beside, rate=rate) if beside.is_file() else read_csv(path, rate=rate)
    raise ValueError(f"log {str(path)!r}: use a .csv, a mapping .toml or a PX4 .ulg file")
