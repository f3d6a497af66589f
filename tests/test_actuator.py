"""The rig's actuator options (issue 32): the motors' lag, dead band and thrust curve.

Physics checked against physics: the lag's response to a held step against its closed form,
the actuated step against the same step at a hundred times finer sub-steps, the static curve
against its inverse and its slope against a finite difference, the thrust along a command
history against the plant's own, and the options all zero against the paper's step, bit for
bit.
"""

import dataclasses
import math
from importlib import resources

import numpy as np
import pytest
import yaml

from heli_core import actuator, kernels
from heli_core.config import ConfigError
from heli_core.params import IDEAL_ACTUATOR, RigActuator, load_parameter_set
from heli_core.plant import Plant
from heli_core.scenario import load_scenario, with_parameter_set

MOTORS = RigActuator(lag_time_constant_s=0.06, dead_band_volts=0.25,
                     thrust_curvature_per_v=0.05)


def on(paper, act):
    return dataclasses.replace(paper.plant_config(), actuator=act, disturbance_std_n_m=0.0,
                               disturbance_bound_n_m=0.0)


def test_the_options_all_zero_are_the_papers_step_bit_for_bit(paper, rng):
    cfg = paper.plant_config()
    c = kernels.constants(cfg.rig_at(0.0), cfg.friction)
    x0 = np.column_stack([rng.uniform(-0.4, 0.5, (20, 3)), rng.normal(size=(20, 3))])
    x0[:, 1] = np.clip(x0[:, 1], -0.5, 0.5)
    u, d = rng.uniform(-5, 5, (20, 2)), rng.normal(0, 0.1, (20, 3))
    plain, actuated = x0.copy(), x0.copy()
    kernels.step(c, cfg.stops.lower, cfg.stops.upper, plain, u, d, 0.0025, 4)
    actuator.step_actuated(c, np.zeros(3), cfg.stops.lower, cfg.stops.upper, actuated,
                           np.zeros((20, 2)), u, d, 0.0025, 4)
    np.testing.assert_array_equal(plain, actuated)
    assert paper.parameters.actuator is IDEAL_ACTUATOR and cfg.actuator.ideal


def test_the_thrust_lags_a_held_command_as_the_first_order_closed_form(paper):
    lag = RigActuator(lag_time_constant_s=0.06)
    plant = Plant(on(paper, lag), np.deg2rad([-27.5, 0.0, 0.0]), np.random.default_rng(0))
    for k in range(1, 31):
        plant.step(np.array([3.0, 2.0]))
        t = k * 0.01
        expected = np.array([3.0, 2.0]) * (1.0 - math.exp(-t / 0.06))
        np.testing.assert_allclose(plant.thrust_volts, expected, rtol=0, atol=1e-12)


def test_the_actuated_step_converges_to_a_hundred_times_finer_one(paper):
    cfg = on(paper, MOTORS)
    c = kernels.constants(cfg.rig_at(0.0), cfg.friction)
    act = np.array(MOTORS.as_array())
    x_coarse = np.array([[0.1, 0.05, 0.0, 0.2, -0.3, 0.1]])
    x_fine = x_coarse.copy()
    a_coarse, a_fine = np.array([[2.0, 2.5]]), np.array([[2.0, 2.5]])
    lo, hi = cfg.stops.lower, cfg.stops.upper
    for k in range(200):  # 2 s of a varying command
        u = np.array([[2.6 + 0.8 * math.sin(5 * k * 0.01), 2.6 - 0.8 * math.sin(3 * k * 0.01)]])
        d = np.zeros((1, 3))
        actuator.step_actuated(c, act, lo, hi, x_coarse, a_coarse, u, d, 0.0025, 4)
        actuator.step_actuated(c, act, lo, hi, x_fine, a_fine, u, d, 0.000025, 400)
    np.testing.assert_allclose(a_coarse, a_fine, atol=1e-12)  # the lag is solved exactly
    assert np.max(np.abs(x_coarse - x_fine)[0, :3]) < 1e-6, x_coarse - x_fine


def test_a_command_inside_the_dead_band_leaves_the_body_on_its_table(paper):
    band = RigActuator(dead_band_volts=0.5)
    rest = np.deg2rad([-27.5, 0.0, 0.0])
    plant = Plant(on(paper, band), rest, np.random.default_rng(0))
    for _ in range(100):
        plant.step(np.array([0.5, 0.5]))  # at the band's edge: no thrust
    assert plant.on_lower_stop and np.all(plant.thrust_volts == 0.0)
    # the same command without the dead band turns the thrust on at once
    ideal = Plant(on(paper, IDEAL_ACTUATOR), rest, np.random.default_rng(0))
    ideal.step(np.array([0.5, 0.5]))
    assert np.all(ideal.thrust_volts == 0.5)


