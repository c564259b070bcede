"""Sweeps on a Dask LocalCluster: the same results as in-process, bit for bit, and a
worker that dies costs only its chunk, which is rerun and reported."""

import functools
import os
import sys
from pathlib import Path

import cloudpickle
import numpy as np
import pytest
from distributed import Client, LocalCluster

import rotoropt
from rotoropt.sim import Dispersion, SweepCase, stop_workers, sweep, sweep_cluster, sweep_grid
from rotoropt.sim._sweep_run import METRICS

# Worker processes do not import this test module: send its functions by value.
cloudpickle.register_pickle_by_value(sys.modules[__name__])

HOLD = rotoropt.references.hold((0.0, 0.0, -1.0))
WEATHER = rotoropt.Disturbances(
    turbulence=rotoropt.disturbances.Turbulence(0.5, airspeed=2.0, heading=0.0),
    noise=rotoropt.disturbances.SensorNoise(position=1e-3),
)
DISPERSION = Dispersion(mass=0.1, inertia=0.15, k_thrust=0.05)
CASES = sweep_grid(
    vehicles="crazyflie",
    references={"hold": HOLD},
    durations=0.3,
    controllers=("pid", "lmpc"),
    disturbances={"light": WEATHER},
)


def _same(a, b) -> None:
    names = [name for name in (*METRICS, "status", "x", "psi") if name in a]
    assert len(names) >= len(METRICS) + 1
    for name in names:
        assert np.array_equal(a[name].values, b[name].values, equal_nan=True), name


def test_two_threaded_workers_match_in_process():
    kwargs = {"samples": 3, "dispersion": DISPERSION, "series": True, "seed": 11}
    local = sweep(CASES, **kwargs)
    with (
        LocalCluster(
            n_workers=2, threads_per_worker=1, processes=False, dashboard_address=None
        ) as cluster,
        Client(cluster) as client,
    ):
        timings = {}
        remote = sweep(CASES, scheduler=client, chunk=1, timings=timings, **kwargs)
    _same(local, remote)
    assert remote.attrs["retried_cases"] == [] and remote.attrs["scheduler"] == "dask Client"
    assert timings["chunks"] == 6 and timings["compute"] > 0


def _dies_once(marker: str, model):
    """A controller factory whose first call kills its worker process."""
    if not Path(marker).exists():
        Path(marker).touch()
        os._exit(3)
    return rotoropt.LinearMpc(model)


def _worker_settings() -> tuple:
    import dask

    return (
        dask.config.get("distributed.worker.profile.enabled"),
        dask.config.get("distributed.admin.tick.interval"),
        os.environ.get("MALLOC_TRIM_THRESHOLD_"),
    )


def test_a_dead_worker_loses_only_its_chunk(tmp_path):
    # Real worker processes (sweep_cluster's): the first one to build the MPC dies
    # (os._exit); the scheduler gives the chunk to a worker that is alive and the sweep
    # says so.
    dying = functools.partial(_dies_once, str(tmp_path / "died"))
    cases = [
        CASES[0],
        SweepCase("crazyflie", HOLD, 0.3, controller=dying, disturbances=WEATHER,
                  labels={"controller": "lmpc"}),
    ]  # fmt: skip
    kwargs = {"samples": 2, "dispersion": DISPERSION, "seed": 5}
    with sweep_cluster(2) as cluster, Client(cluster) as client:
        # The workers run without Dask's profiler, with a slow tick and glibc's own trim
        # threshold (QUIET_WORKERS, sweep_cluster's docstring).
        assert set(client.run(_worker_settings).values()) == {(False, "1s", None)}
        remote = sweep(cases, scheduler=client, chunk=2, **kwargs)
        # The workers leave before the scheduler closes, so none logs a failed heartbeat.
        stop_workers(client)
        assert client.scheduler_info()["workers"] == {}
    assert (tmp_path / "died").exists()
    assert remote.attrs["retried_cases"] == [1] and list(remote["retried"].values) == [False, True]
    _same(sweep(CASES, **kwargs), remote)


def test_scheduler_argument_is_checked():
    with pytest.raises(ValueError, match="workers = 0"):
        sweep(CASES, scheduler="dask", workers=0)
