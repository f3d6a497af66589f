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

from heli_core.design import design
from heli_core.excitation import BODY_MASS_FAMILY, LAG_HZ
from heli_core.scenario import LoadedScenario, load_scenario
from heli_core.simulate import Trajectory, simulate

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
    # saturation now and then while they merely hover (x1.02: 0.3-0.5 % of the samples; through
    # the experiment 0.9 %)
    saturated = np.any(traj.volts >= s.saturation_volts, axis=1).mean()
    assert saturated < 0.015, saturated
    if body_mass_factor == max(RIGS):  # what the excitation itself asks: inside 80 %
        calm = run(body_mass_factor, False)
        assert calm.volts.max() <= limit, calm.volts.max()


def test_the_nominal_rig_gets_the_lags_content_and_its_motors_pass_through_zero(nominal, run):
    ref = nominal.reference()
    traj = run(1.0)
    start, length = ref.lag_window_s
    start += ref.lead_in_s + ref.multisine_s
    # the PID's answer to the lag's elevation sines (0.31 and 0.17 V per motor; the
    # disturbance's broadband answer puts about 0.006 V at any one frequency there)
    amplitudes = [_peak_volts_at(traj, hz, start, length) for hz in LAG_HZ]
    assert amplitudes[0] > 0.25 and amplitudes[1] > 0.13, amplitudes
    # the drop and the pulses cut the thrust: with the disturbance's answer on top, each motor
    # passes through 0 V (a dead band there would show)
    cuts = (traj.time_s < start) | (traj.time_s >= start + length)
    cuts &= traj.time_s >= ref.lead_in_s + ref.multisine_s
    assert np.all(traj.volts[cuts].min(axis=0) < 0.0), traj.volts[cuts].min(axis=0)


@pytest.mark.parametrize("seed", (0, 1, 2))
def test_the_rules_accept_the_nominal_set_and_rigs_near_it_for_any_seed(nominal, seed):
    """The lag's sines are counted as followed; tied phases keep their sum's upward peak low."""
    at_seed = dataclasses.replace(nominal, scenario=dataclasses.replace(nominal.scenario,
                                                                         seed=seed))
    for body_mass_factor in (0.995, 1.0, 1.012):
        broken = [(rule, text) for rule, ok, text in
                  on_rig(at_seed, body_mass_factor).consistency() if not ok]
        assert not broken, (body_mass_factor, broken)
