"""The tune_pid study runs (short setting) and its outputs say what they should."""

import importlib.util
import json
from pathlib import Path

from rotoropt.pid._gains_file import load_gains

STUDY = Path(__file__).parents[1] / "studies" / "tune_pid.py"


def test_study_short_setting(tmp_path, capsys):
    spec = importlib.util.spec_from_file_location("tune_pid_study", STUDY)
    study = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(study)
    assert study.main(["--out", str(tmp_path)]) == 0
    assert "[tune_pid]" in capsys.readouterr().err  # progress lines
    result = json.loads((tmp_path / "tune_pid.json").read_text())
    (row,) = result["rows"]
    assert row["after"]["cost"] < row["before"]["cost"]
    # The plant-input Ms, what the tuner bounds (the whole cascade closed but one channel),
    # holds the bound; 1e-6 is ipopt's constraint tolerance.
    assert row["after"]["ms_max"] <= 1.7 + 1e-6 and row["after"]["all_stable"]
    assert row["after"]["disk_margin"] > 0 and row["after"]["loop_ms_max"] > 1.0
    assert row["baselines"] and row["baselines"][0]["method"] == "nelder-mead"
    gains = load_gains(tmp_path / "gains" / "crazyflie-tuned.toml")
    assert gains["rate_p_roll"] == row["result"]["gains"]["rate_p_roll"]
    for kind in ("steps", "bode"):
        assert (tmp_path / "figures" / f"tune_crazyflie_{kind}.png").stat().st_size > 1000
    text = (tmp_path / "tune_pid.md").read_text()
    assert "| crazyflie | tuned |" in text
    # Held-out flights, none in the objective (issue 13, point 4).
    assert [c["check"] for c in row["checks"]] == [
        "circle 0.2 Hz, no drag",
        "2 m step",
        "circle, mass +20 %",
        "circle 2.6 s",
        "figure-eight at the tilt limit",
        "2 m step, inertia +20 %",
    ]
    assert all(c[w]["rmse_mm"] > 0 for c in row["checks"] for w in ("default", "tuned"))
    assert "| crazyflie | 2 m step |" in text
    # Every check has its verdict, computed from the two flights' judged figure.
    for check in row["checks"]:
        d, t = check["default"][check["judged"]], check["tuned"][check["judged"]]
        if d is not None and t is not None and t > 1.1 * d and t >= 0.1:
            assert check["verdict"].startswith("worse by")
        assert check["verdict"] in text
    # ipopt's own status, as tune_pid reports it (6 iterations: not converged here).
    assert row["result"]["status"] in text and "iterations" in text
