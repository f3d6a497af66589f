"""heli_sil.tools.forkserver: a forked node is what a started console script would be.

The children here are `heli-sil` itself (one of our console scripts, cheap to preload): a
`diagnostics` listener that waits, and an `analyze` that fails with a user error.
"""

import os
import signal
import subprocess
from pathlib import Path

import pytest
from helpers import BIN, heli_sil, wait_gone

from heli_sil.process import node_setup
from heli_sil.tools.accounting import child_rss_mb
from heli_sil.tools.forkserver import ForkServer, ForkServerError

HAS_AUTOGROUP = Path("/proc/self/autogroup").exists()


def niced_setup():
    """The server at niceness 7, as under `nice -n 7 heli-sil run`."""
    inner = node_setup(b"7")

    def setup():
        os.nice(7)
        inner()
    return setup


@pytest.fixture
def server():
    srv = ForkServer(["heli-sil"], dict(os.environ), niced_setup())
    yield srv
    srv.process.kill()  # its nodes left running get SIGKILL
    srv.process.wait(timeout=60)
    srv.close()


def test_a_forked_node_has_its_own_session_title_niceness_and_fds(server, tmp_path):
    lease = (tmp_path / "lease").open("w")
    argv = [str(BIN / "heli-sil"), "diagnostics", "--duration", "120", "--domain-id", "0"]
    child = server.spawn(argv, dict(os.environ), (lease.fileno(),))
    try:
        proc = Path(f"/proc/{child.pid}")
        assert proc.joinpath("cmdline").read_bytes().rstrip(b"\0") == " ".join(argv).encode()
        assert os.getsid(child.pid) == child.pid  # a session of its own, as start_new_session
        status = dict(ln.split(":\t", 1) for ln in proc.joinpath("status").read_text()
                      .splitlines() if ":\t" in ln)
        assert int(status["PPid"]) == server.process.pid
        assert proc.joinpath("comm").read_text().strip() == "heli-sil"  # pgrep, top
        ignored, caught = (int(status[k], 16) for k in ("SigIgn", "SigCgt"))
        bit = {s: 1 << (s - 1) for s in (signal.SIGINT, signal.SIGPIPE)}
        # as a started Python process: SIGPIPE ignored (a write to a closed pipe raises
        # rather than kills), SIGINT handled (the server's own ignores it)
        assert ignored & bit[signal.SIGPIPE] and not ignored & bit[signal.SIGINT]
        assert caught & bit[signal.SIGINT]
        assert os.getpriority(os.PRIO_PROCESS, child.pid) == 7
        if HAS_AUTOGROUP:
            assert proc.joinpath("autogroup").read_text().split()[-1] == "7"
        fds = {os.readlink(f) for f in proc.joinpath("fd").iterdir()}
        assert str(tmp_path / "lease") in fds  # the domain's lease, held as long as it runs
        assert os.readlink(proc / "fd" / "0") == os.devnull
        assert child.poll() is None
        # bench's RSS table names a forked node by its script (psutil splits its title)
        assert child_rss_mb().get("heli-sil", 0.0) > 5.0
        child.kill()
        assert child.wait(timeout=60) == -signal.SIGKILL
        child.kill()  # no longer there: nothing happens (its pid may be another's by now)
    finally:
        lease.close()
        if child.poll() is None:
            os.kill(child.pid, signal.SIGKILL)


def test_its_output_working_directory_and_exit_code_are_the_node_s(server, tmp_path):
    (tmp_path / "not_a_bag").mkdir()
    cwd = os.getcwd()
    os.chdir(tmp_path)  # the relative path is found in the orchestrator's working directory
    try:
        child = server.spawn([str(BIN / "heli-sil"), "analyze", "not_a_bag"],
                             dict(os.environ), ())
    finally:
        os.chdir(cwd)
    out = child.stdout.read()
    assert child.wait(timeout=60) == 2, out
    assert "not_a_bag: no .mcap file in the directory" in out and "Traceback" not in out
    with pytest.raises(subprocess.TimeoutExpired):  # a ForkedProcess waits as Popen does
        server.spawn([str(BIN / "heli-sil"), "diagnostics", "--duration", "120"],
                     dict(os.environ), ()).wait(timeout=0.1)


def test_a_script_it_has_not_loaded_is_refused(server):
    with pytest.raises(ForkServerError, match="not one of"):
        server.spawn([str(BIN / "heli_plant_node")], dict(os.environ), ())


def test_its_nodes_go_when_the_server_is_killed(server):
    child = server.spawn([str(BIN / "heli-sil"), "diagnostics", "--duration", "120"],
                         dict(os.environ), ())
    server.process.kill()  # as when its orchestrator dies: SIGKILL reaches the nodes
    wait_gone(child.pid)
    assert child.wait(timeout=60) == -signal.SIGKILL


def test_it_ends_once_closed_and_its_last_node_has_ended(server):
    import threading
    child = server.spawn([str(BIN / "heli-sil"), "diagnostics", "--duration", "120"],
                         dict(os.environ), ())
    closing = threading.Thread(target=server.close, kwargs={"timeout_s": 120.0})
    closing.start()  # close() waits for the server, which waits for its node
    closing.join(1.0)  # what it must not do: end (and so SIGTERM its node) meanwhile
    assert closing.is_alive() and server.process.poll() is None and child.poll() is None
    child.send_signal(signal.SIGINT)
    assert child.wait(timeout=60) in (0, 130, -signal.SIGINT)
    closing.join(60)
    assert not closing.is_alive() and server.process.returncode == 0


def test_a_graph_run_is_the_same_with_it_and_without_it(tmp_path):
    """HELI_SIL_FORK_SERVER=0 starts every node on its own (fork and exec), as a user's own
    controller always is: the lockstep bags of the same seed are the same."""
    from heli_sil.evaluation.analysis import read_trajectory

    outs = {}
    for forks in ("1", "0"):
        env = dict(os.environ, HELI_SIL_FORK_SERVER=forks)
        res = heli_sil("run", "--controller", "pid",
                       "--duration", "0.3", "--seed", "5", "--bag",
                       str(tmp_path / forks), timeout=300, env=env)
        assert res.returncode == 0, res.stdout + res.stderr
        assert "mae_theta_deg=" in res.stdout.strip().splitlines()[-1]
        outs[forks] = res.stdout
    assert "forks the nodes" in outs["1"] and "forks the nodes" not in outs["0"]
    on, off = read_trajectory(tmp_path / "1"), read_trajectory(tmp_path / "0")
    assert len(on.stamp_ns) == 30
    assert (on.angles_rad == off.angles_rad).all() and (on.volts == off.volts).all()
