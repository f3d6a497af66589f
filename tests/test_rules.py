"""The load-time physical rules (heli_core.scenario.LoadedScenario.consistency) at their edges.

Every clause of every rule, with a value just inside and one just outside its limit, on each
side that has one: the elevation stops (lower and upper), the roll stops (left and right),
the friction at the stop where gravity pulls least (the upper, or the lower when that is the
steeper one), the hover before and after the mass step, the disturbance on the table (its
bound against the weight torque there, and else the simulated lift against one encoder
count). Each pair fails when its clause is removed or evaluated at the wrong place.
"""

from dataclasses import replace
from importlib import resources

import numpy as np
import pytest
import yaml

from heli_core import table_lift
from heli_core.scenario import (
    DisturbanceMeaning,
    LoadedScenario,
    MassStepMeaning,
    load_scenario,
    with_parameter_set,
)

EPS = 1e-6  # relative: "just" inside or outside


def verdict(loaded: LoadedScenario, rule: str) -> tuple[bool, str]:
    (found,) = [(ok, text) for name, ok, text in loaded.consistency() if name == rule]
    return found


def variant(paper: LoadedScenario, params=None, **scenario) -> LoadedScenario:
    """The paper's scenario with settings (and rig constants) replaced, unchecked."""
    parameters = paper.parameters
    if params:
        parameters = replace(parameters, params=replace(parameters.params, **params))
    return replace(paper, scenario=replace(paper.scenario, **scenario), parameters=parameters)


def posture(theta=-27.0, phi=0.0):
    return {"initial_posture_deg": (theta, phi, 0.0)}


# rule 4: the initial posture inside the stops
@pytest.mark.parametrize("side,inside,outside", [
    ("lower elevation stop", posture(-27.5 + 0.01), posture(-27.5 - 0.01)),
    ("upper elevation stop", posture(36.0 - 0.01), posture(36.0 + 0.01)),
    ("roll stop, right", posture(phi=32.0 - 0.01), posture(phi=32.0 + 0.01)),
    ("roll stop, left", posture(phi=-32.0 + 0.01), posture(phi=-32.0 - 0.01)),
])
def test_the_initial_posture_rule_at_each_stop(paper, side, inside, outside):
    rule = "initial posture inside the stops"
    assert verdict(variant(paper, **inside), rule)[0], side
    assert not verdict(variant(paper, **outside), rule)[0], side


# rule 3: authority left to track
def reference(paper, **values):
    return {"reference": replace(paper.scenario.reference, **values)}


def test_the_reference_inside_the_elevation_stops_at_both_ends(paper):
    """The circle of radius 20 deg moved down onto the lower stop, then up onto the upper."""
    rule = "authority left to track"
    for center, side in ((-7.5, "lower"), (16.0, "upper")):
        step = 0.01 if side == "upper" else -0.01
        inside = variant(paper, **reference(paper, center_pitch_deg=center - step))
        outside = variant(paper, **reference(paper, center_pitch_deg=center + step))
        assert verdict(inside, rule)[0], (side, verdict(inside, rule)[1])
        ok, text = verdict(outside, rule)
        assert not ok and "the reference spans elevation" in text, side


@pytest.mark.parametrize("direction,side", [(1, "right (positive)"), (-1, "left (negative)")])
def test_the_roll_the_reference_needs_on_either_side(paper, direction, side):
    """Counter-clockwise, the largest roll is positive; clockwise, negative: the rule must
    bound its size on both sides (a check of the largest value alone passes the second)."""
    rule = "authority left to track"
    loaded = variant(paper, **reference(paper, direction=direction))
    roll_deg = np.rad2deg(loaded.tracking_need()[1])
    assert np.sign(roll_deg[np.argmax(np.abs(roll_deg))]) == direction  # the side named
    stop = np.abs(roll_deg).max() / (1.0 - paper.scenario.hover_margin_fraction)
    inside = variant(paper, params={"roll_stop_deg": stop * (1 + EPS)},
                     **reference(paper, direction=direction))
    outside = variant(paper, params={"roll_stop_deg": stop * (1 - EPS)},
                      **reference(paper, direction=direction))
    assert verdict(inside, rule)[0], side
    assert not verdict(outside, rule)[0], side


def test_the_volts_the_reference_needs_inside_the_margin(paper):
    rule = "authority left to track"
    need = paper.tracking_need()[0].max()
    saturation = need / (1.0 - paper.scenario.hover_margin_fraction)
    assert verdict(variant(paper, saturation_volts=saturation * (1 + EPS)), rule)[0]
    assert not verdict(variant(paper, saturation_volts=saturation * (1 - EPS)), rule)[0]


