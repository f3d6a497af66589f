"""heli_sil.process: console scripts end without the interpreter's last collection."""

import os
import signal
import subprocess
import sys
from importlib.metadata import entry_points

from helpers import gone_within

SCRIPT = """
import gc, sys
from heli_sil.process import console_script
def main():
    print("out", flush=False)
    return int(sys.argv[1])
def usage():
    raise SystemExit(2)
gc.collect()
entry = console_script(usage if sys.argv[1] == "usage" else main)
import atexit
atexit.register(lambda: print("frozen", gc.get_freeze_count() > 0))
entry()
"""


def test_the_exit_code_and_the_output_stay_and_the_heap_is_frozen():
    done = subprocess.run([sys.executable, "-c", SCRIPT, "3"], capture_output=True, text=True)
    assert done.returncode == 3 and done.stdout == "out\nfrozen True\n", done
    usage = subprocess.run([sys.executable, "-c", SCRIPT, "usage"], capture_output=True,
                           text=True)
    assert usage.returncode == 2 and usage.stdout == "frozen True\n", usage


def test_every_console_script_of_the_project_ends_through_it():
    ours = {"heli-sil", "heli_plant_node", "reference_node", "pid_controller_node",
            "nnpd_controller_node", "heli_recorder", "heli_foxglove_bridge"}
    scripts = {ep.name: ep.value for ep in entry_points(group="console_scripts")
               if ep.name in ours}
    assert set(scripts) == ours
    assert all(v.endswith(":console") for v in scripts.values()), scripts


def test_a_node_s_session_keeps_its_orchestrator_s_niceness():
    """Each node runs in a session of its own, which the kernel's autogroups schedule at
    niceness 0 unless told: `nice heli-sil run` then did not make the graph yield."""
    import os
    from pathlib import Path

    import pytest

    from heli_sil.process import node_setup
    if not Path("/proc/self/autogroup").exists():
        pytest.skip("no autogroups on this kernel: the niceness applies as it is")
    child = subprocess.Popen(["sleep", "30"], start_new_session=True,
                             preexec_fn=node_setup(b"7"))
    try:
        assert Path(f"/proc/{child.pid}/autogroup").read_text().split()[-1] == "7"
        assert os.getpgid(child.pid) == child.pid  # its own session and group
    finally:
        child.kill()
        child.wait()


_WINDOW = """
import os, signal, sys, time
from heli_sil.process import bind_to_parent
parent = os.getpid()
r, w = os.pipe()
pid = os.fork()
if pid == 0:  # the child: it is bound only once its parent has died (the window after fork)
    os.close(w)
    signal.signal(signal.SIGTERM, signal.SIG_IGN)  # as a node inside rclpy's shutdown
    if sys.argv[1] == "late":
        os.read(r, 1)  # EOF: the parent has exited
        while os.getppid() == parent:
            time.sleep(0.001)
    bind_to_parent(parent)
    os.write(1, b"bound\\n")
    time.sleep(60)
    open(sys.argv[2], "w").write("outlived its parent")
    os._exit(0)
os.write(1, f"{pid}\\n".encode())  # one write: the child writes to the same pipe
if sys.argv[1] == "bound":
    time.sleep(60)  # until the test kills it
os._exit(0)
"""


def _gone_within(pid: int, within_s: float = 10.0) -> bool:
    """It ends within ``within_s``; if not, it is killed (no orphan outlives the test)."""
    if gone_within(pid, within_s):
        return True
    os.kill(pid, signal.SIGKILL)
    return False


def test_a_child_whose_parent_died_before_it_was_bound_ends_at_once(tmp_path):
    """The window between fork and prctl: a parent gone by then leaves no orphan."""
    import sys
    proc = subprocess.run([sys.executable, "-c", _WINDOW, "late", str(tmp_path / "x")],
                          capture_output=True, text=True, timeout=60)
    child = int(proc.stdout.split()[0])
    assert _gone_within(child), "the orphaned child went on"
    assert "bound" not in proc.stdout and not (tmp_path / "x").exists()


def test_a_bound_child_dies_with_its_parent_even_ignoring_sigterm(tmp_path):
    import sys
    parent = subprocess.Popen([sys.executable, "-c", _WINDOW, "bound", str(tmp_path / "x")],
                              stdout=subprocess.PIPE, text=True)
    lines = {parent.stdout.readline().strip() for _ in range(2)}  # either may come first
    assert "bound" in lines, lines
    child = int(next(x for x in lines if x.isdigit()))
    parent.kill()
    parent.wait(timeout=30)
    assert _gone_within(child), "the child outlived its killed parent"
