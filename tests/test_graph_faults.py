"""A fault inside a running graph: a killed controller, a plant fault, bad commands and
non-finite states are named, counted or refused, and the rig stays physical."""

import os
import re
import signal
import subprocess
import threading
import time

import numpy as np
from graph_run import GraphRun, RosClient, clean_stale_shm, free_domain, wait_until_answering
from helpers import BIN, heli_sil, node_env, node_pids

from heli_core.scenario import load_scenario
from heli_core.simulate import simulate
from heli_core.stops import Stops
from heli_sil.evaluation.analysis import read_trajectory


def assert_safe(traj, stops):
    """Every recorded state finite and inside the stops."""
    assert np.all(np.isfinite(traj.angles_rad))
    assert np.all(traj.angles_rad[:, :2] >= np.asarray(stops.lower_rad[:2]) - 1e-12)
    assert np.all(traj.angles_rad[:, :2] <= np.asarray(stops.upper_rad[:2]) + 1e-12)


def test_killing_the_controller_lands_the_body_on_its_table_and_reports_it(tmp_path):
    """SIGKILL of the active controller mid-run: the plant times out and applies 0 V, the
    body-heavy rig falls onto its table, and the bag ends there, every state finite and
    inside the stops."""
    domain = str(free_domain())
    run = GraphRun("--controller", "pid", "--duration", "600", "--domain-id", domain,
                   "--bag", str(tmp_path / "killed"))
    pid = node_pids(run.proc.pid)["pid_controller"]
    wait_until_answering(domain, "pid_controller", 500)  # kill it once it flies the circle
    os.kill(pid, signal.SIGKILL)
    out = run.wait(180)
    clean_stale_shm()  # what the killed node left, before the next graph starts
    assert run.proc.returncode == 1, out
    assert "pid_controller died (killed by SIGKILL)" in out
    assert "command timeout: no valid command" in out and "applying 0 V" in out
    assert "motors off: the body rests on the lower stop at t = " in out
    assert "the body rests on its table; stopping the graph" in out
    assert "pid_controller: killed by SIGKILL  <-- failed" in out
    traj = read_trajectory(tmp_path / "killed")  # the bag is finished and readable
    assert 500 <= len(traj.stamp_ns) < 60000
    assert np.isnan(traj.volts[-1]).all()  # the last states got no command
    stops = Stops.of(load_scenario().parameters.params)
    assert_safe(traj, stops)
    flying = np.flatnonzero(traj.angles_rad[:, 0] > stops.lower_rad[0] + np.deg2rad(5))
    assert len(flying) and flying[-1] > 400  # it flew before the kill
    assert traj.angles_rad[-1, 0] == stops.lower_rad[0], out  # and ends on its table


def test_a_plant_fault_stops_the_plant_and_the_bag_says_where(tmp_path):
    """A non-finite state (injected at 2 s): the plant logs the fault, sets /diagnostics to
    ERROR, publishes no further state and exits 3; the run fails; the bag is complete up to
    the fault and analyze reports it."""
    bag = tmp_path / "fault"
    res = heli_sil("run", "--controller", "pid", "--duration", "5", "--bag", str(bag),
                   "--param", "fault_injection.nonfinite_state_at_s=2.0")
    out = res.stdout
    assert res.returncode == 1, out + res.stderr
    assert "plant fault at t = 2.01 s: non-finite state" in out
    assert "[heli-sil] heli_plant: exit 3  <-- failed" in out
    traj = read_trajectory(bag)
    assert len(traj.stamp_ns) == 201 and traj.stamp_ns[-1] == 2_000_000_000  # 0 .. 2.00 s
    assert not np.isnan(traj.volts).any()  # every published state was answered
    assert_safe(traj, Stops.of(load_scenario().parameters.params))
    ana = heli_sil("analyze", str(bag))
    assert ana.returncode == 1, ana.stdout
    assert re.search(r"FAULT: heli_plant: plant at t = 2\.0\d+ s: plant fault at t = 2\.01 s: "
                     r"non-finite state.*the bag's last state: t = 2\.000 s", ana.stdout)


