"""A controller's answering rules on their own (heli_sil.contract.answering): which state it
answers, with which reference, when a scheduled swap switches, what an answered state gets."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from heli_sil.contract import cdr
from heli_sil.contract.answering import (
    Answer,
    AnswerRules,
    Horizon,
    Observe,
    ScheduledSwitch,
    SwapTimes,
    Switch,
    read_horizon,
)
from heli_sil.contract.graph import REFERENCE_JOINTS
from heli_sil.contract.ownership import Claims

MS = 1_000_000
PERIOD = 10 * MS  # 100 Hz
TIMEOUT_S = 5.0
PEERS = ("pid_controller", "nnpd_controller")


def rules(swap=None, own="nnpd_controller", active=False):
    r = AnswerRules(Claims(own, PEERS, window_ns=5 * PERIOD), PERIOD, TIMEOUT_S,
                    swap or SwapTimes())
    if active:
        assert r.activated() is None  # nothing pending yet
    return r


def angles(k):
    return np.array([0.001 * k, 0.0, -0.002 * k])


def horizon(first, n):
    """Points for samples first .. first + n - 1; sample k's position is [k, -k]."""
    k = np.arange(first, first + n, dtype=float)[:, None]
    return Horizon(first * PERIOD, tuple(j * PERIOD for j in range(n)),
                   k * [1.0, -1.0], k * [0.1, -0.1], k * [0.01, -0.01])


def stamp(k):
    return k * PERIOD


def test_an_active_controller_answers_each_state_with_the_reference_of_its_stamp():
    r = rules(active=True)
    assert r.reference(horizon(0, 10)) is None  # no state yet
    assert r.state(stamp(3), angles(3)) is None
    a = r.answer()
    assert isinstance(a, Answer) and a.stamp_ns == stamp(3)
    np.testing.assert_array_equal(a.angles, angles(3))
    np.testing.assert_array_equal(a.reference.pos, [3.0, -3.0])
    np.testing.assert_array_equal(a.reference.vel, [3 * 0.1, 3 * -0.1])
    np.testing.assert_array_equal(a.reference.acc, [3 * 0.01, 3 * -0.01])
    assert r.answer() is None  # answered: nothing pending
    r.answered(a.stamp_ns, np.array([5.0, 6.0]))
    assert (r.answers, r.last_answered_ns) == (1, stamp(3))


def test_a_reference_arriving_after_the_state_answers_it_then():
    r = rules(active=True)
    r.state(stamp(0), angles(0))
    assert r.answer() is None  # it waits for its reference
    a = r.reference(horizon(0, 5))
    assert isinstance(a, Answer) and a.stamp_ns == stamp(0)
    np.testing.assert_array_equal(a.reference.pos, [0.0, 0.0])


def test_a_later_horizon_overwrites_the_points_it_shares():
    r = rules(active=True)
    r.reference(horizon(0, 5))
    later = horizon(2, 3)
    r.reference(Horizon(later.stamp_ns, later.offsets_ns, later.positions + 100.0,
                        later.velocities, later.accelerations))  # a live change
    r.state(stamp(2), angles(2))
    np.testing.assert_array_equal(r.answer().reference.pos, [102.0, 98.0])


def test_a_state_replaced_before_its_answer_is_observed_and_counted_superseded():
    r = rules(active=True)
    r.reference(horizon(1, 5))  # none for state 0
    r.state(stamp(0), angles(0))
    assert r.answer() is None
    observed = r.state(stamp(1), angles(1))
    assert isinstance(observed, Observe)
    np.testing.assert_array_equal(observed.angles, angles(0))  # the law sees it once
    assert r.superseded == 1
    assert r.answer().stamp_ns == stamp(1)


def test_an_inactive_controller_answers_nothing_and_observes_every_state():
    r = rules()
    r.reference(horizon(0, 10))
    seen = [r.state(stamp(k), angles(k)) for k in range(4)]
    assert r.answer() is None
    assert seen[0] is None and all(isinstance(o, Observe) for o in seen[1:])
    np.testing.assert_array_equal([o.angles for o in seen[1:]], [angles(k) for k in range(3)])
    assert r.superseded == 0  # only an active controller's count


def test_a_state_delivered_twice_is_answered_once():
    r = rules(active=True)
    r.reference(horizon(0, 10))
    r.state(stamp(4), angles(4))
    first = r.answer()
    r.answered(first.stamp_ns, np.zeros(2))
    r.state(stamp(4), angles(4))  # the same state again
    assert r.answer() is None  # its point was used
    again = r.state(stamp(5), angles(5))
    assert isinstance(again, Observe)  # the duplicate reaches the law as a measurement only
    assert r.answer().stamp_ns == stamp(5)


def test_a_take_over_answers_the_state_nobody_answered_continuing_the_last_command():
    r = rules()
    r.reference(horizon(0, 10))
    r.state(stamp(4), angles(4))
    assert r.command_seen("pid_controller", stamp(3), np.array([1.0, 2.0]), 0.0) == []
    a = r.activated()  # state 4 was not answered: ours to answer, bumplessly
    assert isinstance(a, Answer) and a.stamp_ns == stamp(4)
    np.testing.assert_array_equal(a.take_over_from, [1.0, 2.0])
    r.answered(a.stamp_ns, np.array([1.5, 2.5]))
    r.state(stamp(5), angles(5))
    assert r.answer().take_over_from is None  # only the first answer takes over


