"""What the tests share and no graph needs: the installed executables, one way to run
``heli-sil``, the environment of a test-side node, process checks (by pid, and by the tag a
case's processes carry) and the Monte Carlo's rows.

A module of its own, not part of ``graph_run`` (which starts and watches a graph in the
background): the tests that start no graph (the CLI's, the user errors', the evaluation's)
take these without the graph's machinery.
"""

from __future__ import annotations

import csv
import os
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import psutil

from heli_sil.contract.graph import CONTROLLERS, FOXGLOVE, PLANT, RECORDER, REFERENCE_NODE
from heli_sil.tools.leases import started_s

BIN = Path(sys.executable).parent  # the environment's executables: heli-sil, the nodes, fastdds
# An environment variable a case sets on what it starts, to find every process of it: a forked
# node's /proc/PID/environ is its fork server's, which is the graph's, so the tag reaches them
# all, whatever their names.
TAG = "HELI_SIL_TEST_TAG"
# the product's packages (the layers' contract and the tests that read the tree)
PACKAGES = ("heli_core", "heli_sil", "heli_plant_node", "reference_node", "pid_controller_node",
            "nnpd_controller_node")


def heli_sil(*args: str, timeout: float = 180, **kw: Any) -> subprocess.CompletedProcess[str]:
    """``heli-sil ARGS`` as a user runs it, its output captured as text (``kw``: env, cwd)."""
    return subprocess.run([str(BIN / "heli-sil"), *args], capture_output=True, text=True,
                          timeout=timeout, **kw)


def node_env(domain: int | str) -> dict[str, str]:
    """The environment of a process a test starts by hand on ROS domain ``domain``."""
    return dict(os.environ, ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")


def gone(pid: int) -> bool:
    """The process has ended: there is none of that pid, or it is a zombie (ended, its
    parent has yet to reap it)."""
    return started_s(pid) < 0


def ppid(pid: int) -> int:
    """Its parent's pid (0: it has gone)."""
    try:
        return psutil.Process(pid).ppid()
    except psutil.Error:
        return 0


def cmdline(pid: int) -> str:
    """Its command line, arguments joined by spaces ("": it has gone)."""
    try:
        return " ".join(psutil.Process(pid).cmdline())
    except psutil.Error:
        return ""


def tagged(tag: str) -> list[int]:
    """The live (not zombie) processes whose environment holds ``TAG=tag``."""
    found = []
    for proc in psutil.process_iter():
        try:
            if proc.environ().get(TAG) == tag:
                found.append(proc.pid)
        except psutil.Error:  # gone meanwhile, a zombie, or not ours to read
            continue
    return [p for p in found if not gone(p)]


# a graph's nodes by their console script (the contract's declarations)
_NODE_SCRIPTS = {d.executable: d.name for d in (PLANT, REFERENCE_NODE, RECORDER, FOXGLOVE,
                                                *CONTROLLERS.values())}


def node_pids(run_pid: int) -> dict[str, int]:
    """The running graph's node processes by node name: those of the run's descendants
    (psutil: exec'd, or forked by its fork server) whose command is a node's script."""
    found = {}
    for proc in psutil.Process(run_pid).children(recursive=True):
        words = cmdline(proc.pid).split()
        if len(words) > 1 and Path(words[0]).name.startswith("python"):  # an exec'd script
            words = words[1:]
        name = _NODE_SCRIPTS.get(Path(words[0]).name) if words else None
        if name is not None and not gone(proc.pid):
            found[name] = proc.pid
    return found


def wait_for(done: Callable[[], bool], within_s: float, every_s: float = 0.01) -> bool:
    """Whether ``done()`` holds within ``within_s``, looked at every ``every_s``: the one
    deadline every wait of the suite has (a loaded machine makes a wait long, never endless)."""
    deadline = time.monotonic() + within_s
    while not done():
        if time.monotonic() >= deadline:
            return False
        time.sleep(every_s)
    return True


def gone_within(pid: int, within_s: float) -> bool:
    """Whether ``pid`` ends (``gone``) within ``within_s``."""
    return wait_for(lambda: gone(pid), within_s)


def wait_gone(pid: int, within_s: float = 60.0) -> None:
    """Block until ``pid`` has ended (``gone``); fail after ``within_s``."""
    assert gone_within(pid, within_s), f"pid {pid} still runs"


def assert_no_graph_left(tmp_dir: Path, within_s: float = 60.0) -> None:
    """No node of a session graph started with TMPDIR=``tmp_dir`` runs (they may still be on
    their way out). Only the test's own: another test process may have a session up now."""
    pattern = f"{tmp_dir}/heli-sil-session-"
    deadline = time.monotonic() + within_s
    while True:
        left = subprocess.run(["pgrep", "-af", pattern], capture_output=True,
                              text=True).stdout
        left = "\n".join(ln for ln in left.splitlines() if "pgrep" not in ln)
        if not left:
            return
        assert time.monotonic() < deadline, f"graph processes left behind: {left}"
        time.sleep(0.2)


def run_table(out: Path) -> list[dict[str, str]]:
    """A Monte Carlo's ``runs.csv`` in ``out`` as it is written, every column, by run."""
    with (out / "runs.csv").open(newline="") as fh:
        return sorted(csv.DictReader(fh), key=lambda r: (r["controller"], int(r["run"])))


def rows(out: Path) -> list[tuple[str, int, int, float, float]]:
    """A Monte Carlo's ``runs.csv`` in ``out``: (controller, run, seed, MAE theta, MAE psi),
    sorted."""
    return sorted((r["controller"], int(r["run"]), int(r["seed"]), float(r["mae_theta_deg"]),
                   float(r["mae_psi_deg"])) for r in run_table(out))