def test_bad_commands_are_rejected_and_counted_while_the_run_continues(tmp_path):
    from sensor_msgs.msg import JointState

    from heli_sil.ros.common import graph_qos
    domain = free_domain()
    client = RosClient(domain)
    pub = client.node.create_publisher(JointState, "/voltages", graph_qos())
    stop = threading.Event()

    def inject():
        k = 0
        # discovery is not symmetric: the plant may see this publisher (and start) before this
        # publisher sees the plant, and what it sends meanwhile reaches nobody; so the run is
        # long (20 s of wall time: paced at real time) and the injection starts once matched
        while pub.get_subscription_count() < 3 and not stop.is_set():  # plant, pid, recorder
            time.sleep(0.01)
        while not stop.is_set():
            bad = JointState(name=["front_motor", "rear_motor"])
            bad.effort = [float("nan"), 1.0] if k % 2 == 0 else [1.0]
            pub.publish(bad)
            k += 1
            time.sleep(0.002)

    thread = threading.Thread(target=inject, daemon=True)
    thread.start()
    try:  # the plant starts once it is matched with the controller and this injector
        res = heli_sil("run", "--controller", "pid", "--duration", "20", "--domain-id",
                       str(domain), "--bag", str(tmp_path / "bad"), "--param",
                       "min_command_publishers=2", "--param", "lockstep_speed_limit=1",
                       "--param", "lockstep_wait_s=30")  # every state answered, even starved
    finally:
        stop.set()
        thread.join()
        client.close()
    out = res.stdout
    assert res.returncode == 0, out + res.stderr
    m = re.search(r"rejected \{([^}]*)\}", out)
    assert m, out
    assert "'non_finite':" in m.group(1) and "'length':" in m.group(1)
    assert "rejected a command (non_finite)" in out
    assert "2000 commands applied, 0 missing" in out, out[-3000:]
    local = simulate(load_scenario(), "pid", duration_s=20.0)
    np.testing.assert_allclose(read_trajectory(tmp_path / "bad").angles_rad, local.angles_rad,
                               atol=1e-12)


def test_a_controller_refuses_a_non_finite_state(held_domain):
    """A NaN in /joint_states gets no command (it cannot be passed on); a good state does."""
    from sensor_msgs.msg import JointState
    from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

    from heli_sil.ros.common import graph_qos, to_time
    domain = held_domain
    proc = subprocess.Popen([str(BIN / "pid_controller_node"), "--ros-args", "-p",
                             "min_subscribers:=0"], env=node_env(domain),
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    client = RosClient(domain)
    answers = []
    try:
        state_pub = client.node.create_publisher(JointState, "/joint_states", graph_qos())
        ref_pub = client.node.create_publisher(JointTrajectory, "/reference", graph_qos())
        client.node.create_subscription(JointState, "/voltages", answers.append, graph_qos())
        deadline = time.monotonic() + 30
        while (state_pub.get_subscription_count() < 1 or ref_pub.get_subscription_count() < 1
               or client.node.count_publishers("/voltages") < 1):
            client.executor.spin_once(timeout_sec=0.1)
            assert time.monotonic() < deadline, "the controller did not match"
        for k, position in enumerate(([float("nan"), 0.0, 0.0], [-0.47, 0.0, 0.0])):
            stamp = to_time(k * 10_000_000)
            ref = JointTrajectory(joint_names=["pitch", "yaw"])
            ref.header.stamp = stamp
            ref.points = [JointTrajectoryPoint(positions=[-0.47, 0.0], velocities=[0.0, 0.0],
                                               accelerations=[0.0, 0.0])]
            ref_pub.publish(ref)
            state = JointState(name=["pitch", "roll", "yaw"], position=position)
            state.header.stamp = stamp
            state_pub.publish(state)
        deadline = time.monotonic() + 20
        while not answers and time.monotonic() < deadline:
            client.executor.spin_once(timeout_sec=0.1)
        end = time.monotonic() + 1.0  # nothing more comes
        while time.monotonic() < end:
            client.executor.spin_once(timeout_sec=0.1)
    finally:
        client.close()
        proc.send_signal(signal.SIGINT)
        log = proc.communicate(timeout=30)[0]
    assert [a.header.stamp.nanosec for a in answers] == [10_000_000], log
    assert np.all(np.isfinite(answers[0].effort))
    assert "refused a joint state (non_finite)" in log
