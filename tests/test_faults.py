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
from pathlib import Path

import numpy as np
import pytest
from graph_run import GraphRun, free_domain, wait_until_answering

from heli_sil.evaluation.analysis import analyze_bag, read_trajectory

pytestmark = pytest.mark.faults
os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
NODES = ("heli_plant", "nnpd_controller", "reference", "recorder")


def _random_sample(what: str) -> int:
    """A reproducible random sample to strike at (one stream per fault)."""
    return random.Random(what).randint(100, 2000)


def _start(bag: Path, strike_at: int) -> GraphRun:
    """A 600 s lockstep run, returned once its controller has answered ``strike_at`` states."""
    domain = str(free_domain())
    run = GraphRun("--controller", "nnpd", "--duration", "600", "--domain-id", domain,
                   "--bag", str(bag))
    wait_until_answering(domain, "nnpd_controller", strike_at)
    return run


def _pids(out: str) -> dict[str, int]:
    return {m.group(1): int(m.group(2)) for m in re.finditer(r"started (\S+) \(pid (\d+)\)", out)}


def _gone(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return True
    return False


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
    run = _start(bag, strike_at)
    pids = _pids("".join(run.lines))
    os.kill(pids[victim], signal.SIGKILL)
    out = run.wait(240)
    assert run.proc.returncode == 1, out
    assert f"{victim} died (killed by SIGKILL)" in out, out
    for name in NODES:  # every node ended and was reported
        assert re.search(rf"\[heli-sil\] {name}: ", out), out
        assert _gone(pids[name]), name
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
    run = _start(bag, _random_sample(sig.name))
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
    mounted = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=3m", "tmpfs", str(disk)],
                             capture_output=True, text=True)
    if mounted.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here: {mounted.stderr.strip()}")
    try:
        bag = disk / "bag"
        run = GraphRun("--controller", "nnpd", "--duration", "600", "--domain-id",
                       str(free_domain()), "--bag", str(bag))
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
