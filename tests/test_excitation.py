"""The identification experiment on the rigs it is made for (heli_core.excitation).

The reference is fixed before the rig is known: a real rig runs it with the PID designed on
the nominal set. Here each rig of the family (body mass x0.98 to x1.02 of the nominal set's)
runs the whole experiment in process, with the PID designed on the nominal set, the
scenario's disturbance and its seed.
"""

import dataclasses
from collections.abc import Callable

import numpy as np
import pytest

from heli_core.closed_loop import elevation_answer
from heli_core.config import ConfigError
from heli_core.design import design
from heli_core.excitation import BODY_MASS_FAMILY, HOVER_THETA_DEG, LAG_HZ
from heli_core.model import Rig
from heli_core.params import RigActuator
from heli_core.scenario import LoadedScenario, load_scenario, with_overrides
from heli_core.simulate import Trajectory, simulate
from heli_core.tracking import followed_thrust

RIGS = (0.98, 0.985, 1.0, 1.015, 1.02)
STOP_MARGIN_DEG = 0.5  # "off its stops": what the identification keeps (identify_data)


@pytest.fixture(scope="module")
def nominal() -> LoadedScenario:
    return load_scenario("excite")


@pytest.fixture(scope="module")
def run(nominal) -> Callable[[float, bool], Trajectory]:
    """The whole experiment on a rig of the family, each (rig, disturbance) simulated once."""
    gains = design(nominal)  # the PID a real rig runs: designed on the nominal set
    done: dict[tuple[float, bool], Trajectory] = {}

    def trajectory(body_mass_factor: float, disturbance: bool = True) -> Trajectory:
        key = (body_mass_factor, disturbance)
        if key not in done:
            done[key] = simulate(on_rig(nominal, *key), "pid", gains=gains)
        return done[key]
    return trajectory


def on_rig(loaded: LoadedScenario, body_mass_factor: float, disturbance: bool = True
           ) -> LoadedScenario:
    """``loaded`` with the body mass scaled (the plant's rig, not the designer's)."""
    ps, s = loaded.parameters, loaded.scenario
    params = dataclasses.replace(ps.params, body_mass_kg=ps.params.body_mass_kg
                                 * body_mass_factor)
    if not disturbance:
        s = dataclasses.replace(s, disturbance=dataclasses.replace(s.disturbance, value=0.0))
    return dataclasses.replace(loaded, scenario=s,
                               parameters=dataclasses.replace(ps, params=params))


def test_the_family_ends_where_the_rig_stops_being_one_the_rules_accept(nominal):
    assert (min(RIGS), max(RIGS)) == BODY_MASS_FAMILY
    p = nominal.parameters.params
    light, heavy = (on_rig(nominal, f).parameters.params for f in BODY_MASS_FAMILY)
    assert light.imbalance_kg_m == pytest.approx(0.5 * p.imbalance_kg_m, rel=0.01)
    assert light.rest_problem() is None
    assert on_rig(nominal, 0.959).parameters.params.rest_problem() is not None  # balanced
    limit = (1.0 - nominal.scenario.hover_margin_fraction) * nominal.scenario.saturation_volts
    assert heavy.hover_volts < limit < on_rig(nominal, 1.029).parameters.params.hover_volts


def _peak_volts_at(traj: Trajectory, hz: float, start_s: float, length_s: float) -> float:
    """Amplitude of the mean motor command's sine at ``hz`` over the window (least squares)."""
    m = (traj.time_s >= start_s) & (traj.time_s < start_s + length_s)
    t, w = traj.time_s[m], 2 * np.pi * hz
    basis = np.stack([np.sin(w * t), np.cos(w * t), np.ones_like(t)], axis=1)
    c = np.linalg.lstsq(basis, traj.volts[m].mean(axis=1), rcond=None)[0]
    return float(np.hypot(c[0], c[1]))


