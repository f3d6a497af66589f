"""heli_sil.process: console scripts end without the interpreter's last collection."""

import subprocess
import sys
from importlib.metadata import entry_points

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

    from heli_sil.tools.orchestrator import _node_setup
    if not Path("/proc/self/autogroup").exists():
        pytest.skip("no autogroups on this kernel: the niceness applies as it is")
    child = subprocess.Popen(["sleep", "30"], start_new_session=True,
                             preexec_fn=_node_setup(b"7"))
    try:
        assert Path(f"/proc/{child.pid}/autogroup").read_text().split()[-1] == "7"
        assert os.getpgid(child.pid) == child.pid  # its own session and group
    finally:
        child.kill()
        child.wait()
