"""The plant's command rules (heli_sil.contract.commands) without a graph or a clock."""

import numpy as np
import pytest

from heli_sil.contract.commands import CommandArbiter, Event

NAMES = ["front_motor", "rear_motor"]


def lockstep(timeout=5):
    return CommandArbiter(command_timeout_samples=timeout, realtime=False)


def test_lockstep_applies_the_answer_to_each_state():
    a = lockstep()
    for k in range(3):
        a.published(k)
        assert not a.has_answer(k)
        assert a.receive(k, NAMES, [1.0 + k, 2.0]) == (True, "")
        assert a.has_answer(k)
        d = a.decide(k)
        np.testing.assert_array_equal(d.volts, [1.0 + k, 2.0])
        assert d.answered and not d.timed_out and not d.events
    c = a.counters
    assert (c.commands_applied, c.missing, c.late, c.timeout_samples) == (3, 0, 0, 0)


def test_names_may_come_in_either_order():
    a = lockstep()
    a.published(0)
    a.receive(0, ["rear_motor", "front_motor"], [2.0, 1.0])
    np.testing.assert_array_equal(a.decide(0).volts, [1.0, 2.0])


def test_a_missing_answer_holds_the_last_one_then_times_out_to_zero_and_resumes():
    a = lockstep(timeout=2)
    a.published(0)
    a.receive(0, NAMES, [3.0, 3.0])
    a.decide(0)
    decisions = []
    for k in range(1, 5):  # nobody answers states 1..4
        a.published(k)
        decisions.append(a.decide(k))
    assert [d.answered for d in decisions] == [False] * 4
    np.testing.assert_array_equal(decisions[0].volts, [3.0, 3.0])  # held: 1 sample old
    np.testing.assert_array_equal(decisions[1].volts, [3.0, 3.0])  # 2 samples: still held
    assert decisions[2].timed_out and decisions[2].events == (Event.TIMEOUT,)
    np.testing.assert_array_equal(decisions[2].volts, [0.0, 0.0])
    assert decisions[3].timed_out and decisions[3].events == ()  # said once
    a.published(5)
    a.receive(5, NAMES, [1.0, 1.0])
    back = a.decide(5)
    assert back.events == (Event.RESUMED,) and not back.timed_out
    c = a.counters
    assert (c.commands_applied, c.missing, c.timeout_samples) == (4, 4, 2)


def test_no_command_at_all_is_a_timeout_from_the_first_sample():
    a = lockstep()
    a.published(0)
    d = a.decide(0)
    assert d.timed_out and d.events == (Event.TIMEOUT,) and a.counters.missing == 1


@pytest.mark.parametrize("names,effort,reason", [
    (["front_motor"], [1.0], "names"),
    (["front_motor", "left_motor"], [1.0, 1.0], "names"),
    (NAMES, [1.0], "length"),
    (NAMES, [float("nan"), 1.0], "non_finite"),
    (NAMES, [1.0, float("inf")], "non_finite"),
])
def test_malformed_commands_are_rejected_and_counted_never_applied(names, effort, reason):
    a = lockstep()
    a.published(0)
    assert a.receive(0, names, effort) == (False, reason)
    assert a.counters.rejected[reason] == 1 and not a.has_answer(0)
    assert a.decide(0).timed_out


def test_a_command_for_a_state_not_yet_published_is_rejected():
    a = lockstep()
    a.published(3)
    assert a.receive(4, NAMES, [1.0, 1.0]) == (False, "future")
    assert a.counters.rejected["future"] == 1


def test_a_second_answer_to_the_same_state_is_a_duplicate_and_the_first_counts():
    a = lockstep()
    a.published(0)
    assert a.receive(0, NAMES, [1.0, 1.0])[0]
    assert a.receive(0, NAMES, [4.0, 4.0]) == (False, "duplicate")
    np.testing.assert_array_equal(a.decide(0).volts, [1.0, 1.0])
    assert a.receive(0, NAMES, [4.0, 4.0]) == (False, "duplicate")  # after the step too