@pytest.mark.parametrize("body_mass_factor", RIGS)
def test_every_rig_of_the_family_stays_inside_its_budgets(nominal, run, body_mass_factor):
    s, p = nominal.scenario, nominal.parameters.params
    traj = run(body_mass_factor)
    assert len(traj.time_s) == s.n_samples  # the whole experiment
    roll_deg = np.rad2deg(np.abs(traj.angles_rad[:, 1]))
    assert roll_deg.max() < (1.0 - s.hover_margin_fraction) * p.roll_stop_deg, roll_deg.max()
    # off its stops once lifted off its table (the lead-in starts there)
    lifted = traj.time_s >= nominal.reference().lead_in_s
    theta_deg = np.rad2deg(traj.angles_rad[lifted, 0])
    assert theta_deg.min() > p.elevation_rest_deg + STOP_MARGIN_DEG, theta_deg.min()
    assert theta_deg.max() < p.elevation_upper_stop_deg - STOP_MARGIN_DEG, theta_deg.max()
    limit = (1.0 - s.hover_margin_fraction) * s.saturation_volts
    if body_mass_factor <= 1.0:
        assert traj.volts.max() < s.saturation_volts, traj.volts.max()
        return
    # hover 3.24 / 3.53 V: the disturbance's own answer (+-2 V on a motor) touches the
    # saturation now and then while they merely hover (x1.02: 0.3-0.5 % of the samples), more
    # under the lag content's peaks (x1.02 through the experiment: 1.5 %)
    saturated = np.any(traj.volts >= s.saturation_volts, axis=1).mean()
    assert saturated < 0.02, saturated
    if body_mass_factor == max(RIGS):  # what the excitation itself asks: inside 80 %, but
        calm = run(body_mass_factor, False)  # for the lag content's peaks (4.18 V)
        ref = nominal.reference()
        start, length = ref.lag_window_s
        start += ref.lead_in_s + ref.multisine_s
        lag = (calm.time_s >= start) & (calm.time_s < start + length)
        assert calm.volts[~lag].max() <= limit, calm.volts[~lag].max()
        assert calm.volts[lag].max() <= 0.85 * s.saturation_volts, calm.volts[lag].max()


def test_the_nominal_rig_gets_the_lags_content_and_its_motors_pass_through_zero(nominal, run):
    ref = nominal.reference()
    traj = run(1.0)
    start, length = ref.lag_window_s
    start += ref.lead_in_s + ref.multisine_s
    # the PID's answer to the lag's elevation sines (0.51 and 0.26 V per motor; the
    # disturbance's broadband answer puts about 0.006 V at any one frequency there)
    amplitudes = [_peak_volts_at(traj, hz, start, length) for hz in LAG_HZ]
    assert amplitudes[0] > 0.45 and amplitudes[1] > 0.23, amplitudes
    # the drop and the pulses cut the thrust: with the disturbance's answer on top, each motor
    # passes through 0 V (a dead band there would show)
    cuts = (traj.time_s < start) | (traj.time_s >= start + length)
    cuts &= traj.time_s >= ref.lead_in_s + ref.multisine_s
    assert np.all(traj.volts[cuts].min(axis=0) < 0.0), traj.volts[cuts].min(axis=0)


@pytest.mark.parametrize("seed", (0, 1, 2))
def test_the_rules_accept_the_nominal_set_and_rigs_near_it_for_any_seed(nominal, seed):
    """The lag's sines counted as the loop answers them; tied phases keep their peak low."""
    at_seed = dataclasses.replace(nominal, scenario=dataclasses.replace(nominal.scenario,
                                                                         seed=seed))
    for body_mass_factor in (0.98, 0.985, 1.0, 1.015):
        broken = [(rule, text) for rule, ok, text in
                  on_rig(at_seed, body_mass_factor).consistency() if not ok]
        assert not broken, (body_mass_factor, broken)
    # the heaviest: the lag content's answer on its hover needs 4.16 V, the remedy named
    rules = {rule: (ok, text) for rule, ok, text in on_rig(at_seed, 1.02).consistency()}
    ok, text = rules["authority left to track"]
    assert not ok and "--param hover_margin_fraction=0.16" in text, text


