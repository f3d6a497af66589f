"""The ROS commands (node, topic, param, diagnostics) on one live real-time graph.

The graph is shared by this module's tests and ends with them: in test_operate.py it stayed
up, at a third of a core, while that module's other tests ran (about 100 s of CPU a suite).
"""

import re

import numpy as np
import pytest
from graph_run import GraphRun, cli, free_domain
from helpers import wait_for


@pytest.fixture(scope="module")
def live_graph(tmp_path_factory):
    domain = free_domain()
    bag = tmp_path_factory.mktemp("live") / "bag"
    # real time: what an operator watches, and light on the machine while the tests inspect it
    run = GraphRun("--controller", "nnpd", "--mode", "realtime", "--duration", "600",
                   "--domain-id", str(domain), "--bag", str(bag))
    yield str(domain)
    run.interrupt()
    run.wait(60)


def test_node_list(live_graph):
    """Every node of the graph is listed. A new participant learns the others' node names as
    each of them answers its discovery, which on a loaded machine took longer than one
    listing's wait (a CI run listed all but /reference): ask again until all are there."""
    expected = {"/heli_plant", "/nnpd_controller", "/reference", "/recorder"}
    listed: list[str] = []

    def all_listed() -> bool:
        res = cli(live_graph, "node", "list")
        assert res.returncode == 0, res.stderr
        listed[:] = res.stdout.split()
        return set(listed) >= expected

    assert wait_for(all_listed, 90, 0.0), listed


def test_topic_list_and_info(live_graph):
    res = cli(live_graph, "topic", "list", "-t")
    assert "/joint_states [sensor_msgs/msg/JointState]" in res.stdout
    assert "/voltages [sensor_msgs/msg/JointState]" in res.stdout
    info = cli(live_graph, "topic", "info", "/voltages", "-v")
    assert info.returncode == 0, info.stderr
    assert "Type: sensor_msgs/msg/JointState" in info.stdout
    # plant, recorder and the controller's own watch of /voltages (it tracks answered states)
    assert "Publisher count: 1" in info.stdout and "Subscription count: 3" in info.stdout
    assert "Node name: nnpd_controller" in info.stdout and "Reliability: RELIABLE" in info.stdout
    missing = cli(live_graph, "topic", "info", "/nope")
    assert missing.returncode == 1 and "Unknown topic '/nope'" in missing.stderr


def test_topic_echo(live_graph):
    res = cli(live_graph, "topic", "echo", "/joint_states", "--times", "2", "--timeout", "30")
    assert res.returncode == 0, res.stderr
    docs = [d for d in res.stdout.split("---\n") if d.strip()]
    assert len(docs) == 2
    assert "name:\n- pitch\n- roll\n- yaw\nposition:\n- " in docs[0]
    field = cli(live_graph, "topic", "echo", "/voltages", "--once", "--field", "name")
    assert field.stdout.startswith("- front_motor\n- rear_motor\n---")


def test_topic_hz(live_graph):
    res = cli(live_graph, "topic", "hz", "/clock", "--duration", "5")
    assert res.returncode == 0, res.stderr
    rates = re.findall(r"average rate: ([\d.]+)\n\tmin: [\d.]+s max: [\d.]+s std dev: "
                       r"[\d.]+s window: \d+", res.stdout)
    # the plant's 100 Hz as this process received it, over the whole window (the last line,
    # 4 s): a loaded machine's stall delivers a burst (one second's line read 149.6 Hz on CI);
    # over 4 s a stall of 0.8 s still reads under 130, and lockstep would be ~1000s
    assert rates and 80 < float(rates[-1]) < 130, res.stdout


def test_param_list_get_set(live_graph):
    listed = cli(live_graph, "param", "list", "/nnpd_controller")
    assert listed.returncode == 0, listed.stderr
    assert "  nnpd.f_gain" in listed.stdout and "  lqr.gain" in listed.stdout
    got = cli(live_graph, "param", "get", "/nnpd_controller", "nnpd.f_gain")
    assert got.stdout.strip() == "Double value is: 20.0"
    bad = cli(live_graph, "param", "set", "/nnpd_controller", "lqr.r_weights", "[5.0, -1.0]")
    assert bad.returncode == 1
    assert "Setting parameter failed: R needs 2 weights > 0" in bad.stderr
    ro = cli(live_graph, "param", "set", "/heli_plant", "mass_step.value", "0.5")
    assert ro.returncode == 1 and "read-only" in ro.stderr
    good = cli(live_graph, "param", "set", "/nnpd_controller", "nnpd.f_gain", "10.0")
    assert good.returncode == 0 and "Set parameter successful" in good.stdout
    assert cli(live_graph, "param", "get", "/nnpd_controller",
               "nnpd.f_gain").stdout.strip() == "Double value is: 10.0"


def key_values(line):
    """{key: value} of one printed status line (heli_sil.ros.introspect.format_status), and
    its stamp (simulated time) as "t"."""
    return {"t": line.split("t=", 1)[1].split(" s]", 1)[0].strip(),
            **dict(kv.split("=", 1) for kv in line.split("): ", 1)[1].split())}


def test_diagnostics_are_published_and_printed_live(live_graph):
    res = cli(live_graph, "diagnostics", "--duration", "3")
    assert res.returncode == 0, res.stderr
    plant = [key_values(ln) for ln in res.stdout.splitlines() if "heli_plant: plant" in ln]
    law = [key_values(ln) for ln in res.stdout.splitlines() if "nnpd_controller: law" in ln]
    assert len(plant) >= 2 and len(law) >= 2, res.stdout  # one status a second each
    p, q = plant[-1], plant[-2]
    assert p["mode"] == "realtime" and p["on_lower_stop"] == "false"  # it flies
    # the plant's own clock: one state a sample period (10 ms), and every state answered
    # (a deadline missed on a loaded machine is counted, never an answer lost)
    # states lead by at most one (the next is out); 1e-6: 38.69 / 0.01 is 3868.9999999999995
    assert abs(int(p["states"]) - float(p["simulated_time_s"]) / 0.01) <= 1 + 1e-6, p
    assert int(p["states"]) - int(q["states"]) == pytest.approx(
        (float(p["t"]) - float(q["t"])) / 0.01, abs=2), (p, q)
    assert int(p["commands_applied"]) + int(p["missing"]) + int(p["timeout_samples"]) \
        >= int(p["states"]) - 2, p
    assert p["rejected"] == "0", p  # our controller sends only well-formed commands
    assert 0.0 <= float(p["saturation_time_s"]) <= float(p["simulated_time_s"])
    assert np.isfinite(float(p["period_jitter_p99_ms"])), p
    c, d = law[-1], law[-2]
    assert c["state"] == "active" and c["refused_states"] == "0", c  # no NaN states
    # at most one answer a state (one a 10 ms of simulated time), and it keeps answering
    rate = (int(c["answered"]) - int(d["answered"])) / (float(c["t"]) - float(d["t"]))
    assert 50.0 < rate <= 101.0, (c, d)
    assert 0.0 < float(c["compute_mean_us"]) < 10_000.0, c  # a step fits its 10 ms sample
    # the weights learn (W starts at 0) and stay bounded (Theorem 1); z = |(W, V)|
    w, v, z = (float(c[k]) for k in ("nn_w_norm", "nn_v_norm", "nn_z_norm"))
    assert w > 0.0 and v > 0.0 and z == pytest.approx(float(np.hypot(w, v)), abs=2e-4), c
