"""The ROS 2 graph end to end: real processes on their own ROS domains."""

import re
import subprocess

import numpy as np
import pytest
from graph_run import GraphRun, free_domain, wait_until_answering
from helpers import BIN, heli_sil

from heli_core.scenario import load_scenario
from heli_core.simulate import simulate
from heli_sil.evaluation.analysis import read_trajectory

MAE = re.compile(r"mae_theta_deg=(\S+) mae_psi_deg=(\S+)$")


@pytest.fixture(scope="module")
def lockstep_nnpd_run(tmp_path_factory):
    bag = tmp_path_factory.mktemp("graph") / "nnpd"
    res = heli_sil("run", "--controller", "nnpd", "--duration", "2", "--seed", "11",
                   "--bag", str(bag))
    return res, bag


def test_graph_run_all_nodes_exit_0_and_bag_is_complete(lockstep_nnpd_run):
    res, bag = lockstep_nnpd_run
    assert res.returncode == 0, res.stdout + res.stderr
    for name in ("recorder", "reference", "nnpd_controller", "heli_plant"):
        assert f"[heli-sil] {name}: exit 0" in res.stdout
    assert MAE.search(res.stdout.strip().splitlines()[-1])
    from mcap_ros2.reader import read_ros2_messages
    stamps: dict[str, list[int]] = {}
    for m in read_ros2_messages(str(bag / f"{bag.name}_0.mcap")):
        s = m.ros_msg.header.stamp
        base = s.sec * 10**9 + s.nanosec
        if m.channel.topic == "/reference":  # the run in chunks: point j at stamp + j T
            stamps.setdefault("/reference", []).extend(
                base + p.time_from_start.sec * 10**9 + p.time_from_start.nanosec
                for p in m.ros_msg.points)
        else:
            stamps.setdefault(m.channel.topic, []).append(base)
    expected = [k * 10_000_000 for k in range(200)]
    assert sorted(stamps["/joint_states"]) == expected  # one state per sample
    assert sorted(stamps["/voltages"]) == expected  # one command per state
    assert sorted(stamps["/reference"]) == [k * 10_000_000 for k in range(201)]
    assert "/clock" not in stamps  # derivable from the states' stamps: not recorded


def test_the_plant_publishes_its_run_summary_as_data_and_the_run_ends_on_it(tmp_path):
    """The summary on /heli_plant/run_summary (transient local) has the run's counts; its
    line is the one the plant logs; the orchestrator ends the run on it (the recorder is
    stopped first, while the plant still lingers: the bag holds every sample)."""
    import time

    from graph_run import RosClient
    from rclpy.qos import DurabilityPolicy
    from std_msgs.msg import String

    from heli_sil.contract.graph import LATCHED, RUN_SUMMARY, TOPIC_TYPES
    from heli_sil.contract.run_summary import RunSummary
    from heli_sil.ros.common import graph_qos
    assert TOPIC_TYPES[RUN_SUMMARY] == "std_msgs/msg/String"
    domain = free_domain()
    client = RosClient(domain)
    got: list[RunSummary] = []
    client.node.create_subscription(
        String, RUN_SUMMARY, lambda m: got.append(RunSummary.from_json(m.data)),
        graph_qos(LATCHED[RUN_SUMMARY], DurabilityPolicy.TRANSIENT_LOCAL))
    try:
        with GraphRun("--controller", "pid", "--duration", "1.5", "--seed", "5", "--domain-id",
                      str(domain), "--bag", str(tmp_path / "bag")) as run:
            deadline = time.monotonic() + 120
            while run.proc.poll() is None and time.monotonic() < deadline:
                client.executor.spin_once(timeout_sec=0.1)
            # what reached this reader before the plant left stays in its history: take it
            # (on a loaded machine the run ended before this loop had taken the summary)
            drain = time.monotonic() + 10
            while not got and time.monotonic() < drain:
                client.executor.spin_once(timeout_sec=0.1)
            out = run.wait(30)
    finally:
        client.close()
    assert run.proc.returncode == 0, out
    assert len(got) == 1, (got, out)
    summary = got[0]
    assert (summary.states, summary.commands_applied, summary.missing, summary.late,
            summary.timeout_samples, summary.rejected) == (150, 150, 0, 0, 0, {}), summary
    assert summary.fault is None and summary.jitter is None and summary.problems() is None
    assert summary.simulated_s == pytest.approx(1.5) and summary.cpu_us_per_sample > 0
    assert "[heli_plant] [INFO]" in out and summary.line() in out, out  # the logged line
    assert "[heli-sil] heli_plant: exit 0" in out, out
    assert len(read_trajectory(tmp_path / "bag").stamp_ns) == 150  # the last samples too


