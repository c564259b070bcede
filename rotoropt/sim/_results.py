"""Results of closed-loop flights: named numpy arrays, CSV/NPZ export, metrics, figures."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

__all__ = ["BatchResult", "FlightResult"]

_REFERENCE_FIELDS = ("x", "y", "z", "vx", "vy", "vz", "ax", "ay", "az", "yaw", "yaw_rate")


def _own_arrays(result) -> None:
    """Give a frozen result its own copy of every array (and of the dicts holding arrays).

    The arrays handed in may be views of a log buffer, or a Model's own cached arrays
    (``omega_max``); copying them means that editing a result changes nothing else.
    """
    for item in dataclasses.fields(result):
        value = getattr(result, item.name)
        if isinstance(value, np.ndarray):
            value = value.copy()
        elif isinstance(value, dict):
            value = {k: v.copy() if isinstance(v, np.ndarray) else v for k, v in value.items()}
        else:
            continue
        object.__setattr__(result, item.name, value)


@dataclass(frozen=True)
class FlightResult:
    """Time histories of one closed-loop flight, sampled at every physics step.

    The result owns its arrays (copies made on construction): editing one changes no
    other result and not the Model. Row ``k`` is time ``time[k]``. States are the values
    at that time; commands, voltages, currents and power are the values held from ``time[k]`` to
    ``time[k + 1]`` (the last row repeats the one before). Column access by name:
    ``result["theta"]``, ``result["ref_x"]``, ``result["Omega_2"]``, ``result["v_1"]``.
    """

    vehicle: str
    controller: str
    time: np.ndarray
    """(N,) s."""
    state: np.ndarray
    """(N, nx) plant state (12, or 12 + n with motor dynamics), SI units."""
    state_names: tuple[str, ...]
    reference: np.ndarray
    """(N, 11) the reference at each time, columns ``REFERENCE_FIELDS``."""
    rotor_speed: np.ndarray
    """(N, n) rad/s: the motor states, or the commands with ideal actuators."""
    rotor_command: np.ndarray
    """(N, n) rad/s: the speed command of the controller."""
    voltage: np.ndarray
    """(N, n) V applied to the motors (steady-state values with ideal actuators)."""
    current: np.ndarray
    """(N, n) A."""
    power: np.ndarray
    """(N,) W, total electrical power."""
    energy: np.ndarray
    """(N,) J, electrical energy used since the start."""
    saturated: np.ndarray
    """(N,) bool: the allocation could not deliver the wanted wrench (or a command was clipped)."""
    internals: dict[str, np.ndarray] = field(default_factory=dict)
    """Controller signals by group (see ``docs/closed-loop.md``), each (N, k)."""
    internal_names: dict[str, tuple[str, ...]] = field(default_factory=dict)
    omega_min: np.ndarray = field(default_factory=lambda: np.zeros(0))
    """(n,) rad/s, lower speed bound of the allocation."""
    omega_max: np.ndarray = field(default_factory=lambda: np.zeros(0))
    """(n,) rad/s, the steady speeds at ``v_max``."""
    v_max: np.ndarray = field(default_factory=lambda: np.zeros(0))
    step_from: tuple | None = None
    step_to: tuple | None = None
    controller_info: dict = field(default_factory=dict)
    """What a Python controller's ``internals()`` returned at the end, if anything."""

    def __post_init__(self) -> None:
        _own_arrays(self)

    @property
    def n_rotors(self) -> int:
        return self.rotor_speed.shape[1]

    def columns(self) -> dict[str, np.ndarray]:
        """Every signal as a named 1-D column (the CSV columns), in a fixed order."""
        out = {"time": self.time}
        out.update({name: self.state[:, k] for k, name in enumerate(self.state_names)})
        out.update({f"ref_{f}": self.reference[:, k] for k, f in enumerate(_REFERENCE_FIELDS)})
        n = self.n_rotors
        for prefix, array in (
            ("Omega_cmd", self.rotor_command),
            ("v", self.voltage),
            ("i", self.current),
        ):
            out.update({f"{prefix}_{i + 1}": array[:, i] for i in range(n)})
        if "Omega_1" not in out:
            out.update({f"Omega_{i + 1}": self.rotor_speed[:, i] for i in range(n)})
        out["power"] = self.power
        out["energy"] = self.energy
        out["saturated"] = self.saturated.astype(float)
        for group, names in self.internal_names.items():
            out.update({name: self.internals[group][:, k] for k, name in enumerate(names)})
        return out

    def __getitem__(self, name: str) -> np.ndarray:
        columns = self.columns()
        if name not in columns:
            raise KeyError(f"no column {name!r}; columns are {list(columns)}")
        return columns[name]

    @property
    def position(self) -> np.ndarray:
        return self.state[:, 0:3]

    @property
    def position_error(self) -> np.ndarray:
        """(N,) m, distance from the reference position."""
        return np.linalg.norm(self.state[:, 0:3] - self.reference[:, 0:3], axis=1)

    def to_csv(self, path: str | Path) -> Path:
        """Write every column (see :meth:`columns`) as CSV with a header row."""
        from rotoropt._util.output import atomic_write, output_file

        return atomic_write(output_file(path, what="CSV file"), self.write_csv)

    def write_csv(self, path: str | Path) -> None:
        """Write the CSV of :meth:`to_csv` straight to ``path`` (not atomic; for callers
        that write several files together through :mod:`rotoropt._util.output`)."""
        columns = self.columns()
        data = np.column_stack(list(columns.values()))
        np.savetxt(path, data, delimiter=",", header=",".join(columns), comments="", fmt="%.10g")

    def to_npz(self, path: str | Path) -> Path:
        """Write every column (see :meth:`columns`) to a compressed ``.npz``."""
        from rotoropt._util.output import atomic_write, output_file

        columns = self.columns()

        def write(tmp: Path) -> None:
            with open(tmp, "wb") as file:  # a file object: savez would append .npz to a name
                np.savez_compressed(file, **columns)

        return atomic_write(output_file(path, what="NPZ file"), write)

    def metrics(self, *, band: float = 0.02):
        """:class:`~rotoropt.sim.FlightMetrics` of this flight (2 % settling band by default)."""
        from rotoropt.sim._metrics import flight_metrics

        return flight_metrics(
            self.time,
            self.state[:, 0:3],
            self.reference[:, 0:3],
            power=self.power,
            current=self.current,
            saturated=self.saturated,
            step_from=self.step_from,
            step_to=self.step_to,
            band=band,
        )

    def plot(self, path: str | Path | None = None):
        """Deprecated: use :func:`rotoropt.plotting.plot_flight` (``plot_flight(r, path=p)``)."""
        import warnings

        from rotoropt.plotting._flight import plot_flight

        warnings.warn(
            "FlightResult.plot is deprecated and will be removed in the next release; "
            "use rotoropt.plotting.plot_flight(result, path=p)",
            DeprecationWarning,
            stacklevel=2,
        )
        return plot_flight(self, path=path)