# rule 2: the hover inside the saturation margin, before and after the mass step
def test_the_hover_after_the_step_inside_the_margin(paper):
    rule = "hover inside the saturation margin"
    before, after = paper.hover_volts()
    assert before < after  # the step adds weight: after the step is the binding side
    saturation = after / (1.0 - paper.scenario.hover_margin_fraction)
    assert verdict(variant(paper, saturation_volts=saturation * (1 + EPS)), rule)[0]
    assert not verdict(variant(paper, saturation_volts=saturation * (1 - EPS)), rule)[0]


def test_the_hover_before_the_step_must_need_thrust(paper):
    """A rig a hair counterweight-heavy (hover below 0 V) made body-heavy by the step's mass:
    only the hover before the step is outside (0, limit]."""
    p = paper.parameters.params
    balanced_body_kg = p.counterweight_mass_kg * p.arm_counterweight_m / p.arm_body_m
    step = {"mass_step": replace(paper.scenario.mass_step, value=0.01,
                                 interpretation=MassStepMeaning.ADDED_MASS_KG)}
    rule = "hover inside the saturation margin"
    for factor, holds in ((1 + EPS, True), (1 - EPS, False)):
        loaded = variant(paper, params={"body_mass_kg": balanced_body_kg * factor}, **step)
        before, after = loaded.hover_volts()
        assert after > 0.0 and np.sign(before) == (1 if holds else -1)
        assert verdict(loaded, rule)[0] == holds, (factor, verdict(loaded, rule)[1])


# rule 1: rests on its table at 0 V
def test_the_rig_must_be_body_heavy(paper):
    p = paper.parameters.params
    balanced_body_kg = p.counterweight_mass_kg * p.arm_counterweight_m / p.arm_body_m
    rule = "rests on its table at 0 V"
    alone = {**friction(paper, 0.0), "disturbance": replace(paper.scenario.disturbance,
                                                            value=0.0)}  # this clause only
    heavy = variant(paper, params={"body_mass_kg": balanced_body_kg * (1 + EPS)}, **alone)
    light = variant(paper, params={"body_mass_kg": balanced_body_kg * (1 - EPS)}, **alone)
    assert verdict(heavy, rule)[0]
    ok, text = verdict(light, rule)
    assert not ok and "counterweight-heavy" in text


def friction(paper, coulomb_elevation_n_m):
    f = paper.scenario.friction
    return {"friction": replace(f, coulomb_n_m=(coulomb_elevation_n_m, *f.coulomb_n_m[1:]))}


@pytest.mark.parametrize("upper_stop_deg,where", [(36.0, "upper"), (10.0, "lower")])
def test_friction_cannot_hold_the_body_at_the_stop_where_gravity_pulls_least(
        paper, upper_stop_deg, where):
    """Gravity's pull m g l cos(theta) is least at the stop farther from level: the upper
    one (36 deg) on the rig as built, the lower one (-27.5 deg) with an upper stop at 10."""
    rule = "rests on its table at 0 V"
    p = replace(paper.parameters.params, elevation_upper_stop_deg=upper_stop_deg)
    stop_deg = {"upper": upper_stop_deg, "lower": p.elevation_rest_deg}[where]
    other_deg = {"upper": p.elevation_rest_deg, "lower": upper_stop_deg}[where]
    assert abs(stop_deg) > abs(other_deg)
    pull = paper.rigs()[0].gravity_moment_n_m * np.cos(np.deg2rad(stop_deg))
    stops = {"elevation_upper_stop_deg": upper_stop_deg}
    assert verdict(variant(paper, params=stops, **friction(paper, pull * (1 - EPS))), rule)[0]
    ok, text = verdict(variant(paper, params=stops, **friction(paper, pull * (1 + EPS))), rule)
    assert not ok and f"at the {where} stop" in text, text


# rule 1b: the disturbance cannot lift the resting body off its table
LIFT_RULE = "the disturbance cannot lift the resting body off its table"


def with_std(loaded, std_n_m, meaning=DisturbanceMeaning.STD):
    value = std_n_m**2 if meaning is DisturbanceMeaning.VARIANCE else std_n_m
    return replace(loaded, scenario=replace(loaded.scenario, disturbance=replace(
        loaded.scenario.disturbance, value=value, meaning=meaning)))


def on_table_n_m(loaded):
    return loaded.rigs()[0].gravity_moment_n_m * np.cos(np.deg2rad(-27.5))


