"""No node outlives its supervisor (issue 27; marker ``faults``).

The orchestrator, a Monte Carlo worker and a fork server are SIGKILLed at seeded random
moments, most of them in a graph's start-up (between the first and the last node's start).
After each, within a bound, no process of that graph runs outside a live supervisor's tree and
its domain is free (or leased again, by a live supervisor). Every process a case starts
carries a tag in its environment (a forked node's /proc/PID/environ is its server's, which is
the graph's): the processes of the case are found by it, not by their names.

``HELI_SIL_KILL_MOMENTS`` moments per case (default 3 in the suite; the closing note's count
is 20: ``HELI_SIL_KILL_MOMENTS=20 pytest -m faults tests/test_supervision.py``).
"""

from __future__ import annotations

import os
import random
import re
import signal
import subprocess
import sys
import threading
import time
from collections import Counter
from pathlib import Path

import psutil
import pytest
from graph_run import clean_stale_shm, free_domain
from helpers import BIN, TAG, cmdline, gone, heli_sil, node_pids, ppid, tagged

from heli_sil.tools.leases import DomainInUse, DomainLease, describe_domain

pytestmark = pytest.mark.faults
MOMENTS = int(os.environ.get("HELI_SIL_KILL_MOMENTS", "3"))
GONE_WITHIN_S = 20.0  # after the kill: the kernel's SIGKILLs, and the processes' exits
RUN_NODES, SESSION_NODES = 4, 5  # a `heli-sil run` graph's nodes, a session graph's


def _fork_server(root: int) -> int | None:
    """The fork server under ``root``'s process tree (psutil: the tree only, not all of /proc,
    which a poll every millisecond would read while the graph starts on the same 2 cores)."""
    try:
        tree = psutil.Process(root).children(recursive=True)
    except psutil.Error:  # the root has gone
        return None
    return next((p.pid for p in tree if "heli_sil.tools.forkserver" in cmdline(p.pid)), None)


def _domains_of(pid: int) -> list[int]:
    """The ROS domain in ``pid``'s environment ([] if it has gone)."""
    try:
        environ = Path(f"/proc/{pid}/environ").read_bytes()
    except OSError:
        return []
    return [int(d) for d in re.findall(rb"ROS_DOMAIN_ID=(\d+)", environ)]


def _escaped(tag: str, root: int | None) -> list[str]:
    """Tagged processes not under the live supervisor ``root`` (None: none may be left)."""
    left = []
    for pid in tagged(tag):
        up = pid
        while up not in (0, 1, os.getpid()) and up != root:
            up = ppid(up)
        if root is None or up != root:
            left.append(f"{pid} (ppid {ppid(pid)}): {cmdline(pid)[:100]}")
    return left


def _assert_gone(tag: str, root: int | None, what: str) -> None:
    deadline = time.monotonic() + GONE_WITHIN_S
    while left := _escaped(tag, root):
        assert time.monotonic() < deadline, f"{what}: left after {GONE_WITHIN_S} s: {left}"
        time.sleep(0.05)


def _assert_free_or_ours(domain: int, tag: str, root: int | None, what: str) -> None:
    """No process of the case outside ``root``'s tree holds ``domain``'s lease, and its lease
    is not stale. (Another run may have leased the domain since: it is free for that.)"""
    deadline = time.monotonic() + GONE_WITHIN_S
    while True:
        use = describe_domain(domain)
        ours = set(tagged(tag))
        if use is None or (not use.stale and not any(
                h.pid in ours and h.pid in {int(x.split()[0]) for x in _escaped(tag, root)}
                for h in use.holders)):
            return
        assert time.monotonic() < deadline, f"{what}: {use.describe()}"
        time.sleep(0.05)


class Lines:
    """The lines of a stream (or of a growing file), read in a thread, with events on them."""

    def __init__(self, stream=None, path: Path | None = None) -> None:
        self.lines: list[str] = []
        self._stream, self._path = stream, path
        self._done = threading.Event()
        self._thread = threading.Thread(target=self._read, daemon=True)
        self._thread.start()

    def _read(self) -> None:
        if self._stream is not None:
            for line in self._stream:
                self.lines.append(line)
            return
        while not self._done.is_set():
            if self._path is not None and self._path.exists():
                self.lines = self._path.read_text(errors="replace").splitlines(keepends=True)
            time.sleep(0.005)



