"""studies/identify.py in its short setting: it runs, writes its page and its numbers."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

STUDY = Path(__file__).parents[1] / "studies" / "identify.py"


def test_short_identification_study(tmp_path, capsys):
    spec = importlib.util.spec_from_file_location("identify_study", STUDY)
    study = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(study)
    assert study.main(["--out", str(tmp_path)]) == 0
    assert "[identify]" in capsys.readouterr().err
    summary = json.loads((tmp_path / "identification.json").read_text())
    assert [r["parameter"] for r in summary["parameters"]] == ["k_thrust", "k_torque", "I_xx",
                                                               "I_yy", "I_zz"]  # fmt: skip
    # 10 s of noisy, turbulent flight from a 5-10 % wrong start: every estimate within
    # 2 % of the truth (the full 60 s setting is the published acceptance case).
    assert all(abs(r["error_percent"]) < 2 for r in summary["parameters"])
    assert (tmp_path / "figures" / "identification_residuals.png").stat().st_size > 10_000
