"""The motors' structure from the data (issue 32): candidates, Hansen's test, the verdict.

Two excitation runs each of two rigs, in process (the plant with its stops, the PID designed
on the nominal set, the scenario's disturbance): the nominal rig (the paper's motors) and one
with a 60 ms thrust lag, a 0.25 V dead band and a thrust curve. The structure the data
support must be the paper's on the first and one with a lag on the second, the lag inside its
interval; the verdict must pass a structure-correct fit and fail the paper's structure on the
actuated rig (the threshold: heli_sil.evaluation.identify_rig.P_MIN).
"""

import dataclasses

import numpy as np
import pytest

from heli_core.design import design
from heli_core.identify.regressor import PHYSICAL_NAMES, PhysicalMap
from heli_core.identify.structure import Structure
from heli_core.params import RigActuator
from heli_core.scenario import load_scenario
from heli_core.simulate import simulate
from heli_sil.evaluation.identify_data import BagData, instrument_run
from heli_sil.evaluation.identify_rig import (
    P_MIN,
    disturbance_levels,
    encoder_counts,
    verdict_of,
)
from heli_sil.evaluation.identify_structures import compare, problem_of
from heli_sil.tools.cli.identify import STRUCTURES

MOTORS = RigActuator(lag_time_constant_s=0.06, dead_band_volts=0.25,
                     thrust_curvature_per_v=0.05)


def _bags(actuator):
    nominal = load_scenario("excite")
    truth = dataclasses.replace(nominal, parameters=dataclasses.replace(
        nominal.parameters, actuator=actuator))
    gains = design(nominal)  # the nominal PID on the unknown rig, as on a real one
    bags = []
    for seed in (1, 2):
        tr = simulate(truth, "pid", seed=seed, gains=gains)
        valid = np.ones(len(tr.time_s), dtype=bool)
        valid[:600] = False  # the lead-in from the table
        bags.append(BagData(f"rig{seed}", tr.time_s, tr.angles_rad, tr.volts,
                            tr.reference_rad, valid))
    return nominal, bags


_INSTRUMENTS: dict[int, tuple] = {}  # per seed: a function of the reference and the start only


def _compare(actuator):
    nominal, bags = _bags(actuator)
    for seed, b in zip((1, 2), bags, strict=True):  # both rigs' bags: the same references
        if seed not in _INSTRUMENTS:
            _INSTRUMENTS[seed] = instrument_run(b, nominal)
    runs = [_INSTRUMENTS[seed] for seed in (1, 2)]
    problem = problem_of(bags, nominal, PhysicalMap(nominal.parameters.params), runs)
    return nominal, bags, compare(problem)


@pytest.fixture(scope="module")
def ideal():
    return _compare(RigActuator())


@pytest.fixture(scope="module")
def actuated():
    return _compare(MOTORS)


def test_the_papers_motors_are_chosen_on_a_rig_that_has_them_and_pass(ideal):
    _, _, comparison = ideal
    print("\n".join(comparison.table()))
    assert comparison.chosen.structure is Structure.PAPER
    verdict = verdict_of(comparison)
    assert verdict.explains and verdict.rejected_paper is None, verdict.sentence()
    assert "the model explains the data" in verdict.sentence()


def test_a_lagged_rig_gets_a_lag_inside_its_interval_and_the_papers_structure_fails(actuated):
    _, _, comparison = actuated
    print("\n".join(comparison.table()))
    chosen = comparison.chosen
    assert "lag_time_constant_s" in chosen.structure.free
    k = chosen.structure.free.index("lag_time_constant_s")
    assert chosen.eta_low[k] < 0.06 < chosen.eta_high[k], chosen
    assert abs(chosen.eta[k] / 0.06 - 1) < 0.25, chosen
    verdict = verdict_of(comparison)
    assert verdict.explains, verdict.sentence()
    # the paper's structure on this rig: rejected, and the evidence names a lag
    paper = next(f for f in comparison.fits if f.structure is Structure.PAPER)
    assert paper.p_value < P_MIN and verdict.rejected_paper is paper
    forced = verdict_of(dataclasses.replace(comparison, chosen=paper))
    assert not forced.explains
    assert "does not explain the data" in forced.sentence()
    assert "lag" in forced.sentence()


def test_the_disturbance_level_is_read_off_the_equation_error(actuated):
    """The scenario's 0.1 N m per axis (std), within 10 % (exact angles: no quantisation)."""
    from heli_core.identify import estimate as est
    from heli_sil.evaluation.identify_data import concatenate, regression
    nominal, bags, comparison = actuated
    pmap = PhysicalMap(nominal.parameters.params)
    reg = concatenate([regression([b], nominal, pmap, est.BLOCK_S, comparison.chosen.actuator)
                       for b in bags])
    # as identify reads it, off the written set: the roll's friction is named not
    # identifiable on these bags and written nominal (its free IV estimate is weak-instrument
    # noise, viscous_phi 5.6 N m s/rad once, that the roll's equation error would carry)
    theta = comparison.chosen.theta.copy()
    nominal_theta = pmap.theta_of(nominal.parameters.params, nominal.scenario.friction)
    weak = [PHYSICAL_NAMES.index(n) for n in ("viscous_phi", "coulomb_phi")]
    theta[weak] = nominal_theta[weak]
    levels = disturbance_levels(reg.y - reg.x @ theta, pmap.params_of(theta),
                                encoder_counts(bags), 0.01)
    np.testing.assert_allclose(levels, nominal.scenario.disturbance.std_n_m, rtol=0.10)


def test_the_cli_knows_every_structure():
    assert STRUCTURES == tuple(s.value for s in Structure)


def test_a_test_from_few_blocks_says_it_is_weak(ideal):
    """S is L x L from B blocks: under 2 L blocks the verdict says the test is weak."""
    _, _, comparison = ideal
    chosen = comparison.chosen
    assert chosen.moments == 29 and chosen.blocks >= 2 * chosen.moments  # two 238 s bags
    assert "weak test" not in verdict_of(comparison).sentence()
    few = dataclasses.replace(comparison, chosen=dataclasses.replace(chosen, blocks=57))
    assert "from only 57 blocks for its 29 moments: a weak test" in verdict_of(few).sentence()