def test_realtime_applies_the_newest_answer_and_counts_late_and_missing():
    a = CommandArbiter(command_timeout_samples=5, realtime=True)
    a.published(0)
    a.receive(0, NAMES, [1.0, 1.0])
    assert a.decide(0).answered
    a.published(1)
    d = a.decide(1)  # the answer to state 1 did not come before its deadline
    assert not d.answered and a.counters.missing == 1
    np.testing.assert_array_equal(d.volts, [1.0, 1.0])  # the newest answer still applies
    assert a.receive(1, NAMES, [2.0, 2.0]) == (True, "")  # arrives after the step: late
    assert a.counters.late == 1
    a.published(2)
    np.testing.assert_array_equal(a.decide(2).volts, [2.0, 2.0])
    assert a.counters.missing == 2  # state 2 itself got no answer


def test_the_timeout_counts_the_plants_samples_not_the_answers():
    a = CommandArbiter(command_timeout_samples=2, realtime=True)
    a.published(0)
    a.receive(0, NAMES, [1.0, 1.0])
    a.decide(0)
    ages = []
    for k in range(1, 4):
        a.published(k)
        ages.append(a.decide(k).age_samples)
    assert ages == [1.0, 2.0, 3.0] and a.counters.timeout_samples == 1


def plant_loop(paper, fault_at_s=-1.0, start_deg=(10.0, 0.0, 0.0)):
    from heli_core.plant import Plant
    from heli_sil.contract.plant_loop import SampleLoop, ScheduleCounters
    cfg = paper.plant_config()
    plant = Plant(cfg, np.deg2rad(start_deg), np.random.default_rng(0))
    arbiter = CommandArbiter(command_timeout_samples=5, realtime=False)
    return SampleLoop(plant, arbiter, ScheduleCounters(), fault_at_s)


def test_a_sample_loop_without_commands_lands_the_body_and_says_so_once(paper):
    from heli_sil.contract.plant_loop import status, summary_of
    loop = plant_loop(paper)
    said, changes, timed_out_at = [], [], None
    for k in range(400):
        loop.arbiter.published(k)
        if loop.state_published():  # the state the last step made went out now
            changes.append((k, loop.resting_out))
        going_on, warnings, errors = loop.step(k)
        assert going_on and not errors
        if loop.timed_out and timed_out_at is None:
            timed_out_at = k
        said += warnings
    assert said[0].startswith("command timeout: no valid command")
    assert sum("motors off: the body rests on the lower stop" in s for s in said) == 1
    assert loop.plant.on_lower_stop
    # the same as data: /diagnostics' command_timeout and resting (the orchestrator's)
    assert timed_out_at is not None and len(changes) == 1 and changes[0][1] is True, changes
    values = status("lockstep", 1.0, loop)[2]
    assert values["command_timeout"] == "true" and values["resting"] == "true", values
    summary = summary_of(loop, wall_s=2.0)
    assert (summary.states, summary.commands_applied, summary.missing) == (0, 0, 400)
    assert summary.timeout_samples == 400 - timed_out_at and summary.fault is None


def test_a_sample_loop_stops_on_a_fault_and_keeps_it(paper):
    loop = plant_loop(paper, fault_at_s=0.05)
    for k in range(20):
        loop.arbiter.published(k)
        loop.arbiter.receive(k, NAMES, [2.4, 2.4])
        going_on, _, errors = loop.step(k)
        if not going_on:
            break
    assert not going_on and k == 5 and "non-finite state" in errors[0]
    assert loop.fault is not None and loop.fault.time_s == pytest.approx(0.06)


# One owner of the command interface (the plant's guard, ``not_owner``)

def test_a_second_writer_answering_every_state_is_rejected_whichever_comes_first():
    a = lockstep()
    a.published(0)
    assert a.receive(0, NAMES, [1.0, 1.0], writer="pid_controller") == (True, "")
    a.decide(0)
    assert a.owner == "pid_controller"
    for k in range(1, 11):
        a.published(k)
        answers = [("intruder", [9.0, 9.0]), ("pid_controller", [1.0, 1.0])]
        first, second = answers if k % 2 else answers[::-1]  # either comes first
        a.receive(k, NAMES, first[1], writer=first[0])
        if first[0] == "intruder":  # held, not applied: the owner has not answered yet
            assert not a.has_answer(k)
        a.receive(k, NAMES, second[1], writer=second[0])
        assert a.has_answer(k)
        np.testing.assert_array_equal(a.decide(k).volts, [1.0, 1.0])
    c = a.counters
    assert (c.commands_applied, c.missing, dict(c.rejected)) == (11, 0, {"not_owner": 10})
    assert (a.owner, a.intruder) == ("pid_controller", "intruder")