@dataclass(frozen=True)
class BatchResult:
    """Many flights of the same length, sampled at the end of every outer period.

    Arrays have a leading axis of length ``B`` (the flights).
    """

    time: np.ndarray
    """(M,) s, including the start."""
    state: np.ndarray
    """(B, M, nx)."""
    state_names: tuple[str, ...]
    reference: np.ndarray
    """(B, M, 11)."""
    energy: np.ndarray
    """(B, M) J since the start."""
    saturated_time: np.ndarray
    """(B, M) s with the allocation saturated since the start."""
    step_from: tuple[tuple | None, ...] = ()
    step_to: tuple[tuple | None, ...] = ()

    def __post_init__(self) -> None:
        _own_arrays(self)

    def __len__(self) -> int:
        return self.state.shape[0]

    @property
    def position_error(self) -> np.ndarray:
        """(B, M) m."""
        return np.linalg.norm(self.state[..., 0:3] - self.reference[..., 0:3], axis=2)

    def metrics(self, *, band: float = 0.02) -> list:
        """One :class:`~rotoropt.sim.FlightMetrics` per flight, from the outer-rate samples.

        Energy and saturated fraction come from the exact accumulated totals; the
        peak current is not recorded in a batch and is reported as 0.
        """
        from rotoropt.sim._metrics import FlightMetrics, flight_metrics

        out = []
        duration = self.time[-1] - self.time[0]
        for b in range(len(self)):
            m = flight_metrics(
                self.time,
                self.state[b, :, 0:3],
                self.reference[b, :, 0:3],
                power=np.zeros(self.time.size),
                current=np.zeros(self.time.size),
                saturated=np.zeros(self.time.size, dtype=bool),
                step_from=self.step_from[b] if self.step_from else None,
                step_to=self.step_to[b] if self.step_to else None,
                band=band,
            )
            out.append(
                FlightMetrics(
                    rmse=m.rmse,
                    max_error=m.max_error,
                    settling_time=m.settling_time,
                    overshoot=m.overshoot,
                    energy=float(self.energy[b, -1]),
                    peak_current=0.0,
                    saturated_fraction=float(self.saturated_time[b, -1] / duration),
                )
            )
        return out
