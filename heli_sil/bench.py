"""Benchmarks (never tests): measured as ratios within one run on this machine.

``heli-sil bench lockstep``: the full lockstep graph's simulated seconds per wall second, and
the plain two-process DDS ping-pong rate (same executor, QoS and message type: the transport
bound of any lockstep loop), and their ratio in steps per round trip.
"""

from __future__ import annotations

import io
import os
import re
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from heli_sil.orchestrator import DomainLease, RunRequest, run_graph, run_info

PING, PONG = "/bench/ping", "/bench/pong"


def echo_main() -> int:
    """The echo side of the ping-pong: every /bench/ping is sent back on /bench/pong."""
    import rclpy
    from rclpy.node import Node
    from sensor_msgs.msg import JointState

    from heli_sil.ros_common import graph_qos, run_node

    def factory() -> Node:
        node = rclpy.create_node("bench_echo")
        pub = node.create_publisher(JointState, PONG, graph_qos())
        node.create_subscription(JointState, PING, pub.publish, graph_qos())
        return node

    return run_node(factory)


def pingpong_rate(round_trips: int, domain_id: int) -> tuple[float, float]:
    """(round trips per second, median round trip in ms) between this process and an echo."""
    import rclpy
    from rclpy.experimental import EventsExecutor
    from sensor_msgs.msg import JointState

    from heli_sil.graph import MOTOR_NAMES
    from heli_sil.ros_common import graph_qos, joint_state

    env = dict(os.environ, ROS_DOMAIN_ID=str(domain_id), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    echo = subprocess.Popen([sys.executable, "-m", "heli_sil.bench", "echo"], env=env)
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=domain_id)
    try:
        node = rclpy.create_node("bench_ping", context=context)
        answered: list[bool] = []
        pub = node.create_publisher(JointState, PING, graph_qos())
        node.create_subscription(JointState, PONG, lambda _: answered.append(True), graph_qos())
        executor = EventsExecutor(context=context)  # the graph's executor (make_executor)
        executor.add_node(node)
        deadline = time.monotonic() + 30
        while pub.get_subscription_count() < 1 or node.count_publishers(PONG) < 1:
            executor.spin_once(timeout_sec=0.05)
            if time.monotonic() > deadline:
                raise RuntimeError("ping-pong echo not matched within 30 s")
        msg = joint_state(0, MOTOR_NAMES, effort=np.zeros(2))
        for _ in range(50):  # warm-up, also lets the echo's publisher match us
            answered.clear()
            pub.publish(msg)
            executor.spin_once(timeout_sec=1.0)
        rtts = []
        for _ in range(round_trips):
            answered.clear()
            t0 = time.perf_counter()
            pub.publish(msg)
            while not answered:
                executor.spin_once(timeout_sec=1.0)
            rtts.append(time.perf_counter() - t0)
        return round_trips / sum(rtts), float(np.median(rtts)) * 1e3
    finally:
        echo.send_signal(signal.SIGINT)
        echo.wait(timeout=10)
        rclpy.try_shutdown(context=context)


def bench_lockstep(duration_s: float, round_trips: int) -> str:
    """Run both measurements; returns the report text."""
    from heli_core.scenario import load_scenario

    lease = DomainLease()
    domain = lease.domain_id
    lease.release()
    rate, median_ms = pingpong_rate(round_trips, domain)
    loaded = load_scenario()
    with tempfile.TemporaryDirectory(prefix="heli-sil-bench-") as tmp:
        out = io.StringIO()
        req = RunRequest(controller="nnpd", mode="lockstep", seed=0,
                         scenario_file=loaded.path, bag_dir=Path(tmp) / "bag",
                         duration_s=duration_s, domain_id=None,
                         run_info=run_info(loaded, 0, controller="nnpd", mode="lockstep"))
        code = run_graph(req, out=out)
        text = out.getvalue()
    m = re.search(r"([\d.]+) s simulated in ([\d.]+) s wall", text)
    if code != 0 or m is None:
        raise RuntimeError(f"the graph run failed:\n{text}")
    sim, wall = float(m.group(1)), float(m.group(2))
    speed = sim / wall
    steps_per_s = speed / loaded.scenario.sample_time_s
    return (f"ping-pong (2 processes, reliable, EventsExecutor): {rate:.0f} round trips/s, "
            f"median {median_ms:.3f} ms\n"
            f"lockstep graph (5 nodes, NNPD, {sim:.0f} s simulated): {speed:.1f}x real time = "
            f"{steps_per_s:.0f} samples/s\n"
            f"ratio samples/s : round trips/s = {steps_per_s / rate:.2f}")


if __name__ == "__main__":
    sys.exit(echo_main() if sys.argv[1:] == ["echo"] else 2)