def _linear_answer(loaded: LoadedScenario, gains) -> np.ndarray:
    """The volts per motor the rule counts for each lag sine (heli_core.closed_loop)."""
    s, ref = loaded.scenario, loaded.reference()
    w, amp, _ = ref.lag_sines()
    return np.abs(elevation_answer(Rig.from_params(loaded.parameters.params), s.friction,
                                   loaded.parameters.actuator, gains.pid,
                                   np.deg2rad(HOVER_THETA_DEG), s.sample_time_s, w)) * amp


@pytest.mark.parametrize("motors", (RigActuator(), RigActuator(
    lag_time_constant_s=0.04, dead_band_volts=0.2, thrust_curvature_per_v=0.05)),
    ids=("paper", "lag+dead_band+curve"))
def test_the_rules_linear_closed_loop_answers_the_lag_sines_as_the_nonlinear_run_does(
        nominal, motors):
    """Physics against physics: the linearised, sampled loop against the simulated one.

    The whole experiment without the disturbance on a rig with these motors, the PID designed
    on the nominal set: the command's amplitude at each lag frequency over the lag window
    (its 3 s fades left out) within 5 % of the linear answer (measured: 3 % and 1 %).
    """
    gains = design(nominal)
    rig = dataclasses.replace(nominal, parameters=dataclasses.replace(nominal.parameters,
                                                                      actuator=motors))
    traj = simulate(on_rig(rig, 1.0, False), "pid", gains=gains)
    ref = nominal.reference()
    start, length = ref.lag_window_s
    start += ref.lead_in_s + ref.multisine_s
    simulated = [_peak_volts_at(traj, hz, start + 3.0, length - 6.0) for hz in LAG_HZ]
    np.testing.assert_allclose(simulated, _linear_answer(rig, gains), rtol=0.05)


def test_at_low_frequency_the_answer_is_the_hover_commands_slope():
    """A reference the loop follows: the command moves as the hover command does with theta."""
    loaded = load_scenario("excite")
    gains, s = design(loaded), loaded.scenario
    rig, theta = Rig.from_params(loaded.parameters.params), np.deg2rad(HOVER_THETA_DEG)
    slow = elevation_answer(rig, s.friction, RigActuator(), gains.pid, theta,
                            s.sample_time_s, np.array([1e-4]))[0]
    assert slow.real == pytest.approx(-rig.hover_volts(theta) * np.tan(theta), rel=1e-3)
    assert abs(slow.imag) < 1e-3 * abs(slow.real)


def test_counted_as_followed_the_lag_sines_would_break_the_rule_the_answer_keeps(nominal):
    """The reason for the loop's answer in the rule: followed, the sines need volts they do
    not take (the body follows a fraction of them; the simulated run stays under 3.1 V, the
    loop's answer is counted as 3.05 V)."""
    s = nominal.scenario
    limit = (1.0 - s.hover_margin_fraction) * s.saturation_volts
    times = nominal.rule_times_s()
    upward, lateral = followed_thrust(nominal.rigs(), s.mass_step.time_s, s.friction, times,
                                      *nominal.reference().sample(times))
    assert np.hypot(upward, lateral).max() > limit + 0.5  # 4.72 V
    volts, _ = nominal.tracking_need()
    assert volts.max() < limit


def test_weights_the_lqr_cannot_design_with_are_refused_by_the_rule_with_the_reason(nominal):
    """The rule designs the PID to read the lag content's answer: a failing design is a
    ConfigError naming it (not a LinAlgError from inside the Riccati solver)."""
    with pytest.raises(ConfigError, match="the LQR design fails for these weights"):
        with_overrides(nominal, {"lqr.r_weights": (1e-300, 1e-300)})