def test_an_activation_does_not_answer_a_state_another_writer_answered():
    r = rules()
    r.reference(horizon(0, 10))
    r.state(stamp(4), angles(4))
    r.command_seen("pid_controller", stamp(4), np.array([1.0, 2.0]), 0.0)
    observed = r.activated()
    assert isinstance(observed, Observe)
    np.testing.assert_array_equal(observed.angles, angles(4))
    assert r.answer() is None
    r.state(stamp(5), angles(5))  # the next state is ours, continuing the answer to state 4
    a = r.answer()
    assert a.stamp_ns == stamp(5)
    np.testing.assert_array_equal(a.take_over_from, [1.0, 2.0])


def test_an_older_command_seen_does_not_replace_the_newest():
    r = rules()
    r.command_seen("pid_controller", stamp(4), np.array([1.0, 1.0]), 0.0)
    r.command_seen("pid_controller", stamp(3), np.array([9.0, 9.0]), 0.0)
    assert r.last_answered_ns == stamp(4)
    np.testing.assert_array_equal(r.last_command, [1.0, 1.0])


def test_an_activation_with_no_command_seen_takes_over_from_nothing():
    r = rules()
    r.reference(horizon(0, 3))
    r.state(stamp(0), angles(0))
    a = r.activated()
    assert a.stamp_ns == stamp(0) and a.take_over_from is None


def test_the_scheduled_deactivation_falls_on_the_first_state_at_or_after_its_time():
    r = rules(swap=SwapTimes(deactivate_at_s=0.03), own="pid_controller", active=True)
    r.state(stamp(2), angles(2))
    assert r.switches(0.0) == []
    r.state(stamp(3), angles(3))  # 0.03 s: 3 * 0.01 in floats is 0.030000000000000002
    assert r.switches(0.0) == [ScheduledSwitch(Switch.DEACTIVATE, pytest.approx(0.03))]
    r.deactivated()
    assert r.answer() is None  # the outgoing controller does not answer the swap's state
    r.state(stamp(4), angles(4))
    assert r.switches(0.0) == []  # given once


def test_a_swap_time_between_samples_falls_on_the_next_one():
    r = rules(swap=SwapTimes(deactivate_at_s=0.0305), own="pid_controller", active=True)
    r.state(stamp(3), angles(3))
    assert r.switches(0.0) == []
    r.state(stamp(4), angles(4))
    assert [s.switch for s in r.switches(0.0)] == [Switch.DEACTIVATE]


def test_a_swap_time_a_rounding_error_after_a_sample_falls_on_that_sample():
    swap_at = float(np.nextafter(stamp(30) * 1e-9, 1.0))  # what arithmetic on times gives
    r = rules(swap=SwapTimes(deactivate_at_s=swap_at), own="pid_controller", active=True)
    r.state(stamp(30), angles(30))
    assert [s.switch for s in r.switches(0.0)] == [Switch.DEACTIVATE]


def test_a_negative_swap_time_never_switches():
    r = rules(active=True)
    for k in range(5):
        r.state(stamp(k), angles(k))
        assert r.switches(float(k)) == []


def swap_in():
    """The incoming NNPD, at 0.03 s, after the PID answered state 2 and released."""
    r = rules(swap=SwapTimes(activate_at_s=0.03))
    r.reference(horizon(0, 10))
    r.lifecycle("pid_controller", "active", 0.0)
    for k in range(3):
        r.state(stamp(k), angles(k))
        assert r.switches(0.0) == []
    return r


def test_the_incoming_controller_waits_for_the_outgoings_last_command_and_release():
    r = swap_in()
    r.state(stamp(3), angles(3))
    assert r.switches(10.0) == []  # state 2's answer not seen yet
    assert r.awaiting_activation
    assert r.command_seen("pid_controller", stamp(2), np.array([3.0, 4.0]), 10.1) == []
    # the PID still holds /voltages (its lifecycle event is on its way)
    assert r.lifecycle("pid_controller", "deactivating", 10.2) == [
        ScheduledSwitch(Switch.ACTIVATE, pytest.approx(0.03))]
    assert not r.awaiting_activation
    a = r.activated()  # state 3, bumplessly from the PID's answer to state 2
    assert a.stamp_ns == stamp(3)
    np.testing.assert_array_equal(a.take_over_from, [3.0, 4.0])


def test_the_incoming_controller_switches_at_once_when_command_and_release_came_first():
    r = swap_in()
    r.command_seen("pid_controller", stamp(2), np.array([3.0, 4.0]), 0.0)
    r.lifecycle("pid_controller", "inactive", 0.0)
    r.state(stamp(3), angles(3))
    assert [s.switch for s in r.switches(0.0)] == [Switch.ACTIVATE]


