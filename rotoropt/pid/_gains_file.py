"""Gains files: the cascaded PID's gains as TOML (keys in ``docs/closed-loop.md``), angles
in degrees in the file and radians inside."""

from __future__ import annotations

import math
import tomllib
from pathlib import Path

from rotoropt.errors import GainsError
from rotoropt.pid._gains import GAIN_NAMES, GAIN_SPEC, PidGains

__all__ = ["gains_toml", "load_gains", "save_gains"]


def load_gains(path: str | Path, *, base: PidGains | None = None) -> PidGains:
    """Read gains from a TOML file (keys in ``docs/closed-loop.md``).

    Keys missing from the file are taken from ``base`` (for example
    ``default_gains(vehicle)``); without ``base`` every key must be present.
    Raises :class:`GainsError` naming the file and key for unknown keys or bad values.
    """
    path = Path(path)
    try:
        data = tomllib.loads(path.read_text())
    except (OSError, tomllib.TOMLDecodeError) as error:
        raise GainsError(f"{path}: cannot read gains file: {error}") from None
    values = dict(zip(GAIN_NAMES, base.values, strict=True)) if base is not None else {}
    timing = data.pop("timing", {})
    known = {row[4]: {} for row in GAIN_SPEC}
    for row in GAIN_SPEC:
        known[row[4]].setdefault(row[5], []).append(row)
    for table, entries in data.items():
        if table not in known or not isinstance(entries, dict):
            raise GainsError(f"{path}: unknown table [{table}]; tables are {sorted(known)}")
        for key, value in entries.items():
            if key not in known[table]:
                raise GainsError(
                    f"{path}: unknown key {key!r} in [{table}]; keys are {sorted(known[table])}"
                )
            rows = known[table][key]
            items = value if rows[0][6] is not None else [value]
            if not isinstance(items, list) or len(items) != len(rows):
                raise GainsError(
                    f"{path}: [{table}] {key} = {value!r}: expected "
                    f"{'a list of ' + str(len(rows)) if rows[0][6] is not None else 'a number'}"
                )
            for row, item in zip(rows, items, strict=True):
                if not isinstance(item, int | float) or isinstance(item, bool):
                    raise GainsError(f"{path}: [{table}] {key} = {value!r} is not a number")
                values[row[0]] = math.radians(item) if row[7] else float(item)
    missing = [name for name in GAIN_NAMES if name not in values]
    if missing:
        raise GainsError(f"{path}: missing gains {missing} (or pass base=default_gains(...))")
    rates = {
        "outer_rate": base.outer_rate if base else 100.0,
        "inner_rate": base.inner_rate if base else 500.0,
    }
    for key, value in timing.items():
        if key not in rates:
            raise GainsError(f"{path}: unknown key {key!r} in [timing]; keys are {sorted(rates)}")
        rates[key] = float(value)
    try:
        gains = PidGains(tuple(values[name] for name in GAIN_NAMES), **rates)
    except GainsError as error:
        raise GainsError(f"{path}: {error}") from None
    _warn_outside_layout(path, values)  # only for gains that are possible at all
    return gains


def _warn_outside_layout(path: Path, values: dict[str, float]) -> None:
    """Warn for gains read from a file that lie outside the layout's plausible bounds."""
    import warnings

    from rotoropt.errors import ImplausibleGainsWarning

    for row in GAIN_SPEC:
        name, unit, lower, upper, table, key, _, degrees = row
        if name in values and not lower <= values[name] <= upper:
            show = math.degrees if degrees else float
            unit = "deg" + unit[3:] if degrees else unit
            warnings.warn(
                f"{path}: [{table}] {key}: {name} = {show(values[name]):.4g} {unit} is outside "
                f"the plausible range [{show(lower):.4g}, {show(upper):.4g}] (GainLayout bounds)",
                ImplausibleGainsWarning,
                stacklevel=3,
            )


def save_gains(gains: PidGains, path: str | Path) -> Path:
    """Write ``gains`` as a TOML file that :func:`load_gains` reads back exactly.

    The file is written atomically (a temporary file, then a rename): an existing file
    is replaced whole or kept whole.
    """
    from rotoropt._util.output import atomic_write_text, output_file

    return atomic_write_text(output_file(path, what="gains file"), gains_toml(gains))


def gains_toml(gains: PidGains) -> str:
    """The text of the TOML file :func:`save_gains` writes."""
    lines = [
        "# rotoropt cascaded-PID gains (docs/closed-loop.md). Normalised units: each loop",
        "# commands an acceleration; rates in Hz; angles in degrees where a key says _deg.",
        "",
        "[timing]",
        f"outer_rate = {gains.outer_rate!r}",
        f"inner_rate = {gains.inner_rate!r}",
    ]
    table = None
    by_key: dict[tuple[str, str], list] = {}
    for row, value in zip(GAIN_SPEC, gains.values, strict=True):
        by_key.setdefault((row[4], row[5]), []).append((row, value))
    for (tab, key), rows in by_key.items():
        if tab != table:
            lines += ["", f"[{tab}]"]
            table = tab
        numbers = [math.degrees(v) if row[7] else v for row, v in rows]
        text = [repr(float(x)) for x in numbers]
        comment = f"  # {', '.join(r[0] for r, _ in rows)} ({_SPEC_UNITS[rows[0][0][0]]})"
        rhs = f"[{', '.join(text)}]" if rows[0][0][6] is not None else text[0]
        lines.append(f"{key} = {rhs}{comment}")
    return "\n".join(lines) + "\n"


_SPEC_UNITS = {row[0]: ("deg" + row[1][3:] if row[7] else row[1]) for row in GAIN_SPEC}
