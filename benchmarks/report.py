"""What every benchmark section reports, and how ``docs/benchmarks.md`` is written.

A speed figure is a :class:`Figure`: the median of repeated measurements with their
interquartile range (the 25th and 75th percentiles, numpy's linear interpolation), the
unit and the number of repeats. Every section's figures are also gathered, in one
format, in the file's "All figures" table, which ``--compare`` reads back
(:mod:`benchmarks.compare`).
"""

from __future__ import annotations

import importlib.metadata
import math
import os
import platform
import subprocess
import sys
import tempfile
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

__all__ = [
    "FIGURES_HEADING",
    "PACKAGES",
    "Figure",
    "Measured",
    "atomic_write",
    "figures_from_rows",
    "figures_table",
    "git_commit",
    "load_average",
    "machine_lines",
    "speed_table",
    "summary",
]

FIGURES_HEADING = "## All figures"
"""Heading of the table that ``--compare`` reads."""
PACKAGES = (
    "rotoropt",
    "numpy",
    "scipy",
    "casadi",
    "osqp",
    "control",
    "multirotor",
    "rotorpy",
    "torch",
    "tinympc",
)
"""Packages whose versions the file records (peers: "not installed" when absent)."""


@dataclass(frozen=True)
class Figure:
    """One measured speed: median and interquartile range of ``runs`` repeats."""

    section: str
    case: str
    """What was run (vehicle, sizes)."""
    measure: str
    """Which tool or code path."""
    unit: str
    """``.../s`` for rates (higher is faster), ``s`` or ``ms`` for times."""
    median: float
    q1: float
    q3: float
    runs: int

    @property
    def key(self) -> tuple[str, str, str]:
        """The row's identity across runs."""
        return (self.section, self.case, self.measure)

    @property
    def is_rate(self) -> bool:
        """True when higher is faster (a unit "per s" or ending in "/s")."""
        return self.unit.endswith("/s") or self.unit == "per s"


@dataclass(frozen=True)
class Measured:
    """A section's result: its markdown lines and its figures."""

    lines: list[str]
    figures: list[Figure] = field(default_factory=list)


def summary(values: Sequence[float]) -> dict:
    """``{"median", "q1", "q3", "runs"}`` of repeated measurements (IQR, linear percentiles)."""
    if len(values) == 0:
        raise ValueError("summary of no measurements")
    q1, median, q3 = np.percentile(np.asarray(values, dtype=float), [25, 50, 75])
    return {"median": float(median), "q1": float(q1), "q3": float(q3), "runs": len(values)}


def fmt(value: float) -> str:
    """A figure for a table: thousands separators above 10,000, else 3 significant digits."""
    if value is None or not math.isfinite(value):
        return "n/a"
    if abs(value) >= 1e4:
        return f"{value:,.0f}"
    return f"{value:.3g}"


def load_average() -> tuple[float, float, float]:
    """The 1, 5 and 15 minute load averages (NaN where the OS has none)."""
    return os.getloadavg() if hasattr(os, "getloadavg") else (math.nan,) * 3


def cpu_model() -> str:
    """The CPU's model name (from /proc/cpuinfo where there is one)."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown CPU"


def _version(name: str) -> str:
    try:
        return importlib.metadata.version(name)
    except importlib.metadata.PackageNotFoundError:
        return "not installed"


def git_commit(root: Path) -> str:
    """The checkout's short commit, and whether tracked files differ from it."""

    def git(*args: str) -> str:
        done = subprocess.run(["git", "-C", str(root), *args], capture_output=True, text=True)
        if done.returncode != 0:
            raise OSError(done.stderr)
        return done.stdout.strip()

    try:
        head = git("rev-parse", "--short", "HEAD")
        dirty = git("status", "--porcelain", "--untracked-files=no")
    except OSError:
        return "unknown (not a git checkout)"
    return head + (" with uncommitted changes" if dirty else "")


def machine_lines(
    *, commit: str, command: str, load_before: tuple, load_after: tuple, started: float
) -> list[str]:
    """The "Machine" section: CPU, cores, load, versions, command, commit, date."""
    versions = ", ".join(f"{name} {_version(name)}" for name in PACKAGES)

    def load(values) -> str:
        return " / ".join(f"{v:.2f}" for v in values)

    return [
        f"- CPU: {cpu_model()}; {os.cpu_count()} logical cores "
        f"({len(os.sched_getaffinity(0)) if hasattr(os, 'sched_getaffinity') else '?'} usable)",
        f"- Load average (1 / 5 / 15 min): before {load(load_before)}, after {load(load_after)}"
        f" (with {os.cpu_count()} cores, a load above about {(os.cpu_count() or 2) / 2:g} means"
        " other jobs shared them: the figures then include that contention).",
        f"- {platform.python_implementation()} {platform.python_version()} on {platform.system()}"
        f" {platform.release()} ({platform.machine()})",
        f"- Packages: {versions}",
        f"- Command: `{command}` (interpreter {sys.executable}; rotoropt at commit "
        f"{commit} when the run started)",
        f"- Date: {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime(started))}",
    ]


def figures_table(figures: Sequence[Figure]) -> list[str]:
    """Every figure in one table, full precision, in the form ``--compare`` parses."""
    out = [
        "| section | case | measure | median | q1 | q3 | unit | runs |",
        "|---|---|---|---:|---:|---:|---|---:|",
    ]
    for f in figures:
        out.append(
            f"| {f.section} | {f.case} | {f.measure} | {f.median:.6g} | {f.q1:.6g} | "
            f"{f.q3:.6g} | {f.unit} | {f.runs} |"
        )
    return out


def speed_table(rows: Sequence[dict]) -> list[str]:
    """Markdown table of :mod:`benchmarks.speed` rows; each rotoropt row gets its ratio to
    every peer row of the same ``group``, both measured in this run."""
    out = [
        "| case | tool | median | IQR (q1 - q3) | runs | ratio to peers (same run) |",
        "|---|---|---:|---:|---:|---|",
    ]
    for row in rows:
        ratios = ""
        if not row["peer"]:
            ratios = "; ".join(
                f"{row['median'] / p['median']:.3g} x {p['tool'].split()[0]}"
                for p in rows
                if p["peer"] and p["group"] == row["group"]
            )
        out.append(
            f"| {row['what']} | {row['tool']} | {fmt(row['median'])} {row['unit']} | "
            f"{fmt(row['q1'])} - {fmt(row['q3'])} | {row['runs']} | {ratios} |"
        )
    return out


def figures_from_rows(section: str, rows: Sequence[dict]) -> list[Figure]:
    """The :class:`Figure` of every :mod:`benchmarks.speed` row."""
    return [
        Figure(section, r["what"], r["tool"], r["unit"], r["median"], r["q1"], r["q3"], r["runs"])
        for r in rows
    ]


def atomic_write(path: Path, text: str) -> None:
    """Write ``text`` to ``path`` through a temporary file in the same folder and
    ``os.replace``, so a reader never sees half a file and a failed write leaves
    the old file as it was."""
    path.parent.mkdir(parents=True, exist_ok=True)
    # mkstemp makes the file private (0600): give it the old file's mode, or rw-r--r--.
    mode = path.stat().st_mode & 0o777 if path.exists() else 0o644
    descriptor, temporary = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.")
    try:
        os.fchmod(descriptor, mode)
        with os.fdopen(descriptor, "w") as handle:
            handle.write(text)
            handle.flush()
            os.fsync(handle.fileno())
        os.replace(temporary, path)
    except BaseException:
        Path(temporary).unlink(missing_ok=True)
        raise
