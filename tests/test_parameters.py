"""A node's parameters in the graph: refused at start-up with their reason, validated
when set live, and the gain follows a valid one."""

import signal
import subprocess

from graph_run import RosClient
from helpers import BIN, node_env


def test_bad_parameter_at_start_up_is_rejected_with_its_reason(held_domain):
    domain = held_domain
    res = subprocess.run([str(BIN / "nnpd_controller_node"), "--ros-args", "-p",
                          "nnpd.f_gain:=-1.0"], env=node_env(domain), capture_output=True,
                         text=True, timeout=60)
    assert res.returncode == 2
    # refused as the CLI refuses it (heli_sil.contract.parameter_types), naming the rule
    assert ("parameter nnpd.f_gain=-1.0: outside the range the nodes declare for it, "
            "[1e-09, 1e+06]") in res.stderr, res.stderr
    res = subprocess.run([str(BIN / "pid_controller_node"), "--ros-args", "-p",
                          "lqr.r_weights:=[5.0, 0.0]"], env=node_env(domain),
                         capture_output=True, text=True, timeout=60)
    assert res.returncode == 2
    assert "R needs 2 weights > 0, got [5.0, 0.0]" in res.stderr


def test_live_parameter_sets_are_validated_and_the_gain_follows(held_domain):
    from rclpy.parameter import Parameter
    from rclpy.parameter_client import AsyncParameterClient
    domain = held_domain
    proc = subprocess.Popen([str(BIN / "pid_controller_node")], env=node_env(domain),
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    client = RosClient(domain)
    try:
        params = AsyncParameterClient(client.node, "pid_controller")
        assert params.wait_for_services(timeout_sec=20.0)
        gain0 = list(client.wait(params.get_parameters(["lqr.gain"])).values[0]
                     .double_array_value)
        bad = client.wait(params.set_parameters([Parameter("lqr.r_weights",
                                                           value=[5.0, -1.0])]))
        assert not bad.results[0].successful
        assert "R needs 2 weights > 0" in bad.results[0].reason
        still = client.wait(params.get_parameters(["lqr.r_weights"])).values[0]
        assert list(still.double_array_value) == [5.0, 5.0]
        derived = client.wait(params.set_parameters([Parameter("lqr.gain", value=[0.0] * 16)]))
        assert not derived.results[0].successful and "derived" in derived.results[0].reason
        good = client.wait(params.set_parameters([Parameter("lqr.r_weights",
                                                            value=[1.0, 1.0])]))
        assert good.results[0].successful, good.results[0].reason
        gain1 = list(client.wait(params.get_parameters(["lqr.gain"])).values[0]
                     .double_array_value)
        assert len(gain1) == 16 and abs(gain1[0]) > abs(gain0[0])  # cheaper input, larger gain
    finally:
        client.close()
        proc.send_signal(signal.SIGINT)
        proc.wait(timeout=20)
    assert proc.returncode == 0
