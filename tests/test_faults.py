"""Fault injection (marker ``faults``): each fault checks from the bag that nothing was lost.

A node killed at a random sample, the orchestrator interrupted by SIGINT or SIGTERM at a
random time, the disk filling up while recording. The sample at which each fault strikes is
drawn from a seeded generator (reproducible): the fault strikes once the controller's
diagnostics say it has answered that many states. Everything waits on events (diagnostics,
lines of output, exits), never on a fixed sleep.
"""

from __future__ import annotations

import os
import random
import re
import shutil
import signal
import subprocess
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from graph_run import GraphRun, clean_stale_shm, free_domain, wait_until_answering
from helpers import gone, node_pids

from heli_sil.evaluation.analysis import analyze_bag, read_trajectory

pytestmark = pytest.mark.faults
NODES = ("heli_plant", "nnpd_controller", "reference", "recorder")


def _random_sample(what: str) -> int:
    """A reproducible random sample to strike at (one stream per fault)."""
    return random.Random(what).randint(100, 2000)


def _start(bag: Path, strike_at: int) -> GraphRun:
    """A 600 s lockstep run, returned once its controller has answered ``strike_at`` states.

    Paced at 4x real time (lockstep_speed_limit; the bag is the same): the run only waits for
    the strike, and then for the body to land, and at full speed it took both cores meanwhile.
    """
    domain = str(free_domain())
    run = GraphRun("--controller", "nnpd", "--duration", "600", "--domain-id", domain,
                   "--bag", str(bag), "--param", "lockstep_speed_limit=4")
    try:
        wait_until_answering(domain, "nnpd_controller", strike_at)
    except BaseException:
        run.__exit__()
        raise
    return run


def _assert_nothing_lost(bag: Path) -> np.ndarray:
    """Every state from t = 0 to the bag's end is there, paired with its reference."""
    report = analyze_bag(bag)
    assert report.error is None, report
    assert not [w for w in report.warnings if w.startswith("gap")], report.warnings
    traj = read_trajectory(bag)
    stamps = traj.stamp_ns
    assert stamps[0] == 0 and np.all(np.diff(stamps) == 10_000_000), "states missing"
    return traj.volts


@pytest.mark.parametrize("victim", NODES)
def test_sigkill_of_a_node_is_named_the_rest_stops_and_the_bag_holds_up_to_it(tmp_path,
                                                                               victim):
    bag = tmp_path / "bag"
    strike_at = _random_sample(victim)
    with _start(bag, strike_at) as run:
        pids = node_pids(run.proc.pid)  # the processes themselves (psutil), not the log
        os.kill(pids[victim], signal.SIGKILL)
        out = run.wait(240)
        clean_stale_shm()  # what the killed node left, before the next graph starts
        assert run.proc.returncode == 1, out
        assert f"{victim} died (killed by SIGKILL)" in out, out
        for name in NODES:  # every node ended and was reported
            assert re.search(rf"\[heli-sil\] {name}: ", out), out
            assert gone(pids[name]), name
    volts = _assert_nothing_lost(bag)
    report = analyze_bag(bag)
    if victim == "recorder":  # its bag is cut where it died: analyze says where
        assert any("cut off mid-write" in w or "no metadata.yaml" in w
                   for w in report.warnings), report.warnings
        # it flushes every 0.2 s of wall time: at most that much of the stepping is lost
        assert len(volts) >= strike_at - 400, (len(volts), strike_at)
    else:
        assert any(w.startswith("ends early") for w in report.warnings), report.warnings
        answered = ~np.isnan(volts[:, 0])
        first_unanswered = int(np.argmin(answered)) if not answered.all() else len(answered)
        # answered from the first state on, until the death took the commands away
        assert first_unanswered > 0 and not answered[first_unanswered:].any(), (
            np.flatnonzero(~answered)[:20], report.warnings, out[-3000:])
        if victim in ("nnpd_controller", "reference"):  # no commands: the body lands
            assert "the body rests on its table" in out, out


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_sigint_or_sigterm_to_the_orchestrator_ends_cleanly_with_a_complete_bag(tmp_path, sig):
    bag = tmp_path / "bag"
    with _start(bag, _random_sample(sig.name)) as run:
        run.proc.send_signal(sig)
        out = run.wait(120)
    assert run.proc.returncode == 128 + sig, out
    assert f"interrupted ({sig.name}): stopping the graph" in out
    for name in NODES:
        assert f"[heli-sil] {name}: exit 0" in out, out
    volts = _assert_nothing_lost(bag)
    assert np.isnan(volts[:, 0]).sum() <= 1  # at most the state published as it stopped
    assert (bag / "metadata.yaml").is_file()


