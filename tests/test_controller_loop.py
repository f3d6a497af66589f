"""A controller's samples without ROS (heli_sil.contract.controller_loop): the CDR the node
receives in, the commands it publishes out, the same as stepping the law directly."""

import numpy as np
import pytest

from heli_core.design import design
from heli_core.law import Controller, Reference, make_law
from heli_core.seeding import rng_streams
from heli_sil.contract import cdr
from heli_sil.contract.answering import SwapTimes
from heli_sil.contract.controller_loop import ControllerLoop
from heli_sil.contract.graph import MOTOR_NAMES, REFERENCE_JOINTS

NS = 1_000_000_000


@pytest.fixture(scope="module")
def made(paper):
    d = design(paper)

    def make_controller(first_angles):
        s = paper.scenario
        return Controller(make_law("nnpd", d, s), first_angles, rng_streams(s.seed)[1])
    return paper, make_controller


def clock():
    clock.now += 0.001
    return clock.now


clock.now = 0.0


def trajectory(paper, n):
    t = np.arange(n) * paper.scenario.sample_time_s
    pos, vel, acc = paper.reference().sample(t)
    angles = np.stack([0.1 * np.sin(t), 0.02 * np.cos(t), -0.3 + 0.05 * t], axis=-1)
    return t, angles, (pos, vel, acc)


def test_the_loop_answers_as_the_law_stepped_directly_and_takes_over_bumplessly(made):
    paper, make_controller = made
    s = paper.scenario
    n = 40
    t, angles, (pos, vel, acc) = trajectory(paper, n)
    stamps = [int(round(k * s.sample_time_s * NS)) for k in range(n)]
    loop = ControllerLoop("nnpd_controller", s, SwapTimes(), 5.0, make_controller, clock)
    reference = cdr.encode_joint_trajectory(0, REFERENCE_JOINTS, [
        (pos[k].tolist(), vel[k].tolist(), acc[k].tolist(), stamps[k]) for k in range(n)])
    assert loop.reference(reference) == (None, "")
    held = np.array([6.0, 6.5])
    commands = []
    for k in range(n):
        state = cdr.encode_joint_state(stamps[k], ["pitch", "roll", "yaw"], angles[k])
        assert loop.state(state)[1] == ""
        if k == 10:  # another controller answered states 0 .. 9: we take over at state 10
            seen = cdr.JointStateEncoder(MOTOR_NAMES, "effort", "pid_controller")
            assert loop.command_seen(seen.encode(stamps[k - 1], held.tolist())) == []
            commands.append(loop.activated())
        else:
            commands.append(loop.answer())
    assert all(c is None for c in commands[:10])
    # the same law stepped by hand: observing 0 .. 9, then taking over from the held command
    direct = make_controller(angles[0])
    for k in range(10):
        direct.observe(angles[k])
    expected = []
    for k in range(10, n):
        ref = Reference(pos[k], vel[k], acc[k])
        if k == 10:
            direct.take_over(angles[k], ref, held)
        expected.append((direct.step(angles[k], ref, s.sample_time_s), float(direct.nn_volts)))
    got = commands[10:]
    assert [c.stamp_ns for c in got] == stamps[10:]
    np.testing.assert_array_equal([c.volts for c in got], [v for v, _ in expected])
    np.testing.assert_array_equal([c.nn_volts for c in got], [nn for _, nn in expected])
    warn, message, values = loop.report(None, with_law=True)
    assert (warn, message) == (False, "ok")
    assert values["state"] == "active" and values["answered"] == n - 10
    assert values["superseded_states"] == 0 and values["refused_states"] == 0
    assert {"nn_w_norm", "compute_mean_us", "answer_wait_max_ms"} <= set(values)


def test_a_refused_state_is_counted_and_reaches_neither_the_rules_nor_the_law(made):
    paper, make_controller = made
    loop = ControllerLoop("pid_controller", paper.scenario, SwapTimes(), 5.0, make_controller,
                          clock)
    bad = cdr.encode_joint_state(0, ["pitch", "roll", "yaw"], [0.0, float("nan"), 0.0])
    msg, reason = loop.state(bad)
    assert reason == "non_finite" and msg.stamp_ns == 0
    assert loop.controller is None and loop.rules.pending is None
    warn, message, values = loop.report(None, with_law=False)
    assert warn and message == "refused {'non_finite': 1} joint states"
    assert values["refused_states"] == 1
    warn, message, _ = loop.report("/nnpd_controller is active: deactivate it first, or use "
                                   "heli-sil swap", with_law=False)
    assert message.startswith("activation refused: /nnpd_controller is active")
