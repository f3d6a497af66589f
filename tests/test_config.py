from pathlib import Path

import pytest
import yaml

from heli_core.config import ConfigError
from heli_core.params import HeliParams, builtin_parameter_sets, load_parameter_set
from heli_core.scenario import default_scenario_path, load_scenario


def test_shipped_sets_load_with_a_source_for_every_value():
    assert {"quanser_2007", "jmpc_older"} <= set(builtin_parameter_sets())
    for name in builtin_parameter_sets():
        ps = load_parameter_set(name)
        assert all(ps.sources.get(f"values.{k}") for k in ("body_mass_kg", "arm_body_m"))


@pytest.mark.parametrize("field,value,message", [
    ("body_mass_kg", -1.0, "body_mass_kg must be a finite number > 0"),
    ("arm_body_m", float("nan"), "arm_body_m must be a finite number > 0"),
    ("elevation_rest_deg", 10.0, "elevation_rest_deg must lie in"),
])
def test_bad_parameter_values_are_rejected_by_name(params, field, value, message):
    values = {f: getattr(params, f) for f in HeliParams.__dataclass_fields__}
    values[field] = value
    with pytest.raises(ConfigError, match=message):
        HeliParams(**values)


def write_variant(tmp_path: Path, edit) -> Path:
    data = yaml.safe_load(default_scenario_path().read_text())
    edit(data)
    path = tmp_path / "variant.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


@pytest.mark.parametrize("edit,message", [
    (lambda d: d.update(sample_time_s="fast"), "sample_time_s must be a number"),
    (lambda d: d.update(duration_s=float("inf")), "duration_s must be finite"),
    (lambda d: d.update(substepz=3), r"unknown key\(s\) substepz"),
    (lambda d: d["mass_step"].update(interpretation="half"),
     "mass_step.interpretation must be one of"),
    (lambda d: d["lqr"].update(r_weights=[5]), "lqr.r_weights must have 2 entries"),
    (lambda d: d["disturbance"].pop("meaning"), "missing key disturbance.meaning"),
    (lambda d: d["friction"].update(coulomb_n_m=[0.1, -1, 0]),
     "friction coulomb_n_m must be 3 finite"),
    (lambda d: d.update(parameter_set="nope"), "unknown parameter set 'nope'"),
])
def test_bad_scenarios_are_rejected_with_the_value_named(tmp_path, edit, message):
    with pytest.raises(ConfigError, match=message):
        load_scenario(write_variant(tmp_path, edit))


def test_a_whole_body_mass_step_is_infeasible(tmp_path):
    path = write_variant(tmp_path, lambda d: d["mass_step"].update(
        interpretation="body_mass_fraction"))
    with pytest.raises(ConfigError,
                       match=r"infeasible: hover voltage after the mass step is \+7.09 V"):
        load_scenario(path)


def test_the_older_set_is_infeasible_at_5_volts(tmp_path):
    path = write_variant(tmp_path, lambda d: d.update(parameter_set="jmpc_older"))
    with pytest.raises(ConfigError, match="before the mass step is -7.4"):
        load_scenario(path)


def test_paper_scenario_is_feasible(paper):
    before, after = paper.hover_volts()
    assert before == pytest.approx(-2.519, abs=1e-3)
    assert abs(after) < 4.0
    assert paper.added_mass_kg() == pytest.approx(0.178 * 0.040281 / 0.6604, rel=1e-3)