def test_a_release_hands_over_at_once_with_the_answer_already_held():
    a = lockstep()
    a.published(0)
    a.receive(0, NAMES, [1.0, 1.0], writer="nnpd_controller")
    a.decide(0)
    a.published(1)
    a.receive(1, NAMES, [2.0, 2.0], writer="pid_controller")  # came before the release
    assert not a.has_answer(1)
    a.release("pid_controller")  # not the owner: nothing happens
    assert not a.has_answer(1)
    a.release("nnpd_controller")  # the swap deactivated it
    assert a.has_answer(1) and a.owner == "pid_controller"
    np.testing.assert_array_equal(a.decide(1).volts, [2.0, 2.0])
    a.published(2)
    assert a.receive(2, NAMES, [1.0, 1.0], writer="nnpd_controller") == (True, "")  # held
    a.receive(2, NAMES, [3.0, 3.0], writer="pid_controller")
    np.testing.assert_array_equal(a.decide(2).volts, [3.0, 3.0])
    assert dict(a.counters.rejected) == {"not_owner": 1} and a.counters.missing == 0


@pytest.mark.parametrize("realtime", [False, True])
def test_a_silent_owner_hands_over_only_once_its_answers_are_older_than_the_timeout(realtime):
    """One missed answer keeps the owner (its command is held); silence past the command
    timeout hands the interface to the writer that answers, at that sample, not at 0 V."""
    a = CommandArbiter(command_timeout_samples=2, realtime=realtime)
    a.published(0)
    a.receive(0, NAMES, [1.0, 1.0], writer="owner")
    a.decide(0)
    volts = []
    for k in range(1, 5):  # the owner is silent; the other writer answers each state
        a.published(k)
        a.receive(k, NAMES, [5.0, 5.0], writer="other")
        volts.append(a.decide(k).volts[0])
    assert volts == [1.0, 1.0, 5.0, 5.0] and a.owner == "other"
    assert a.counters.rejected["not_owner"] == 2 and a.counters.timeout_samples == 0


def test_undecodable_bytes_on_the_command_path_are_counted_malformed():
    from heli_sil.contract.graph import SampleClock
    from heli_sil.contract.plant_loop import receive_command
    a, clock = lockstep(), SampleClock(0.01)
    a.published(0)
    for data in (b"", b"\x00\x01", bytes(range(64)), b"\x00\x01\x00\x00" + b"\xff" * 40):
        reason, text = receive_command(a, clock, data)
        assert reason == "malformed" and "not applied" in text
    assert a.counters.rejected == {"malformed": 4} and not a.has_answer(0)
    assert a.decide(0).timed_out


def test_an_answer_sent_before_its_writer_released_is_late_not_a_claim_or_an_intrusion():
    """Real time: the outgoing controller's answer to state 1 crosses its release."""
    a = CommandArbiter(command_timeout_samples=5, realtime=True)
    for k in (0, 1):
        a.published(k)
    a.receive(0, NAMES, [1.0, 1.0], writer="pid_controller")
    a.decide(0)
    a.published(2)
    a.release("pid_controller")  # deactivated on seeing state 2
    assert a.receive(1, NAMES, [1.5, 1.5], writer="pid_controller") == (True, "")
    assert a.owner is None and a.counters.late == 1
    a.receive(2, NAMES, [2.0, 2.0], writer="nnpd_controller")
    assert a.owner == "nnpd_controller"
    a.decide(1)
    np.testing.assert_array_equal(a.decide(2).volts, [2.0, 2.0])
    assert not a.counters.rejected
    a.published(3)  # swapped back later: a new claim, not a stale answer
    a.release("nnpd_controller")
    assert a.receive(3, NAMES, [3.0, 3.0], writer="pid_controller") == (True, "")
    assert a.owner == "pid_controller"
