"""``rotoropt tune``: JSON result, gains file readable by load_gains, exit status."""

import json

from rotoropt.cli import main
from rotoropt.pid._gains_file import load_gains


def test_tune_writes_gains_and_json(tmp_path, capsys):
    out = tmp_path / "gains.toml"
    status = main(
        ["tune", "hummingbird", "--duration", "0.3", "--max-iter", "2", "--no-compile"]
        + ["--out", str(out), "--json"]
    )
    captured = capsys.readouterr()
    result = json.loads(captured.out)
    assert status == (0 if result["feasible"] else 1)
    assert result["cost"] <= result["initial_cost"]
    assert "iter" in captured.err  # the live progress line goes to stderr
    gains = load_gains(out)
    assert gains["rate_p_roll"] == result["gains"]["rate_p_roll"]
    assert set(result["margins"]) >= {"roll rate", "north velocity", "yaw", "down"}
    # ipopt's status, honestly: two iterations cannot converge (issue 13, point 3).
    assert result["converged"] is False and result["status"] == "Maximum_Iterations_Exceeded"
    assert result["iterations"] == 2
    # The flags reached tune_pid through TuningOptions.
    assert result["options"]["duration"] == 0.3 and result["options"]["max_iter"] == 2
    assert result["options"]["compiled"] is False
