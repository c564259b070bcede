"""Per-case statistics of a sweep: median, 5-95 % band and failure rate of every metric."""

from __future__ import annotations

import numpy as np

from ._sweep_run import METRICS

__all__ = ["sweep_summary", "BAND"]

BAND = (0.05, 0.95)
"""Quantiles of the band."""


def sweep_summary(dataset) -> dict[int, dict]:
    """For every case: ``{"samples", "failures", "failure_rate", "diverged", "lost",
    metric: {"median", "p5", "p95"}}``.

    The quantiles are over the flights that did not fail (status 0); a metric that is
    undefined for the case (``settling_time`` off a step) gives ``None``. The failure rate
    counts diverged and lost flights. Quantiles use numpy's default (linear) rule.
    """
    status = np.asarray(dataset["status"].values)
    out = {}
    for c in range(status.shape[0]):
        ok = status[c] == 0
        entry = {
            "samples": int(status.shape[1]),
            "failures": int(np.sum(~ok)),
            "failure_rate": float(np.mean(~ok)),
            "diverged": int(np.sum(status[c] == 1)),
            "lost": int(np.sum(status[c] == 2)),
        }
        for name in METRICS:
            values = np.asarray(dataset[name].values[c])[ok]
            values = values[np.isfinite(values)]
            if values.size == 0:
                entry[name] = None
                continue
            low, median, high = np.quantile(values, (BAND[0], 0.5, BAND[1]))
            entry[name] = {"median": float(median), "p5": float(low), "p95": float(high)}
        out[c] = entry
    return out