def test_the_incoming_controller_switches_after_the_timeout_without_a_release():
    r = swap_in()
    r.state(stamp(3), angles(3))
    assert r.switches(100.0) == []
    assert r.switches(100.0 + TIMEOUT_S - 0.01) == []
    assert [s.switch for s in r.switches(100.0 + TIMEOUT_S)] == [Switch.ACTIVATE]
    assert r.switches(200.0) == []  # given once


def test_a_deactivation_and_an_activation_on_one_state_come_in_that_order():
    r = rules(swap=SwapTimes(activate_at_s=0.0, deactivate_at_s=0.0), active=True)
    r.state(stamp(0), angles(0))
    assert [s.switch for s in r.switches(0.0)] == [Switch.DEACTIVATE, Switch.ACTIVATE]


def test_a_new_run_forgets_the_run_and_keeps_the_lifecycle_state():
    r = rules(active=True)
    r.reference(horizon(0, 5))
    r.state(stamp(1), angles(1))
    r.answered(r.answer().stamp_ns, np.ones(2))
    r.state(stamp(2), angles(2))
    r.new_run(PERIOD, SwapTimes(deactivate_at_s=0.0))
    assert r.active and r.pending is None and r.answers == 0 and r.last_answered_ns == -1
    r.state(stamp(0), angles(0))
    assert r.answer() is None  # the last run's points are gone
    assert [s.switch for s in r.switches(0.0)] == [Switch.DEACTIVATE]


def encoded(points, names=REFERENCE_JOINTS):
    return cdr.encode_joint_trajectory(stamp(7), names, points)


def test_read_horizon_takes_the_reference_joints_in_their_order():
    data = encoded([((1.0, 2.0, 3.0), (4.0, 5.0, 6.0), (7.0, 8.0, 9.0), j * PERIOD)
                    for j in range(2)], names=("yaw", "roll", "pitch"))
    h, why = read_horizon(data)
    assert why == "" and h.stamp_ns == stamp(7) and h.offsets_ns == (0, PERIOD)
    assert REFERENCE_JOINTS == ("pitch", "yaw")
    np.testing.assert_array_equal(h.positions, [[3.0, 1.0], [3.0, 1.0]])
    np.testing.assert_array_equal(h.accelerations[0], [9.0, 7.0])


def test_read_horizon_says_why_it_ignores_a_message():
    assert read_horizon(b"\x00\x01")[1].startswith("ignoring a malformed reference")
    assert read_horizon(encoded([((1.0,), (0.0,), (0.0,), 0)], names=("pitch",))) == (
        None, "ignoring reference with joints ['pitch']")
    lacking = encoded([((1.0, 2.0), (), (), 0)])
    assert read_horizon(lacking) == (None, "ignoring a reference whose points lack values")


@settings(max_examples=200, deadline=None)
@given(st.data())
def test_every_state_reaches_the_law_once_and_is_answered_at_most_once(data):
    """Any arrival order of states and horizons, any activations and deactivations, other
    writers answering while we are inactive: the law sees each state exactly once (observed
    or answered), no state is answered twice or by two writers, and each answer carries its
    own stamp's point."""
    n = data.draw(st.integers(1, 40), label="states")
    cuts = sorted(data.draw(st.sets(st.integers(1, n - 1) if n > 1 else st.nothing()),
                            label="horizon cuts"))
    edges = [0, *cuts, n]
    chunks = [(a, b - a) for a, b in zip(edges, edges[1:], strict=False)]
    # each horizon arrives before the state with this index (n: after the last)
    when = [data.draw(st.integers(0, n), label="arrival") for _ in chunks]
    r = rules()
    law_saw: list[int] = []
    answered_by: dict[int, str] = {}

    def carry_out(decision, k):
        if isinstance(decision, Observe):
            law_saw.append(int(round(decision.angles[0] / 0.001)))
        elif isinstance(decision, Answer):
            k = decision.stamp_ns // PERIOD
            assert k not in answered_by, f"state {k} answered twice"
            np.testing.assert_array_equal(decision.reference.pos, [k, -k])
            law_saw.append(k)
            answered_by[k] = "us"
            r.answered(decision.stamp_ns, np.array([k, k], dtype=float))

    for k in range(n + 1):
        for (first, size), at in zip(chunks, when, strict=True):
            if at == k:
                carry_out(r.reference(horizon(first, size)), k)
        if k == n:
            break
        if data.draw(st.booleans(), label="toggle") and r.active:
            r.deactivated()
        elif data.draw(st.booleans(), label="toggle") and not r.active:
            carry_out(r.activated(), k)
        carry_out(r.state(stamp(k), angles(k)), k)
        carry_out(r.answer(), k)
        if not r.active and data.draw(st.booleans(), label="other answers") and (
                r.pending is not None and r.pending[0] == stamp(k)):
            assert k not in answered_by
            answered_by[k] = "other"
            r.command_seen("pid_controller", stamp(k), np.zeros(2), 0.0)
    waiting = [] if r.pending is None else [r.pending[0] // PERIOD]
    assert sorted(law_saw + waiting) == list(range(n))
    assert r.answers == sum(v == "us" for v in answered_by.values())
