"""The trim-and-modes study runs (short setting) and its outputs say what they should."""

import importlib.util
import json
from pathlib import Path

STUDY = Path(__file__).parents[1] / "studies" / "trim_and_modes.py"


def test_study_short_setting(tmp_path, capsys):
    spec = importlib.util.spec_from_file_location("trim_and_modes_study", STUDY)
    study = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(study)
    assert study.main(["--out", str(tmp_path)]) == 0
    assert "[trim_and_modes]" in capsys.readouterr().err  # progress lines
    result = json.loads((tmp_path / "trim_and_modes.json").read_text())
    for row in result["hover"]:
        assert row["residual"] < 1e-9 and row["thrust_margin"] > 1 and row["acai"] > 0
    powers = [row["power"] for row in result["forward"]]
    assert powers[-1] > powers[len(powers) // 2]  # rising at the top of the sweep
    pnpnpn, ppnnpn = result["failures"]["PNPNPN"], result["failures"]["PPNNPN"]
    assert not any(row["controllable"] for row in pnpnpn["failures"])
    assert sum(row["controllable"] for row in ppnnpn["failures"]) == 4
    assert (tmp_path / "figures" / "trim_forward_power.png").stat().st_size > 1000
    assert (tmp_path / "figures" / "trim_pole_map.png").stat().st_size > 1000
    assert "| hexacopter | 6 |" in (tmp_path / "trim_and_modes.md").read_text()
