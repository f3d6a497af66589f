"""Identification's pure parts: the regressor against the model, the estimator, the reference."""

import dataclasses

import numpy as np
import pytest
import yaml

from heli_core.config import ConfigError
from heli_core.excitation import ExcitationReference
from heli_core.identify import estimate as est
from heli_core.identify.regressor import PhysicalMap, base_parameters, regressor
from heli_core.model import Friction, Rig, coriolis_vector, gravity, input_map, mass_matrix
from heli_core.scenario import load_scenario, with_parameter_set

FRICTION = Friction((0.022, 0.0071, 0.022), (0.01, 0.002, 0.01), 0.01)


def test_the_regressor_times_the_base_parameters_is_eq_1(rig, rng):
    n = 200
    q = rng.uniform([-0.48, -0.55, -3], [0.6, 0.55, 3], (n, 3))
    dq, ddq, volts = rng.normal(size=(n, 3)), rng.normal(size=(n, 3)), rng.normal(size=(n, 2))
    lhs = (np.einsum("nij,nj->ni", mass_matrix(rig, q), ddq) + coriolis_vector(rig, q, dq)
           + gravity(rig, q) + FRICTION.torque(dq)
           - np.einsum("nij,nj->ni", input_map(rig, q), volts))
    y = regressor(q, dq, ddq, volts, FRICTION.coulomb_velocity_scale_rad_s)
    assert np.abs(y @ base_parameters(rig, FRICTION) - lhs).max() < 1e-12
    # every base parameter matters somewhere (a dropped term would leave its column zero)
    assert np.all(np.abs(y).max(axis=(0, 1)) > 0.1)


def test_the_physical_map_gives_the_rigs_base_parameters(params):
    pmap = PhysicalMap(params)
    other = dataclasses.replace(params, body_mass_kg=1.5, thrust_per_volt_n_per_v=0.1)
    for p in (params, other):
        beta = pmap.offset + pmap.jacobian @ pmap.theta_of(p, FRICTION)
        assert np.allclose(beta, base_parameters(Rig.from_params(p), FRICTION), rtol=1e-14,
                           atol=1e-15)
    theta = pmap.theta_of(other, FRICTION)
    assert pmap.params_of(theta) == other
    assert pmap.friction_of(theta, 0.01) == FRICTION


