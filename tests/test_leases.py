"""ROS domain leases: a domain stays held until the last process of its graph is gone,
and a lease passed down to a child run is taken over, not given up."""

import os
import subprocess
import sys
import time

import pytest
from graph_run import GraphRun, clean_stale_shm, free_domain, wait_until_answering
from helpers import gone, node_pids


def test_a_killed_orchestrator_s_nodes_hold_its_domain_until_the_last_is_gone(tmp_path):
    """SIGKILL of `heli-sil run`: its nodes get SIGKILL and go (heli_sil.process), but the
    domain stays leased until the last of them has gone, so no graph that takes it meets them
    (a dying controller answered another graph's plant). The lease is tried from the moment of
    the kill on: whenever it is free, none of the graph's processes may still run."""
    from heli_sil.tools.leases import DomainInUse, DomainLease
    domain = free_domain()
    with GraphRun("--controller", "pid", "--duration", "600", "--domain-id", str(domain),
                  "--bag", str(tmp_path / "b"), "--param", "lockstep_speed_limit=1") as run:
        pids = list(node_pids(run.proc.pid).values())
        wait_until_answering(str(domain), "pid_controller", 20)
        run.proc.kill()
        # Wait for the lease itself: a process's main thread shows "zombie" while its other
        # threads are still exiting with the lease's file open (a CI run saw that), so "every
        # pid gone" comes a little before the lease is free.
        deadline = time.monotonic() + 60
        while True:
            try:
                lease = DomainLease(domain)
                break
            except DomainInUse:
                assert time.monotonic() < deadline, "the domain stayed leased"
                time.sleep(0.002)
        alive = [p for p in pids if not gone(p)]
        lease.release()
        run.proc.wait(timeout=30)
        assert not alive, f"the domain was free while {alive} still ran"
    clean_stale_shm()


def test_a_lease_passed_down_is_taken_over_and_held_until_its_last_holder_ends():
    """run --netns: the plant host's run, a process of its own, takes over the lease its
    parent holds (it released it first, and another run took the domain in between, once on
    CI). Nobody else gets the domain until both have let go; a descriptor that is not the
    domain's lock file is not taken for one."""
    from heli_sil.tools.leases import DomainInUse, DomainLease
    lease = DomainLease(free_domain())
    child = ("import sys; from heli_sil.tools.leases import DomainLease; "
             "l = DomainLease(int(sys.argv[1])); print(l.domain_id, flush=True); "
             "sys.stdin.read()")
    proc = subprocess.Popen([sys.executable, "-c", child, str(lease.domain_id)],
                            env={**os.environ, **lease.passed_down()},
                            pass_fds=(lease.fileno(),), stdin=subprocess.PIPE,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        assert proc.stdout.readline().strip() == str(lease.domain_id), proc.stderr.read()
        lease.release()
        with pytest.raises(DomainInUse):
            DomainLease(lease.domain_id)  # the child still holds it
    finally:
        proc.communicate("", timeout=30)
    DomainLease(lease.domain_id).release()  # free once the last holder has ended
    other = DomainLease(free_domain())
    with open(os.devnull) as not_a_lock:  # an open descriptor, but not the lock file
        refused = subprocess.run(
            [sys.executable, "-c", child, str(other.domain_id)], input="", text=True,
            capture_output=True, pass_fds=(not_a_lock.fileno(),),
            env={**os.environ, "HELI_SIL_DOMAIN_LEASE_FD":
                 f"{other.domain_id}:{not_a_lock.fileno()}"}, timeout=30)
    other.release()
    assert refused.returncode != 0 and "is in use by another heli-sil run" in refused.stderr
