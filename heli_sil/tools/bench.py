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
from typing import Any

import numpy as np
from numpy.typing import NDArray

from heli_sil.tools.orchestrator import DomainLease, RunRequest, run_graph, run_info

PING, PONG = "/bench/ping", "/bench/pong"
Array = NDArray[np.float64]


def echo_main() -> int:
    """The echo side of the ping-pong: every /bench/ping is sent back on /bench/pong."""
    import rclpy
    from rclpy.node import Node
    from sensor_msgs.msg import JointState

    from heli_sil.ros.common import graph_qos, run_node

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

    from heli_sil.contract.graph import MOTOR_NAMES
    from heli_sil.ros.common import graph_qos, joint_state

    env = dict(os.environ, ROS_DOMAIN_ID=str(domain_id), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    echo = subprocess.Popen([sys.executable, "-m", "heli_sil.tools.bench", "echo"], env=env)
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


def solve_ivp_step(f: Any, x: Array, dt: Any) -> Array:
    """The baseline's integrator: scipy's RK45 at rtol 1e-8 over dt, for each state."""
    from scipy.integrate import solve_ivp
    x = np.asarray(x, dtype=float)
    if x.ndim == 1:
        return np.asarray(solve_ivp(lambda _t, y: f(y), (0.0, float(dt)), x, rtol=1e-8,
                                    atol=1e-10).y[:, -1]) if float(dt) > 0 else x
    spans = np.broadcast_to(np.asarray(dt, dtype=float), x.shape[:-1] + (1,))[..., 0]
    out = x.copy()
    for i in np.ndindex(x.shape[:-1]):
        if spans[i] <= 0.0:
            continue

        def g(_t: float, y: Array, i: tuple[int, ...] = i) -> Array:
            full = x.copy()
            full[i] = y
            return np.asarray(f(full)[i])
        out[i] = solve_ivp(g, (0.0, float(spans[i])), x[i], rtol=1e-8, atol=1e-10).y[:, -1]
    return out


def solve_ivp_run(loaded: Any, kind: str, seed: int) -> tuple[float, float]:
    """One closed-loop run the plain way: scipy's solve_ivp per sample, same model and laws.

    The plant is the project's own (stops, events, impacts); only its integrator differs:
    one adaptive RK45 solve per sample instead of 4 fixed RK4 sub-steps.
    """
    import dataclasses

    from heli_core.design import design
    from heli_core.law import Controller, Reference, make_law
    from heli_core.plant import Plant
    from heli_core.seeding import rng_streams

    s = loaded.scenario
    one_solve = dataclasses.replace(loaded.plant_config(), substeps=1)
    plant_rng, controller_rng = rng_streams(seed)
    plant = Plant(one_solve, np.deg2rad(s.initial_posture_deg), plant_rng, solve_ivp_step)
    controller = Controller(make_law(kind, design(loaded), s), plant.angles_rad,
                            controller_rng)
    n = s.n_samples
    ref_pos, ref_vel, ref_acc = loaded.reference().sample(np.arange(n) * s.sample_time_s)
    err = np.zeros(2)
    for k in range(n):
        q = plant.angles_rad
        err += np.abs(ref_pos[k] - q[[0, 2]])
        plant.step(controller.step(q, Reference(ref_pos[k], ref_vel[k], ref_acc[k]),
                                   s.sample_time_s))
    mae = np.rad2deg(err / n)
    return float(mae[0]), float(mae[1])


def bench_montecarlo(runs: int, baseline_runs: int, graph_runs: int, jobs: int) -> str:
    """In-process Monte Carlo vs a per-run solve_ivp loop; through-graph runs per minute."""
    from heli_core.law import law_names
    from heli_core.scenario import load_scenario
    from heli_core.seeding import run_seeds
    from heli_sil.evaluation.montecarlo import run_montecarlo, settings_for

    loaded = load_scenario()
    with tempfile.TemporaryDirectory(prefix="heli-sil-bench-") as tmp:
        start = time.perf_counter()
        run_montecarlo(settings_for(None, runs, ("pid", "nnpd"), 0, False), Path(tmp) / "mc",
                       jobs=jobs, progress=False)
        mc_s = time.perf_counter() - start
        seeds = run_seeds(0, baseline_runs)
        start = time.perf_counter()
        for kind in law_names():
            for seed in seeds:
                solve_ivp_run(loaded, kind, seed)
        per_run_s = (time.perf_counter() - start) / (2 * baseline_runs)
        baseline_s = per_run_s * 2 * runs
        start = time.perf_counter()
        run_montecarlo(settings_for(None, graph_runs, ("pid", "nnpd"), 0, True),
                       Path(tmp) / "graph", jobs=jobs, progress=False)
        graph_s = time.perf_counter() - start
    per_minute = 2 * graph_runs / graph_s * 60
    return (f"in-process Monte Carlo, {runs} runs x 2 controllers, {jobs} workers: {mc_s:.1f} s\n"
            f"solve_ivp loop (RK45, rtol 1e-8, per sample), measured on {2 * baseline_runs} "
            f"runs: {per_run_s:.2f} s per run -> {baseline_s:.0f} s for {2 * runs} runs\n"
            f"speed-up over the solve_ivp loop: {baseline_s / mc_s:.0f}x\n"
            f"through the graph ({2 * graph_runs} runs, {jobs} graphs in parallel): "
            f"{per_minute:.1f} runs/min -> {2 * runs / per_minute:.0f} min for {2 * runs} runs")
