"""One owner of the command interface: the controllers' rule (heli_sil.contract.ownership)
on its own, then through the real lifecycle services of a running graph, with the plant's
guard (heli_sil.contract.commands, ``not_owner``) against a writer that is not ours."""

import os
import re
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest
from graph_run import GraphRun, RosClient, cli, free_domain, wait_until_answering

from heli_sil.contract.ownership import Claims

MS = 1_000_000
PEERS = ("pid_controller", "nnpd_controller")


def claims():
    return Claims("pid_controller", PEERS, window_ns=50 * MS)


def test_a_peer_known_active_or_activating_holds_the_interface():
    c = claims()
    assert c.refusal() is None
    for label in ("activating", "active"):
        c.lifecycle("nnpd_controller", label)
        assert c.holder() == "nnpd_controller"
        assert c.refusal() == (f"/nnpd_controller is {label}: deactivate it first, or use "
                               "heli-sil swap")
    c.lifecycle("nnpd_controller", "deactivating")  # a swap released it
    assert c.refusal() is None


def test_two_controllers_activating_at_once_the_later_name_yields_at_once():
    pid = claims()
    nnpd = Claims("nnpd_controller", PEERS, window_ns=50 * MS)
    pid.lifecycle("nnpd_controller", "activating")
    nnpd.lifecycle("pid_controller", "activating")
    assert pid.verdict() == ("/nnpd_controller is activating: deactivate it first, or use "
                             "heli-sil swap", False)  # refused now
    refusal, may_change = nnpd.verdict()
    assert refusal and may_change  # it waits: the other yields
    nnpd.lifecycle("pid_controller", "inactive")  # pid's refusal took it back
    assert nnpd.verdict() == (None, False)
    pid.lifecycle("nnpd_controller", "active")
    assert pid.verdict()[1]  # an active holder: its release may be on its way (a swap)


def test_a_peer_never_heard_of_holds_it_while_it_answers_and_its_release_wins():
    c = claims()
    c.state(1000 * MS)
    c.command("nnpd_controller", 1000 * MS)  # autostarted before we listened: seen answering
    assert c.holder() == "nnpd_controller"
    assert "is active" in c.refusal()
    c.lifecycle("nnpd_controller", "inactive")  # its lifecycle says more than its answers
    c.command("nnpd_controller", 1000 * MS)
    assert c.holder() is None


def test_a_foreign_writer_holds_it_inside_the_window_and_our_own_commands_never():
    c = claims()
    c.command("pid_controller", 990 * MS)  # our own: not a holder
    c.command("", 1000 * MS)
    c.state(1050 * MS)  # 50 ms: the edge of the window, inside
    assert c.holder() == "" and "a writer without a frame_id" in c.refusal()
    c.state(1050 * MS + 1)  # just outside: it stopped answering
    assert c.holder() is None
    c.command("my_controller", 1060 * MS)
    assert "/my_controller answers the states" in c.refusal()
    c.new_run()  # a session's next run: stamps start again
    assert c.holder() is None


INTRUDER = '''
import rclpy
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
rclpy.init()
node = rclpy.create_node("intruder")
qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
pub = node.create_publisher(JointState, "/voltages", qos)
def answer(state):
    cmd = JointState(name=["front_motor", "rear_motor"], effort=[9.0, 9.0])
    cmd.header.stamp, cmd.header.frame_id = state.header.stamp, "intruder"
    pub.publish(cmd)
node.create_subscription(JointState, "/joint_states", answer, qos)
print("intruding", flush=True)
try:
    rclpy.spin(node)
except KeyboardInterrupt:
    pass
'''


def _change_state(ros, node, transition_id):
    from lifecycle_msgs.srv import ChangeState
    client = ros.node.create_client(ChangeState, f"/{node}/change_state")
    assert client.wait_for_service(timeout_sec=20)
    request = ChangeState.Request()
    request.transition.id = transition_id
    return client.call_async(request)


def _plant_summary(out):
    done = [ln for ln in out.splitlines() if "[heli_plant]" in ln and "done:" in ln]
    assert done, out
    return done[0]


def _nnpd_with_pid_standing_by(domain: int, bag: Path) -> GraphRun:
    """A real-time graph with the NNPD active and the PID inactive (no swap due)."""
    return GraphRun("--controller", "nnpd", "--swap-at", "1000", "--swap-to", "pid", "--mode",
                    "realtime", "--duration", "600", "--domain-id", str(domain), "--bag",
                    str(bag))