def test_a_graph_runs_outcome_gives_each_nodes_cpu_per_sample_as_data(tmp_path):
    """What bench reads: run_graph_result's CPU per sample of every node of the graph, from
    /proc between the plant's first status with samples and its run summary, no log text."""
    import io

    from heli_sil.contract.graph import CONTROLLERS, PLANT, RECORDER, REFERENCE_NODE
    from heli_sil.tools.orchestrator import RunRequest, run_graph_result, run_info
    loaded = load_scenario()
    out = io.StringIO()
    result = run_graph_result(RunRequest(
        controller="pid", mode="lockstep", seed=3, scenario_file=loaded.path,
        bag_dir=tmp_path / "bag", duration_s=20.0, domain_id=free_domain(),
        run_info=run_info(loaded, 3, controller="pid", mode="lockstep")), out=out,
        measure_cpu=True)
    assert result.code == 0 and result.summary is not None, out.getvalue()
    assert result.summary.states == 2000
    nodes = {d.name for d in (PLANT, REFERENCE_NODE, CONTROLLERS["pid"], RECORDER)}
    assert set(result.node_cpu_us) == nodes, (result.node_cpu_us, out.getvalue())
    # every node on the sample path works on every sample (the reference publishes its
    # horizon ahead: its share may round to 0 at the kernel's 10 ms tick)
    for name in (PLANT.name, "pid_controller", RECORDER.name):
        assert result.node_cpu_us[name] > 0, (name, result.node_cpu_us)


def test_lockstep_graph_equals_in_process_run(lockstep_nnpd_run):
    _, bag = lockstep_nnpd_run
    graph = read_trajectory(bag)
    local = simulate(load_scenario(), "nnpd", seed=11, duration_s=2.0)
    np.testing.assert_allclose(graph.angles_rad, local.angles_rad, rtol=0, atol=1e-12)
    np.testing.assert_allclose(graph.volts, local.volts, rtol=0, atol=1e-9)


def test_bag_decodes_with_rosbags_and_stores_the_run(lockstep_nnpd_run):
    import json

    from rosbags.highlevel import AnyReader
    _, bag = lockstep_nnpd_run
    with AnyReader([bag]) as reader:
        counts = {c.topic: c.msgcount for c in reader.connections}
        n = sum(1 for c, _, raw in reader.messages() if reader.deserialize(raw, c.msgtype))
    assert counts["/joint_states"] == 200 and n == sum(counts.values())
    import yaml
    meta = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert meta["version"] == 9 and meta["ros_distro"] == "jazzy"
    info = json.loads(meta["custom_data"]["heli_sil_run_info"])
    assert info["seed"] == 11 and info["controller"] == "nnpd"
    assert info["scenario"]["mass_step.value"] == 0.178 and "heli_sil_version" in info


def test_two_graphs_side_by_side_without_crosstalk(tmp_path):
    """... and the PID's paced at real time (lockstep_speed_limit=1): its bag is the same."""
    runs = [("pid", 21), ("nnpd", 22)]
    paced = {"pid": ["--param", "lockstep_speed_limit=1"], "nnpd": []}
    procs = [subprocess.Popen([str(BIN / "heli-sil"), "run", "--controller", c, "--duration",
                               "1.5", "--seed", str(s), "--bag", str(tmp_path / c), *paced[c]],
                              stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
             for c, s in runs]
    outs = [p.communicate(timeout=180)[0] for p in procs]
    domains = [re.search(r"\[heli-sil\] domain (\d+);", o).group(1) for o in outs]
    assert domains[0] != domains[1]
    for (controller, seed), proc, out in zip(runs, procs, outs, strict=True):
        assert proc.returncode == 0, out
        graph = read_trajectory(tmp_path / controller)
        assert len(graph.stamp_ns) == 150  # no foreign states
        local = simulate(load_scenario(), controller, seed=seed, duration_s=1.5)
        np.testing.assert_allclose(graph.angles_rad, local.angles_rad, atol=1e-12, err_msg=out)
    wall_s = float(re.search(r"1\.50 s simulated in ([\d.]+) s wall", outs[0]).group(1))
    assert wall_s >= 1.49, outs[0]  # 149 periods between the first state and the last


def test_realtime_mode_runs_and_reports_jitter(tmp_path):
    res = heli_sil("run", "--controller", "pid", "--mode", "realtime", "--duration", "2",
                   "--bag", str(tmp_path / "rt"))
    assert res.returncode == 0, res.stdout + res.stderr
    assert re.search(r"loop period jitter p50 [\d.]+ ms, p99 [\d.]+ ms, max [\d.]+ ms", res.stdout)
    assert len(read_trajectory(tmp_path / "rt").stamp_ns) == 200


def test_ctrl_c_stops_the_whole_graph_cleanly(tmp_path):
    domain = str(free_domain())
    # long enough for any machine (a 120 s run ended, under load, before the test saw it
    # answering); the test ends it. At real time: what it waits for needs no speed.
    run = GraphRun("--controller", "nnpd", "--duration", "50000", "--domain-id", domain,
                   "--bag", str(tmp_path / "intr"), "--param", "lockstep_speed_limit=1")
    wait_until_answering(domain, "nnpd_controller", 20)  # running, not starting up
    run.interrupt()
    out = run.wait(60)
    assert run.proc.returncode == 130, out
    assert "interrupted (SIGINT): stopping the graph" in out
    for name in ("recorder", "reference", "nnpd_controller", "heli_plant"):
        assert f"[heli-sil] {name}: exit 0" in out, out
    assert len(read_trajectory(tmp_path / "intr").stamp_ns) > 10  # the bag was finished