class Starts:
    """The nodes a run has started, from its process tree (psutil), never from its output:
    its descendants that run a node's script (forked or exec'd), each counted once."""

    def __init__(self, proc: subprocess.Popen, out: Lines) -> None:
        self.proc, self.out = proc, out
        self._seen: set[int] = set()

    def count(self) -> int:
        try:
            self._seen |= set(node_pids(self.proc.pid).values())
        except psutil.Error:  # the run has ended
            pass
        return len(self._seen)

    def wait(self, n: int, timeout_s: float = 120.0) -> None:
        """Until ``n`` nodes have been started (or the run has ended)."""
        deadline = time.monotonic() + timeout_s
        while self.count() < n and self.proc.poll() is None:
            assert time.monotonic() < deadline, "".join(self.out.lines[-30:])
            time.sleep(0.002)

    def stop(self) -> None:
        self._done.set()


def _moment(rng: random.Random, nodes: int) -> tuple[int, float]:
    """Kill after this many of ``nodes`` node starts (0: before any), and this long after (s).

    Most moments fall in the start-up, between the first and the last node's start: a few
    milliseconds after one of them (the fork server forks the next within milliseconds). The
    rest fall before it (the fork server importing, up to 1 s) or once all are up.
    """
    after = rng.choice([0, *[k for k in range(1, nodes) for _ in (0, 1, 2)], nodes])
    delay = 1.0 if after == 0 else 0.005 if after < nodes else 0.5
    return after, rng.uniform(0.0, delay)


def _spawn(argv: list[str], tag: str) -> tuple[subprocess.Popen, Lines]:
    proc = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                            env={**os.environ, TAG: tag})
    return proc, Lines(proc.stdout)


def _spawn_run(domain: int, bag: Path, tag: str) -> tuple[subprocess.Popen, Lines]:
    """``heli-sil run`` of a 2 s NNPD run, its processes tagged ``tag``."""
    return _spawn([str(BIN / "heli-sil"), "run", "--controller", "nnpd", "--duration", "2",
                   "--domain-id", str(domain), "--bag", str(bag)], tag)


def _finish(proc: subprocess.Popen) -> None:
    if proc.poll() is None:
        proc.kill()
    proc.wait(timeout=60)


def _phase(starts: int, nodes: int) -> str:
    """Where a kill fell: before the first node's start, in the start-up, or after it."""
    return "before" if starts == 0 else "start-up" if starts < nodes else "up"


def test_a_killed_orchestrator_leaves_no_node_and_a_free_domain(tmp_path):
    rng = random.Random("orchestrator")
    phases = []
    for i in range(MOMENTS):
        after, delay = _moment(rng, RUN_NODES)
        domain, tag = free_domain(), f"orch-{os.getpid()}-{i}"
        proc, out = _spawn_run(domain, tmp_path / f"b{i}", tag)
        try:
            starts = Starts(proc, out)
            starts.wait(after)
            time.sleep(delay)
            proc.kill()
            phases.append(_phase(starts.count(), RUN_NODES))
        finally:
            _finish(proc)
        what = f"moment {i} ({after} starts + {delay:.3f} s: {phases[-1]})"
        _assert_gone(tag, None, what)
        _assert_free_or_ours(domain, tag, None, what)
    clean_stale_shm()
    print(f"orchestrator: {len(phases)} kills by phase: {Counter(phases)}")


def test_a_killed_fork_server_takes_its_nodes_and_the_run_ends_in_order(tmp_path):
    """Its nodes die with it; the orchestrator, alive, starts the rest on their own or sees a
    death and stops its graph: it ends, and then nothing of the graph is left."""
    rng = random.Random("forkserver")
    phases = []
    for i in range(MOMENTS):
        after, delay = _moment(rng, RUN_NODES)
        domain, tag = free_domain(), f"fork-{os.getpid()}-{i}"
        proc, out = _spawn_run(domain, tmp_path / f"b{i}", tag)
        try:
            server = None
            deadline = time.monotonic() + 120
            while server is None and proc.poll() is None:
                server = _fork_server(proc.pid)
                assert time.monotonic() < deadline, "no fork server"
                time.sleep(0.001)
            starts = Starts(proc, out)
            starts.wait(after)
            time.sleep(delay)
            phases.append(_phase(starts.count(), RUN_NODES))
            if server is not None:
                try:
                    os.kill(server, signal.SIGKILL)
                except ProcessLookupError:
                    pass  # it had ended: the graph had all its nodes
            what = f"moment {i} ({after} starts + {delay:.3f} s)"
            _assert_gone(tag, proc.pid, what)  # nothing outside the live orchestrator
            proc.wait(timeout=180)
        finally:
            _finish(proc)
        _assert_gone(tag, None, what)
        _assert_free_or_ours(domain, tag, None, what)
    clean_stale_shm()
    print(f"fork server: {len(phases)} kills by phase: {Counter(phases)}")


def _children(pid: int) -> int:
    """The processes ``pid`` has started (a fork server's: the nodes it forked)."""
    try:
        return len(psutil.Process(pid).children())
    except psutil.Error:  # it has gone
        return 0


