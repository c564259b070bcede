"""The PID-versus-MPC study runs (short setting) and its outputs say what they should."""

import json
import subprocess
import sys
from pathlib import Path

import rotoropt
from rotoropt.cli import build_parser

sys.path.insert(0, str(Path(__file__).parents[1] / "studies"))
from comparison import main  # noqa: E402
from comparison.scenarios import SCENARIO_NAMES, scenarios  # noqa: E402

SCRIPT = Path(__file__).parents[1] / "studies" / "pid_vs_mpc.py"


def test_scenarios_cover_the_issue():
    names = set(SCENARIO_NAMES)
    wanted = {"step", "circle", "fast_circle", "figure_eight", "gust", "mass_error"}
    assert wanted | {"rotor_failure"} <= names
    circle = next(s for s in scenarios(full=True) if s.name == "circle")
    # The acceptance circle: the preset as shipped, its rotor drag included.
    assert circle.vehicle == rotoropt.load_vehicle("crazyflie")
    assert circle.vehicle.aero.rotor_drag > 0.0
    short = [s.name for s in scenarios(full=False)]
    assert "circle" in short and len(short) < len(names)


def test_short_setting(tmp_path, capsys):
    # An empty gains folder: the short setting must not tune and must say so.
    gains = tmp_path / "no-gains"
    gains.mkdir()
    out = tmp_path / "out"
    assert main(["--out", str(out), "--gains-dir", str(gains)]) == 0
    err = capsys.readouterr().err
    short = [s.name for s in scenarios(full=False)]
    for name in short:
        assert name in err  # one progress line per scenario x controller
    result = json.loads((out / "comparison.json").read_text())
    assert [s["name"] for s in result["scenarios"]] == short and not result["full"]
    everything = {(r["scenario"], r["controller"]): r for r in result["runs"]}
    assert len(everything) == 4 * len(short)
    # The PID flies every short scenario, the rotor failure included (its allocation
    # drops the failed rotor); the MPCs may diverge there but must be reported, not crash.
    for name in short:
        assert everything[(name, "pid")]["status"] == "ok"
        assert everything[(name, "lmpc")]["status"] in ("ok", "diverged")
    runs = {r["controller"]: r for r in result["runs"] if r["scenario"] == "circle"}
    assert runs["pid_tuned"]["status"] == "not run"
    for key in ("pid", "lmpc", "nmpc"):
        run = runs[key]
        assert run["status"] == "ok"
        assert 0 <= run["rmse"] <= run["max_error"]
        assert run["step_time_median"] <= run["step_time_p99"]
        assert run["failures"] == 0
    # Both MPCs track the calm Crazyflie circle to well under 1 cm (measured ~0.2 mm;
    # 3 mm leaves room for timing-independent numerical differences between machines).
    assert runs["lmpc"]["rmse"] < 3e-3 and runs["nmpc"]["rmse"] < 3e-3
    # The Monte-Carlo block: the circle, every flown controller at both turbulence
    # levels, statistics ordered (p5 <= median <= p95) and the seeds recorded.
    mc = result["monte_carlo"]
    assert mc["samples"] == 2 and mc["backend"] == "in-process"
    assert {(c["controller"], c["turbulence"]) for c in mc["cases"]} == {
        (k, level) for k in ("pid", "lmpc", "nmpc") for level in ("light", "moderate")
    }
    for case in mc["cases"]:
        assert case["scenario"] == "circle" and case["samples"] == 2
        assert 0.0 <= case["failure_rate"] <= 1.0
        if case["failures"] < 2:
            rmse = case["rmse"]
            assert 0 < rmse["p5"] <= rmse["median"] <= rmse["p95"]
    seeds = mc["seeds"]
    assert len(seeds["disturbance_seeds"]) == 2 and seeds["seed"] == 0
    assert all(0.9 <= m <= 1.1 for m in seeds["mass_scale"])
    # MIL-F-8785C low altitude: sigma_w = 0.1 W20 (15 kt light, 30 kt moderate) and, at
    # h = 10 ft, sigma_u = sigma_w / (0.177 + 0.000823 h)^0.4 = 1.963 sigma_w. The JSON
    # rounds to 1 mm/s: tolerances of half that, and of the ratio's rounding.
    for level, knots in (("light", 15.0), ("moderate", 30.0)):
        sigma = mc["turbulence"][level]["sigma"]
        assert abs(sigma[2] - 0.1 * knots * 0.514444) <= 5e-4
        assert abs(sigma[0] / sigma[2] - 1 / (0.177 + 0.00823) ** 0.4) < 2e-3
    assert (out / "figures" / "comparison_mc_circle.png").stat().st_size > 1000
    page = (out / "comparison.md").read_text()
    assert "## Monte-Carlo" in page and "figures/comparison_mc_circle.png" in page
    assert "figures/comparison_circle.png" in page and "not run" in page
    assert (out / "figures" / "comparison_circle.png").stat().st_size > 1000
    assert (out / "figures" / "comparison_summary.png").stat().st_size > 1000


def test_script_and_cli_entry():
    # The script runs as the README's main job does (its own process, no sys.path set-up).
    done = subprocess.run(
        [sys.executable, str(SCRIPT), "--help"], capture_output=True, text=True, check=True
    )
    assert "--full" in done.stdout and "--quiet" in done.stdout
    args = build_parser().parse_args(["compare", "--full", "--out", "x", "--quiet"])
    assert args.full and args.out == "x" and args.quiet and callable(args.run)


def test_readme_main_job_installs_what_the_study_needs():
    """On a fresh machine the README's main-job command must install the extras the study
    imports: its Monte-Carlo part flies ``rotoropt.sim.sweep``, which needs xarray and Dask
    (with ``pip install -e .`` alone it stopped with an ImportError)."""
    import re
    import tomllib

    root = Path(__file__).resolve().parents[1]
    line = next(
        text
        for text in (root / "README.md").read_text().splitlines()
        if text.startswith("pip install") and "studies/pid_vs_mpc.py" in text
    )
    extras = re.search(r"\.\[([^\]]*)\]", line)
    assert extras, line
    optional = tomllib.loads((root / "pyproject.toml").read_text())["project"]
    installed = " ".join(
        dep
        for extra in extras.group(1).split(",")
        for dep in optional["optional-dependencies"][extra]
    )
    for package in ("xarray", "dask"):
        assert package in installed, (package, line)