def _blocks(rng, n=4000, noise=0.01):
    x = rng.normal(size=(n, 3, 2))
    truth = np.array([2.0, 0.5])
    y = x @ truth + noise * rng.normal(size=(n, 3))
    return est.make_blocks(x, y, x, np.arange(n) // 100, np.ones(3)), truth


def test_the_estimator_recovers_a_linear_model_and_its_intervals_cover_95_percent(rng):
    covered = np.zeros(2)
    for _ in range(100):
        blocks, truth = _blocks(rng, n=2000)
        e = est.estimate(blocks, ("a", "b"), n_boot=200, seed=1)
        covered += (e.low < truth) & (truth < e.high)
        assert np.allclose(e.value, truth, rtol=1e-3)
        assert e.identifiable.all() and e.condition < 2.0
    assert np.all((covered >= 88) & (covered <= 100)), covered  # binomial(100, 0.95)
    again = est.estimate(blocks, ("a", "b"), n_boot=200, seed=1)  # seeded: the same interval
    assert np.array_equal(again.low, e.low) and np.array_equal(again.high, e.high)


def test_a_column_without_signal_is_named_not_identifiable(rng):
    x = rng.normal(size=(1000, 3, 2))
    x[..., 1] = 0.0
    blocks = est.make_blocks(x, x[..., 0], x, np.arange(1000) // 100, np.ones(3))
    with pytest.raises(est.NotIdentifiable, match="do not excite b"):
        est.estimate(blocks, ("a", "b"), n_boot=10, seed=0)


def test_a_noisy_parameter_is_not_identifiable_and_says_why(rng):
    x = rng.normal(size=(2000, 3, 2))
    x[..., 1] *= 1e-3  # hardly excited against the noise
    y = x @ np.array([1.0, 1.0]) + 0.05 * rng.normal(size=(2000, 3))
    e = est.estimate(est.make_blocks(x, y, x, np.arange(2000) // 100, np.ones(3)), ("a", "b"),
                     n_boot=200, seed=0)
    assert e.identifiable.tolist() == [True, False]
    assert "wider than 50%" in e.why_not["b"]


def test_the_excitation_is_smooth_deterministic_and_seeded():
    ref = ExcitationReference(np.deg2rad(-27.0), 0.0, seed=3)
    t = np.arange(0.0, ref.duration_s, 0.001)
    pos, vel, acc = ref.sample(t)
    assert np.abs(np.gradient(pos, 0.001, axis=0) - vel).max() < 1e-4
    assert np.abs(np.gradient(vel, 0.001, axis=0) - acc).max() < 1e-3
    assert np.allclose(pos[0], [np.deg2rad(-27.0), 0.0])
    assert np.array_equal(ExcitationReference(np.deg2rad(-27.0), 0.0, seed=3).sample(t)[0], pos)
    other = ExcitationReference(np.deg2rad(-27.0), 0.0, seed=4).sample(t)[0]
    assert np.abs(other - pos).max() > np.deg2rad(2.0)  # another seed, other phases


def test_the_excite_scenario_keeps_every_rule():
    loaded = load_scenario("excite")
    assert all(ok for _, ok, _ in loaded.consistency())
    assert loaded.scenario.duration_s == pytest.approx(loaded.reference().duration_s)


def _identified_set(tmp_path, body_mass_kg=1.44):
    from importlib import resources
    shipped = resources.files("heli_core") / "data" / "params" / "quanser_body_heavy.yaml"
    data = yaml.safe_load(shipped.read_text())
    data["name"] = "lab_rig"
    data["values"]["body_mass_kg"] = {"value": body_mass_kg, "source": "identified from x, today"}
    data["friction"] = {
        "viscous_n_m_s_per_rad": {"value": [0.04, 0.01, 0.04], "source": "identified"},
        "coulomb_n_m": {"value": [0.03, 0.006, 0.03], "source": "identified"},
        "coulomb_velocity_scale_rad_s": {"value": 0.01, "source": "nominal"}}
    path = tmp_path / "lab_rig.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def test_a_parameter_set_with_friction_puts_a_scenario_on_its_rig(tmp_path):
    path = _identified_set(tmp_path)
    loaded = with_parameter_set(load_scenario(), path)
    assert loaded.parameters.params.body_mass_kg == 1.44
    assert loaded.scenario.friction.coulomb_n_m == (0.03, 0.006, 0.03)
    assert "lab_rig" in loaded.reasons["friction.coulomb_n_m"]


def test_a_set_that_breaks_a_rule_is_refused_with_the_rules_name(tmp_path):
    path = _identified_set(tmp_path, body_mass_kg=1.2)  # counterweight-heavy
    with pytest.raises(ConfigError, match="rule: rests on its table at 0 V"):
        with_parameter_set(load_scenario(), path)


@pytest.mark.parametrize("body_mass_kg, refusal", [
    (1.30, r"\(rule: rests on its table at 0 V\)")])
def test_identify_names_the_estimate_behind_an_unphysical_set(body_mass_kg, refusal):
    """Counterweight-heavy: refused (hovering beyond the saturation, and a set that breaks
    only a scenario's rule, which is written: tests/test_identify_warnings.py)."""
    from heli_core.identify.regressor import PHYSICAL_NAMES
    from heli_sil.evaluation.identification import Identification, check_rules
    nominal = load_scenario("excite", check=False)  # the set's rules, not the scenario's
    pmap = PhysicalMap(nominal.parameters.params)
    theta = pmap.theta_of(nominal.parameters.params, nominal.scenario.friction)
    theta[0] = body_mass_kg
    e = est.Estimate(PHYSICAL_NAMES, theta, 0.99 * theta, 1.01 * theta, np.eye(8), 10.0,
                     np.ones(8, dtype=bool), {}, 100, 10)
    ident = Identification(("b1",), e, theta, None, theta, {}, pmap, 0.01, (),
                           np.zeros((3, 3)), np.zeros(3))
    with pytest.raises(ConfigError, match=f"{refusal}.*body_mass_kg = {body_mass_kg:g}"):
        check_rules(ident, nominal)


def test_a_scenario_that_names_a_set_file_finds_it_beside_itself(tmp_path, monkeypatch):
    _identified_set(tmp_path)
    text = load_scenario().path.read_text().replace(
        "value: quanser_body_heavy", "value: lab_rig.yaml")
    (tmp_path / "lab.yaml").write_text(text)
    monkeypatch.chdir("/")  # not the scenario's folder
    loaded = load_scenario(tmp_path / "lab.yaml")
    assert loaded.parameters.name == "lab_rig"
    assert loaded.scenario.friction.viscous_n_m_s_per_rad == (0.04, 0.01, 0.04)