def test_the_static_curve_and_its_inverse_and_slope(rng):
    for volts in rng.uniform(-5, 5, 200):
        u = MOTORS.thrust_volts(volts)
        assert actuator.static_thrust_volts(np.array(MOTORS.as_array()), volts) == \
            pytest.approx(u, abs=1e-15)
        if abs(volts) > MOTORS.dead_band_volts:
            assert MOTORS.command_volts(u) == pytest.approx(volts, abs=1e-12)
            h = 1e-6
            fd = (MOTORS.thrust_volts(volts + h) - MOTORS.thrust_volts(volts - h)) / (2 * h)
            assert MOTORS.slope(volts) == pytest.approx(fd, rel=1e-6)
        else:
            assert u == 0.0
    v = rng.uniform(-5, 5, (50, 2))
    np.testing.assert_allclose(actuator.static_curve(MOTORS, v),
                               np.vectorize(MOTORS.thrust_volts)(v), atol=1e-15)
    u = actuator.static_curve(MOTORS, v)
    back = actuator.command_curve(MOTORS, u)
    outside = np.abs(v) > MOTORS.dead_band_volts
    np.testing.assert_allclose(back[outside], v[outside], atol=1e-12)


def test_the_thrust_along_a_command_history_is_the_plants(paper, rng):
    cfg = on(paper, MOTORS)
    plant = Plant(cfg, np.deg2rad([0.0, 0.0, 0.0]), np.random.default_rng(0))
    volts = 2.6 + 0.3 * rng.normal(size=(300, 2))
    seen = np.empty((300, 2))
    for k in range(300):
        seen[k] = plant.thrust_volts
        plant.step(volts[k])
    mean, begin = actuator.thrust_history(MOTORS, volts, cfg.sample_time_s, start=np.zeros(2))
    np.testing.assert_allclose(begin, seen, atol=1e-12)
    # the mean over a sample lies between its start and end values
    end = np.vstack([begin[1:], plant.thrust_volts])
    assert np.all((mean - np.minimum(begin, end) >= -1e-12)
                  & (np.maximum(begin, end) - mean >= -1e-12))


def _write_set(path, actuator_section):
    data = yaml.safe_load((resources.files("heli_core") / "data" / "params"
                           / "quanser_body_heavy.yaml").read_text())
    data["name"] = "motors"
    data["actuator"] = actuator_section
    path.write_text(yaml.safe_dump(data))
    return path


def test_a_set_with_motors_loads_and_moves_the_hover_command(tmp_path):
    section = {"lag_time_constant_s": {"value": 0.06, "source": "step response"},
               "dead_band_volts": {"value": 0.25, "source": "lowest turning command"}}
    path = _write_set(tmp_path / "motors.yaml", section)
    assert load_parameter_set(path).actuator == RigActuator(0.06, 0.25, 0.0)
    paper = load_scenario("paper")
    loaded = with_parameter_set(paper, path)
    before, after = loaded.hover_volts()
    assert before == pytest.approx(paper.hover_volts()[0] + 0.25, abs=1e-12)
    assert after == pytest.approx(paper.hover_volts()[1] + 0.25, abs=1e-12)
    assert loaded.plant_config().actuator.dead_band_volts == 0.25


@pytest.mark.parametrize("section,match", [
    ({"lag_time_constant_s": 0.06}, "needs its source"),
    ({"dead_band_volts": {"value": -0.1, "source": "x"}}, "must be a number in"),
    ({"lag_time_constant_s": {"value": 2.0, "source": "x"}}, "must be a number in"),
    ({"thrust_curvature_per_v": {"value": 0.9, "source": "x"}}, "must be a number in"),
    ({"lag_s": {"value": 0.1, "source": "x"}}, "unknown key"),
])
def test_a_bad_actuator_option_is_refused_with_its_name(tmp_path, section, match):
    path = _write_set(tmp_path / "bad.yaml", section)
    with pytest.raises(ConfigError, match=match):
        load_parameter_set(path)


def test_the_actuated_closed_loop_agrees_with_an_adaptive_solver_of_the_lag(paper):
    """The plant's closed-form lag (4 sub-steps) against scipy's RK45 integrating it as two
    more states of the ODE (rtol 1e-8): the same closed loop, 4 s of the NNPD."""
    from heli_core.scipy_baseline import solve_ivp_run
    from heli_core.simulate import simulate
    short = dataclasses.replace(paper, scenario=dataclasses.replace(paper.scenario,
                                                                    duration_s=4.0),
                                parameters=dataclasses.replace(paper.parameters,
                                                               actuator=MOTORS))
    ours = np.array(simulate(short, "nnpd", seed=7).mae_deg())
    reference = np.array(solve_ivp_run(short, "nnpd", seed=7))
    error = np.abs(ours - reference).max()
    assert error < 2e-4, (ours, reference)  # of MAEs of 0.1-1 deg
    # and it is the sub-steps' held mean thrust: 4 times finer sub-steps, at least 4 times less
    fine = dataclasses.replace(short, scenario=dataclasses.replace(short.scenario, substeps=16))
    assert np.abs(np.array(simulate(fine, "nnpd", seed=7).mae_deg()) - reference).max() \
        < error / 4
    ideal = simulate(dataclasses.replace(short, parameters=paper.parameters), "nnpd",
                     seed=7).mae_deg()
    assert abs(ideal[0] - ours[0]) > 1e-3  # the motors change the run: the check can fail