def test_a_bound_below_the_weight_torque_holds_without_simulation(paper, monkeypatch):
    """Just inside, the rule holds on the numbers alone (the simulation is not run); just
    outside, the plant decides: the nominal rig is lifted by far less than a count."""
    std = on_table_n_m(paper) / paper.scenario.disturbance.bound_sigmas
    with monkeypatch.context() as mp:
        mp.setattr(table_lift, "table_lift_rad", lambda *a, **k: pytest.fail("simulated"))
        ok, text = verdict(with_std(paper, std * (1 - EPS)), LIFT_RULE)
    assert ok and "is below the weight torque on the table" in text, text
    ok, text = verdict(with_std(paper, std * (1 + EPS)), LIFT_RULE)
    assert ok and "simulated 20 s at 0 V" in text, text


def test_the_simulated_lift_against_one_encoder_count(paper, monkeypatch):
    """The lift of a 1.5 % lighter rig under a 0.6 N m disturbance, against a count set just
    above and just below it: the rule compares the plant's lift, not the bound."""
    loaded = with_std(variant(paper, params={"body_mass_kg": 1.426 * 0.985}), 0.6)
    lift = table_lift.table_lift_rad(loaded.plant_config(), loaded.scenario.seed)
    assert lift > table_lift.ELEVATION_COUNT_RAD  # lifted by more than a count, at the seed
    for count, holds in ((lift * (1 + EPS), True), (lift * (1 - EPS), False)):
        monkeypatch.setattr(table_lift, "ELEVATION_COUNT_RAD", count)
        assert verdict(loaded, LIFT_RULE)[0] == holds, count


def lighter_set(tmp_path, factor):
    """A written copy of quanser_body_heavy with the body mass times ``factor``."""
    shipped = resources.files("heli_core") / "data" / "params" / "quanser_body_heavy.yaml"
    data = yaml.safe_load(shipped.read_text())
    data["name"] = "lighter"
    data["values"]["body_mass_kg"]["value"] *= factor
    path = tmp_path / "lighter.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def test_a_lighter_rig_rests_on_its_table_under_the_papers_disturbance(tmp_path):
    """Bodies lighter than 0.9967 x nominal: the paper's bound (0.3 N m) exceeds their weight
    torque on the table, and they rest there all the same (lifted by micro-radians)."""
    paper = load_scenario("paper")
    one_percent = with_parameter_set(paper, lighter_set(tmp_path, 0.99))  # every rule holds
    assert all(ok for _, ok, _ in one_percent.consistency())
    lighter = with_parameter_set(paper, lighter_set(tmp_path, 0.985), check=False)
    assert 3 * 0.1 > on_table_n_m(lighter)  # the old rule refused it
    for rule in ("rests on its table at 0 V", LIFT_RULE):
        ok, text = verdict(lighter, rule)
        assert ok, text
    lift = table_lift.table_lift_rad(lighter.plant_config(), lighter.scenario.seed)
    assert 0.0 < lift < 1e-4, lift  # lifted, by micro-radians


@pytest.mark.parametrize("meaning", [DisturbanceMeaning.STD, DisturbanceMeaning.VARIANCE])
def test_a_disturbance_that_lifts_the_body_is_refused_with_its_remedy(tmp_path, meaning):
    """0.6 N m on the 1.5 % lighter rig: refused; the remedy's value, applied, is accepted."""
    lighter = with_parameter_set(load_scenario("paper"), lighter_set(tmp_path, 0.985),
                                 check=False)
    noisy = with_std(lighter, 0.6, meaning)
    ok, text = verdict(noisy, LIFT_RULE)
    std_max = on_table_n_m(lighter) / 3
    std, value = table_lift.largest_carried(noisy.plant_config(), noisy.scenario.disturbance)
    assert std == pytest.approx(std_max, rel=1e-12)
    assert not ok and f"std {std_max:.4g} N m" in text, text
    assert f"set disturbance.value to at most {value:.4g} in the scenario file" in text, text
    exact = std_max**2 if meaning is DisturbanceMeaning.VARIANCE else std_max
    assert 0.99 * exact < value <= exact, (value, exact)
    assert f"as a {meaning.value}" in text
    remedied = replace(lighter, scenario=replace(lighter.scenario, disturbance=replace(
        lighter.scenario.disturbance, value=value, meaning=meaning)))
    ok, text = verdict(remedied, LIFT_RULE)
    assert ok and "is below the weight torque" in text, text
