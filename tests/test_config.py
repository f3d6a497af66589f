from pathlib import Path

import pytest
import yaml

from heli_core.config import ConfigError
from heli_core.params import MEASURED, HeliParams, builtin_parameter_sets, load_parameter_set
from heli_core.scenario import default_scenario_path, load_scenario, with_overrides


def test_the_shipped_body_heavy_set_loads_with_a_source_for_every_value():
    assert {"quanser_body_heavy", "quanser_2007", "jmpc_older"} <= set(builtin_parameter_sets())
    ps = load_parameter_set("quanser_body_heavy")
    assert ps.params.imbalance_kg_m == pytest.approx(1.426 * 0.6604 - 1.924 * 0.4699)
    assert all(ps.sources.get(f"values.{k}") for k in MEASURED)


@pytest.mark.parametrize("name,hover", [("quanser_2007", "-2.52"), ("jmpc_older", "-7.46")])
def test_sets_that_would_fly_up_at_zero_volts_are_refused_naming_the_rule(name, hover):
    with pytest.raises(ConfigError, match=rf"{name}' refused \(rule: rests on its table at 0 V\)"
                       rf": .*counterweight-heavy.*hover voltage {hover} V"):
        load_parameter_set(name)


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


def test_a_whole_body_mass_step_is_refused_by_the_hover_rule(tmp_path):
    path = write_variant(tmp_path, lambda d: d["mass_step"].update(
        interpretation="body_mass_fraction"))
    with pytest.raises(ConfigError, match=r"refused: hover inside the saturation margin: hover "
                       r"voltage per motor \+2.35 V before and \+12.8\d V after"):
        load_scenario(path)


def test_a_friction_that_holds_the_body_up_is_refused_by_the_rest_rule(tmp_path):
    path = write_variant(tmp_path, lambda d: d["friction"]["coulomb_n_m"].update(
        value=[0.5, 0.002, 0.01]))
    with pytest.raises(ConfigError, match="refused: rests on its table at 0 V: Coulomb friction"):
        load_scenario(path)


def test_a_disturbance_that_lifts_the_resting_body_is_refused_by_the_lift_rule(tmp_path):
    """A variance of 1 N^2 m^2 (std 1 N m, bound 3 N m against 0.328 N m on the table) lifts
    the body by about 5.8e-3 rad, beyond one encoder count; the refusal names the remedy."""
    path = write_variant(tmp_path, lambda d: d["disturbance"]["value"].update(value=1.0))
    with pytest.raises(ConfigError, match=r"refused: the disturbance cannot lift the resting "
                       r"body off its table: draws up to the disturbance bound \(3\.000 N m\) "
                       r".*lift the body by at most 5\.8\de-03 rad.*remedy: --param "
                       r"disturbance\.value=0\.0119\b"):
        load_scenario(path)


@pytest.mark.parametrize("edit,found", [
    (lambda d: d["reference"]["radius_pitch_deg"].update(value=40.0),
     "the reference spans elevation -40.0 to"),
    (lambda d: d["reference"]["period_s"].update(value=3.0), "V per motor"),
])
def test_a_reference_beyond_the_rig_is_refused_by_the_authority_rule(tmp_path, edit, found):
    with pytest.raises(ConfigError, match=rf"refused: authority left to track: .*{found}"):
        load_scenario(write_variant(tmp_path, edit))


@pytest.mark.parametrize("edit,remedy", [
    (lambda d: d["reference"]["radius_yaw_deg"].update(value=32.0),  # 26.4 deg of roll
     r"remedy: --param hover_margin_fraction=0\.17 \(the largest margin this need fits; the "
     r"margin is used only by these rules, it changes nothing in a run\) or a smaller "
     r"reference \(--param reference\.radius_yaw_deg=\.\.\., or a longer reference\.period_s"),
    (lambda d: d["reference"]["radius_pitch_deg"].update(value=40.0),
     r"remedy: the reference leaves the elevation range past the lower stop \(-27\.5 deg\) "
     r"and the upper stop \(\+36\.0 deg\): a smaller one \(--param "
     r"reference\.radius_pitch_deg=\.\.\.\)"),
    (lambda d: d["reference"]["period_s"].update(value=3.0),
     r"remedy: a smaller reference .*: this need exceeds the saturation \(5 V\) and the roll "
     r"stop \(32 deg\), with no margin at all"),
])
def test_the_authority_rule_names_its_remedy(tmp_path, edit, remedy):
    path = write_variant(tmp_path, edit)
    with pytest.raises(ConfigError, match=rf"authority left to track: [^;]*; [^;]*; {remedy}"):
        load_scenario(path)


def test_the_margin_the_authority_rule_names_is_accepted_and_the_next_is_not(tmp_path):
    """1 - 26.4 / 32 = 0.175: the quoted 0.17 (rounded down) lets the need fit, 0.18 not."""
    base = load_scenario(write_variant(tmp_path, lambda d: d["reference"][
        "radius_yaw_deg"].update(value=32.0)), check=False)
    with_overrides(base, {"hover_margin_fraction": 0.17})
    with pytest.raises(ConfigError, match="hover_margin_fraction=0.17 "):
        with_overrides(base, {"hover_margin_fraction": 0.18})


def test_a_start_beyond_the_stops_is_refused(tmp_path):
    path = write_variant(tmp_path, lambda d: d["initial_posture_deg"].update(
        value=[-30.0, 0.0, 0.0]))
    with pytest.raises(ConfigError, match="initial posture inside the stops"):
        load_scenario(path)


def test_paper_scenario_meets_every_rule(paper):
    before, after = paper.hover_volts()
    assert before == pytest.approx(2.3534, abs=1e-3)
    assert after == pytest.approx(before * 1.178, rel=1e-9)  # 17.8 % more weight at point C
    assert 0.0 < before < after < 4.0
    assert paper.added_mass_kg() == pytest.approx(0.178 * 0.037637 / 0.6604, rel=1e-3)
    assert all(ok for _, ok, _ in paper.consistency())


def test_the_rules_look_at_one_period_per_mass_regime_and_miss_nothing():
    import numpy as np

    from heli_core.scenario import with_overrides
    loaded = with_overrides(load_scenario(), {"duration_s": 300.0})
    s = loaded.scenario
    every = np.arange(s.n_samples, dtype=np.float64) * s.sample_time_s
    few = loaded.rule_times_s()
    assert len(few) < len(every) / 5
    for a, b in zip(loaded.tracking_need(few), loaded.tracking_need(every), strict=True):
        assert np.abs(a).max() == pytest.approx(np.abs(b).max(), rel=1e-12)
    pos_few = loaded.reference().sample(few)[0]
    pos_all = loaded.reference().sample(every)[0]
    assert pos_few.min(axis=0) == pytest.approx(pos_all.min(axis=0), rel=1e-12)
    assert pos_few.max(axis=0) == pytest.approx(pos_all.max(axis=0), rel=1e-12)