def test_activating_a_second_controller_is_refused_and_a_swap_still_works(tmp_path):
    """The two-command mistake: `ros2 lifecycle set /pid_controller activate` while the NNPD
    is active. Refused, naming the holder and the way out; `heli-sil swap` then works."""
    from lifecycle_msgs.msg import Transition
    domain = free_domain()
    run = _nnpd_with_pid_standing_by(domain, tmp_path / "mistake")
    with run:
        wait_until_answering(str(domain), "nnpd_controller", 100)
        ros = RosClient(domain)
        try:
            result = ros.wait(_change_state(ros, "pid_controller",
                                            Transition.TRANSITION_ACTIVATE))
            assert not result.success
        finally:
            ros.close()
        time.sleep(2.0)  # two seconds more of one controller answering
        swap = cli(str(domain), "swap", "--to", "pid")
        assert swap.returncode == 0, swap.stdout + swap.stderr
        wait_until_answering(str(domain), "pid_controller", 100)
        run.interrupt()
        out = run.wait(60)
    assert ("[pid_controller]" in out and "activation refused: /nnpd_controller is active: "
            "deactivate it first, or use heli-sil swap" in out), out
    summary = _plant_summary(out)
    # no second writer's command ever reached the plant (the real-time counts of missing and
    # timed-out samples around the swap depend on the machine's load, not on ownership)
    assert "rejected 0;" in summary, summary
    from heli_sil.evaluation.analysis import read_trajectory
    source = read_trajectory(tmp_path / "mistake").source
    changes = [s for i, s in enumerate(source) if s and (i == 0 or s != source[i - 1])]
    assert changes == ["nnpd_controller", "pid_controller"], changes[:10]


def test_two_simultaneous_activations_leave_one_writer_applied(tmp_path):
    """Both controllers inactive, both asked to activate at once: the plant never applies
    two writers, whatever the controllers decided between them."""
    from lifecycle_msgs.msg import Transition
    domain = free_domain()
    run = _nnpd_with_pid_standing_by(domain, tmp_path / "both")
    with run:
        wait_until_answering(str(domain), "nnpd_controller", 100)
        ros = RosClient(domain)
        try:
            assert ros.wait(_change_state(ros, "nnpd_controller",
                                          Transition.TRANSITION_DEACTIVATE)).success
            futures = [_change_state(ros, n, Transition.TRANSITION_ACTIVATE) for n in PEERS]
            results = [ros.wait(f).success for f in futures]
        finally:
            ros.close()
        time.sleep(3.0)
        run.interrupt()
        out = run.wait(60)
    summary = _plant_summary(out)
    assert sum(results) == 1, (results, out)
    assert "not_owner" not in summary and "duplicate" not in summary, summary


@pytest.mark.parametrize("mode", ["lockstep"])
def test_a_second_writer_that_answers_every_state_is_rejected_as_not_owner(tmp_path, mode):
    domain = free_domain()
    script = tmp_path / "intruder.py"
    script.write_text(textwrap.dedent(INTRUDER))
    run = GraphRun("--controller", "pid", "--duration", "50000", "--mode", mode, "--param",
                   "lockstep_speed_limit=1", "--domain-id", str(domain), "--bag",
                   str(tmp_path / "two"))
    with run:
        wait_until_answering(str(domain), "pid_controller", 100)
        intruder = subprocess.Popen([sys.executable, str(script)], text=True,
                                    stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                    env={**os.environ, "ROS_DOMAIN_ID": str(domain)})
        try:
            diag = cli(str(domain), "diagnostics", "--duration", "4", timeout=60)
        finally:
            intruder.send_signal(2)
            intruder.communicate(timeout=30)
        run.interrupt()
        out = run.wait(60)
    assert ("two writers on /voltages: pid_controller holds the command interface, "
            "intruder's commands are rejected (not_owner)") in diag.stdout, diag.stdout
    summary = _plant_summary(out)
    m = re.search(r"(\d+) states, (\d+) commands applied, 0 missing.*rejected "
                  r"\{'not_owner': (\d+)\}", summary)
    # every state answered and applied but the one in flight when the run was interrupted
    # (Ctrl-C lands between a state and its answer as often as not)
    assert m and int(m[1]) - 1 <= int(m[2]) <= int(m[1]) and int(m[3]) > 100, summary