@pytest.mark.parametrize("engine", ["pool", "dask"])
def test_a_killed_monte_carlo_worker_leaves_no_node_of_its_graph(tmp_path, engine):
    """The worker process that holds a graph that stays up (the pool's, or a Dask worker):
    killed while its graph starts or runs, none of that graph's processes outlives it (the
    study itself may go on, on a fresh graph: only what is under its live process tree may
    run). The worker is the fork server's parent; a start is a child of the fork server."""
    rng = random.Random(f"worker-{engine}")
    phases = []
    for i in range(MOMENTS):
        after, delay = _moment(rng, SESSION_NODES)
        tag, out_dir = f"mc-{engine}-{os.getpid()}-{i}", tmp_path / f"mc{i}"
        proc, _ = _spawn([str(BIN / "heli-sil"), "montecarlo", "--through-graph", "--runs", "1",
                          "--controllers", "pid", "--duration", "0.5", "--jobs", "1",
                          "--engine", engine, "--no-progress", "--out", str(out_dir)], tag)
        what = f"moment {i} ({after} starts + {delay:.3f} s)"
        try:
            server, deadline = None, time.monotonic() + 180
            while server is None and proc.poll() is None:
                server = _fork_server(proc.pid)
                assert time.monotonic() < deadline, "no fork server"
                time.sleep(0.001)
            while server is not None and _children(server) < after and not gone(server):
                time.sleep(0.001)
            time.sleep(delay)
            worker = ppid(server) if server is not None else 0
            if worker > 1 and worker != proc.pid:
                phases.append(_phase(_children(server), SESSION_NODES))
                domains = _domains_of(server)
                os.kill(worker, signal.SIGKILL)
                _assert_gone(tag, proc.pid, what)
                for d in domains:
                    _assert_free_or_ours(d, tag, proc.pid, what)
            else:
                phases.append("worker gone")
            proc.wait(timeout=300)
        finally:
            _finish(proc)
        _assert_gone(tag, None, what)
    clean_stale_shm()
    print(f"Monte Carlo worker ({engine}): {len(phases)} kills by phase: {Counter(phases)}")


def _holder(domain: int, uid: int | None = None) -> subprocess.Popen:
    """A process that holds ``domain``'s lock, leased by a process that has exited."""
    leaser = ("import sys, subprocess; from heli_sil.tools.leases import DomainLease; "
              "l = DomainLease(int(sys.argv[1])); "
              "p = subprocess.Popen(['sleep', '300'], pass_fds=(l.fileno(),), "
              "stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True, "
              "user=None if sys.argv[2] == '-' else int(sys.argv[2])); "
              "print(p.pid, flush=True)")
    res = subprocess.run([sys.executable, "-c", leaser, str(domain),
                          "-" if uid is None else str(uid)], capture_output=True, text=True,
                         timeout=60, check=True)
    return int(res.stdout.strip())


def _domains(*args: str) -> str:
    res = heli_sil("domains", *args, timeout=60)
    assert res.returncode == 0, res.stdout + res.stderr
    return res.stdout


def test_a_stale_lease_of_ours_is_named_by_the_next_run_and_ended_by_domains(tmp_path):
    domain = free_domain()
    orphan = _holder(domain)
    try:
        with pytest.raises(DomainInUse, match=rf"held by pid {orphan} \(sleep 300\).*stale: "
                           r"`heli-sil domains --end-stale` ends it"):
            DomainLease(domain)
        listed = _domains()
        line = next(ln for ln in listed.splitlines() if ln.startswith(f"ROS domain {domain}:"))
        assert "which has exited" in line and f"pid {orphan}" in line and " ago" in line, line
        ended = _domains("--end-stale")
        assert f"ROS domain {domain}: ended its holders; the domain is free" in ended, ended
        DomainLease(domain).release()
    finally:
        try:
            os.kill(orphan, signal.SIGKILL)
        except ProcessLookupError:
            pass


def test_a_stale_lease_held_by_another_user_s_process_is_reported_and_left(tmp_path):
    if os.geteuid() != 0:
        pytest.skip("needs root, to start a process as another user")
    domain = free_domain()
    theirs = _holder(domain, uid=65534)  # nobody
    try:
        with pytest.raises(DomainInUse, match="stale, not this user's"):
            DomainLease(domain)
        ended = _domains("--end-stale")
        line = next(ln for ln in ended.splitlines() if ln.startswith(f"ROS domain {domain}:"))
        assert f"pid {theirs} (sleep 300, user 65534)" in line, line
        assert "not this user's" in line, line
        assert f"ROS domain {domain}: ended" not in ended, ended
        assert not gone(theirs)  # left running
    finally:
        os.kill(theirs, signal.SIGKILL)
