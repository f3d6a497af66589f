"""The plant's schedule (heli_sil.contract.plant_schedule) without a graph: wall times given."""

import pytest

from heli_sil.contract.graph import RESTING_MARK
from heli_sil.contract.plant_loop import new_run
from heli_sil.contract.plant_schedule import PlantSchedule
from heli_sil.contract.plant_settings import PlantSettings

NAMES = ["front_motor", "rear_motor"]


def schedule(paper, **settings):
    p = PlantSettings.of(settings)  # the defaults, and these
    samples, n, arbiter, loop = new_run(paper, p)
    return PlantSchedule(loop, samples, p)


def test_the_speed_limit_spaces_the_states_from_when_each_went_out(paper):
    s = schedule(paper, lockstep_speed_limit=2.0)
    assert s.lockstep and s.pace_s == pytest.approx(paper.scenario.sample_time_s / 2.0)
    s.start(10.0)
    assert s.send_at() == 10.0  # state 0 at once
    s.sending(10.3)  # a slow sample: the next is paced from when this one went out
    assert s.send_at() == pytest.approx(10.3 + s.pace_s)
    assert schedule(paper).pace_s == 0.0  # no limit: as fast as they are answered
    assert schedule(paper, mode="realtime", lockstep_speed_limit=2.0).pace_s == 0.0


def test_a_state_waits_for_its_answer_less_after_an_unanswered_one(paper):
    s = schedule(paper, lockstep_wait_s=1.0, startup_timeout_s=30.0)
    assert s.answer_by(0, 5.0) == 35.0  # the first state: as long as the start-up may take
    assert s.going_out(0) == 0
    s.loop.arbiter.receive(0, NAMES, [1.0, 1.0], writer="nnpd_controller")
    assert s.answered(0) and not s.answered(1)
    s.step(0)
    assert s.going_out(1) == s.samples.stamp_ns(1)
    assert s.answer_by(1, 5.0) == 6.0  # state 0 was answered
    s.step(1)  # state 1 was not: the next waits 1/20
    s.going_out(2)
    assert s.answer_by(2, 5.0) == pytest.approx(5.05)


def test_the_rest_is_said_once_its_state_is_published_with_the_status_at_once(paper):
    s = schedule(paper)  # no commands: the timeout, 0 V, the body lands and rests
    s.start(0.0)
    steps, publications = [], []
    for k in range(400):
        s.going_out(k)
        publications.append((k, s.published(k, 0.01 * k)))
        steps.append((k, s.step(k)))
    assert not any(RESTING_MARK in w for _, said in steps for w in said.warnings)
    rests = [(k, said) for k, said in publications
             if any(RESTING_MARK in w for w in said.warnings)]
    assert len(rests) == 1
    k_rest, said = rests[0]
    assert said.report and s.loop.resting_out  # /diagnostics says ``resting`` with the line
    assert [k for k, said in publications if said.report] == [k_rest]
    # the status goes out at once when the timeout starts, not at every step
    reported = [k for k, said in steps if said.report]
    assert len(reported) == 1
    assert any("command timeout" in w for w in steps[reported[0]][1].warnings)
    assert s.loop.schedule.states == 400


def test_a_fault_stops_the_steps_and_sends_the_status_at_once(paper):
    s = schedule(paper, **{"fault_injection.nonfinite_state_at_s": 0.05})
    for k in range(20):
        s.going_out(k)
        s.loop.arbiter.receive(k, NAMES, [2.4, 2.4])
        said = s.step(k)
        if not said.going_on:
            break
    assert not said.going_on and said.report and "non-finite state" in said.errors[0]


def test_realtime_steps_each_state_a_period_after_it_and_slips_when_far_behind(paper):
    s = schedule(paper, mode="realtime")
    t = paper.scenario.sample_time_s
    s.start(0.0)
    assert s.closed(100.0)  # state 0 answered and stepped at 100 s: state 1 is due now
    step_at, said = s.due(1, 100.0)
    assert step_at == pytest.approx(100.0 + t) and said == []
    step_at, said = s.due(2, 100.0 + 5 * t)  # 4 periods behind: the schedule slips
    assert len(said) == 1 and "behind" in said[0] and s.loop.schedule.overruns == 1
    assert step_at == pytest.approx(100.0 + 6 * t)
    assert s.due(3, 100.0 + 20 * t)[1] == []  # said once a run; still counted
    assert s.loop.schedule.overruns == 2


@pytest.mark.parametrize("values, refusal", [
    ({"mode": "fast"}, "mode must be 'lockstep' or 'realtime', got 'fast'"),
    ({"command_timeout_s": 0.0}, "command_timeout_s must be a finite number > 0, got 0.0"),
    ({"lockstep_wait_s": float("nan")}, "lockstep_wait_s must be a finite number > 0"),
    ({"lockstep_speed_limit": -1.0}, "lockstep_speed_limit must be a finite number >= 0 "
     "(0: none), got -1.0"),
    ({"startup_timeout_s": "30"}, "startup_timeout_s must be a number, got '30'"),
    ({"min_command_publishers": -1}, "min_command_publishers must be a finite number >= 0"),
])
def test_the_plants_settings_are_refused_naming_the_value(values, refusal):
    from heli_core.config import ConfigError
    with pytest.raises(ConfigError, match=refusal.replace("(", r"\(").replace(")", r"\)")):
        PlantSettings.of(values)


def test_the_plants_settings_default_to_a_lockstep_run_with_the_declared_values():
    s = PlantSettings.of({})
    assert s.lockstep and s.command_timeout_s == 0.05 and s.lockstep_wait_s == 1.0
    assert PlantSettings.of({"mode": "realtime", "command_timeout_s": 1}).command_timeout_s == 1.0
    assert not PlantSettings.of({"mode": "realtime"}).lockstep
