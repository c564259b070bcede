"""TuningOptions: one frozen, validated set of tuner settings (issue 15)."""

import dataclasses
import json
import re

import pytest

import rotoropt
from rotoropt.tuning import TuningOptions
from rotoropt.tuning._scenarios import default_scenarios


def test_defaults_are_valid_and_frozen():
    options = TuningOptions()
    assert options.ms_max == 1.7 and options.objective == "itae"
    assert options.term_weights == (1.0, 1.0, 0.05, 1.0)
    with pytest.raises(dataclasses.FrozenInstanceError):
        options.max_iter = 3
    # JSON-ready, scenarios by name.
    text = json.dumps(TuningOptions(scenarios=default_scenarios()[:2])
                      .to_dict())  # fmt: skip
    assert '"step north-east"' in text


@pytest.mark.parametrize(
    ("field", "value", "message"),
    [
        ("objective", "iae", "objective = 'iae'"),
        ("ms_max", 1.0, "at least 1"),
        ("ms_max", -2.0, "ms_max = -2.0"),
        ("duration", 0.0, "duration = 0.0"),
        ("dt", float("nan"), "dt = nan"),
        ("max_iter", 2.5, "max_iter = 2.5"),
        ("multi_start", 0, "multi_start = 0"),
        ("bound_factor", 1.0, "bound_factor = 1.0"),
        ("effort_weight", -1.0, "effort_weight = -1.0"),
        ("saturation_weight", True, "saturation_weight = True"),
        ("robust", "yes", "robust = 'yes'"),
        ("ms_points", 1, "ms_points = 1"),
        ("tol", 0.0, "tol = 0.0"),
        ("scenarios", (), "scenarios = ()"),
        ("solver_options", [1], "solver_options = [1]"),
    ],
)
def test_bad_values_are_refused_by_name(field, value, message):
    with pytest.raises(ValueError, match=re.escape(message)):
        TuningOptions(**{field: value})


def test_dt_must_be_shorter_than_the_duration():
    with pytest.raises(ValueError, match="shorter than the duration 1.0"):
        TuningOptions(duration=1.0, dt=2.0)


def test_overrides_replace_fields_and_unknown_names_are_refused():
    base = TuningOptions(max_iter=7)
    changed = base.with_overrides(duration=2.0)
    assert changed.duration == 2.0 and changed.max_iter == 7 and base.duration == 3.0
    with pytest.raises(TypeError, match="unknown tuning option.*max_iters"):
        base.with_overrides(max_iters=3)
    # tune_pid refuses them the same way, before any model is built or compiled.
    with pytest.raises(TypeError, match="max_iters"):
        rotoropt.tune_pid("crazyflie", base, max_iters=3)
    with pytest.raises(ValueError, match="duration = -1"):
        rotoropt.tune_pid("crazyflie", base, duration=-1)


def test_compiled_is_the_one_name_and_compile_is_deprecated():
    assert TuningOptions(compiled=False).compiled is False
    with pytest.warns(DeprecationWarning, match="use compiled="):
        options = TuningOptions().with_overrides(compile=False)
    assert options.compiled is False