def test_a_full_disk_stops_recording_with_one_error_and_the_run_with_it(tmp_path):
    if shutil.which("mount") is None or os.geteuid() != 0:
        pytest.skip("needs root and mount(8) for a small tmpfs")
    disk = tmp_path / "small_disk"
    disk.mkdir()
    # 1 MB: about 4000 samples of bag (lockstep at full speed until it is full)
    mounted = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=1m", "tmpfs", str(disk)],
                             capture_output=True, text=True)
    if mounted.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here: {mounted.stderr.strip()}")
    try:
        bag = disk / "bag"
        with GraphRun("--controller", "nnpd", "--duration", "600", "--domain-id",
                      str(free_domain()), "--bag", str(bag)) as run:
            out = run.wait(300)
        errors = [line for line in out.splitlines() if line.startswith("[recorder]")
                  and "ERROR" in line]
        assert len(errors) == 1 and "No space left on device" in errors[0], out
        assert run.proc.returncode == 1, out
        assert "recorder died (exit 4)" in out, out
        summary = next(line for line in out.splitlines() if "[heli_plant]" in line
                       and "done:" in line)
        # before the recorder stopped, the loop was not disturbed
        assert " 0 missing, 0 late, 0 samples at 0 V" in summary, summary
        _assert_nothing_lost(bag)
    finally:
        subprocess.run(["umount", "-l", str(disk)], capture_output=True)


def test_a_flood_of_malformed_commands_is_rejected_and_counted_on_schedule(tmp_path):
    """10 kHz of bad /voltages for 5 s in real time: wrong names and lengths, NaN and inf,
    future stamps, bytes that are no JointState. The plant rejects and counts each one by its
    reason, applies only the controller's commands (or 0 V), every node stays up and the bag
    stays whole. (On 2 cores the flood's publisher takes one core and the readers the other:
    the schedule slips, and answers come late; the note gives the numbers.)"""
    from graph_run import RosClient
    from sensor_msgs.msg import JointState

    from heli_sil.contract import cdr
    from heli_sil.ros.common import graph_qos
    domain = free_domain()
    client = RosClient(domain)
    pub = client.node.create_publisher(JointState, "/voltages", graph_qos())
    motors = ("front_motor", "rear_motor")
    future_ns = 10**13  # 10^4 s ahead: a state not published yet
    bad = [cdr.encode_joint_state(0, ("front_motor", "tail"), effort=(1.0, 1.0)),
           cdr.encode_joint_state(0, motors, effort=(1.0,)),
           cdr.encode_joint_state(0, motors, effort=(float("nan"), 1.0)),
           cdr.encode_joint_state(0, motors, effort=(1.0, float("inf"))),
           cdr.encode_joint_state(future_ns, motors, effort=(1.0, 1.0)),
           b"\x00\x01\x00\x00" + bytes(3)]
    sent = {"n": 0}
    stop = threading.Event()

    def flood() -> None:
        period_s, next_at, end = 1e-4, time.perf_counter(), time.perf_counter() + 5.0
        while not stop.is_set() and next_at < end:
            pub.publish(bad[sent["n"] % len(bad)])
            sent["n"] += 1
            next_at += period_s
            while time.perf_counter() < next_at:
                pass

    try:
        with GraphRun("--controller", "nnpd", "--mode", "realtime", "--duration", "8",
                      "--domain-id", str(domain), "--bag", str(tmp_path / "bag")) as run:
            thread = threading.Thread(target=flood, daemon=True)
            thread.start()
            out = run.wait(120)
    finally:
        stop.set()
        client.close()
    assert run.proc.returncode == 0, out
    assert sent["n"] > 20000, sent  # the flood ran (a loaded machine publishes less)
    summary = next(line for line in out.splitlines() if "done: 800 states" in line)
    rejected = re.search(r"rejected \{([^}]*)\}", summary).group(1)
    for reason in ("names", "length", "non_finite", "future", "malformed"):
        assert f"'{reason}':" in rejected, summary
    applied = int(re.search(r"(\d+) commands applied", summary).group(1))
    zero = int(re.search(r"(\d+) samples at 0 V", summary).group(1))
    assert applied + zero == 800, summary  # each sample: the controller's command, or 0 V
    for name in NODES:
        assert f"[heli-sil] {name}: exit 0" in out, out  # nobody fell over
    report = analyze_bag(tmp_path / "bag")
    _assert_nothing_lost(tmp_path / "bag")
    assert {seg["controller"] for seg in report.segments} <= {"nnpd_controller", "(no command)"}
    traj = read_trajectory(tmp_path / "bag")
    assert set(traj.source) <= {"nnpd_controller", ""}  # no flood message paired with a state
