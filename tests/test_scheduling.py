"""A real-time loop that inspection cannot starve (issue 38, point 3).

Inspection participants reach the graph over UDP, never shared memory (heli_sil.ros.dds.
inspection_env: a writer that meets a shared-memory reader waits on it), heli-sil's inspection
tools work behind the graph (heli_sil.process.yield_to_the_graph), and a real-time run's nodes
go ahead of other work where the machine allows it. The 60 s run beside the tools and a busy
loop is in `make soak`.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import psutil
import pytest
from helpers import wait_for

from heli_sil import process
from heli_sil.process import (
    INSPECTION_NICE,
    INSPECTION_NICE_ENV,
    REALTIME_NICE,
    REALTIME_NICE_ENV,
    ask_realtime_priority,
    inspection_nice,
)
from heli_sil.ros.dds import (
    INSPECTION_PROFILE_FILE,
    PROFILES_ENV,
    RANGE_ENV,
    TRANSPORTS_ENV,
    graph_env,
    inspection_env,
)
from heli_sil.tools.leases import DomainLease

HELI_SIL = str(Path(sys.executable).with_name("heli-sil"))


def test_an_inspection_participant_on_this_machine_uses_udp_on_loopback_not_shared_memory():
    env = inspection_env({"ROS_DOMAIN_ID": "3"})
    assert env[PROFILES_ENV] == str(INSPECTION_PROFILE_FILE)
    assert env[RANGE_ENV] == "SYSTEM_DEFAULT"  # rmw's LOCALHOST would bring shared memory back
    profile = INSPECTION_PROFILE_FILE.read_text()
    assert "<useBuiltinTransports>false</useBuiltinTransports>" in profile
    assert "<type>UDPv4</type>" in profile and "127.0.0.1" in profile
    graph = inspection_env(graph_env({}, 3))  # the orchestrator's watch, in the graph's env
    assert graph[PROFILES_ENV] == str(INSPECTION_PROFILE_FILE)


def test_an_inspection_participant_keeps_the_users_own_dds_settings():
    theirs = inspection_env({PROFILES_ENV: "/etc/my_profile.xml"})
    assert theirs[PROFILES_ENV] == "/etc/my_profile.xml" and theirs[RANGE_ENV] == "LOCALHOST"
    assert TRANSPORTS_ENV not in theirs
    shm = inspection_env({TRANSPORTS_ENV: "SHM"})
    assert shm[TRANSPORTS_ENV] == "SHM" and PROFILES_ENV not in shm
    subnet = inspection_env({RANGE_ENV: "SUBNET"})  # a graph on other hosts too: plain UDP
    assert subnet == {RANGE_ENV: "SUBNET", TRANSPORTS_ENV: "UDPv4"}


def _shm_ports(pid: int) -> set[str]:
    """The Fast DDS shared-memory ports process ``pid`` has mapped."""
    with open(f"/proc/{pid}/maps", encoding="utf-8") as maps:
        return {line.split()[-1] for line in maps if "/dev/shm/fastrtps_port" in line}


def test_an_inspection_tool_maps_no_shared_memory_port_and_finds_the_graph():
    # a graph's participant stands in for the graph: it maps its shared-memory ports and
    # publishes, so the tool's first message says their discovery and matching are done
    lease = DomainLease()
    try:
        code = ("import rclpy, sys; from std_msgs.msg import String; "
                "rclpy.init(domain_id=int(sys.argv[1])); n = rclpy.create_node('a_graph_node'); "
                "p = n.create_publisher(String, '/chatter', 10); "
                "n.create_timer(0.1, lambda: p.publish(String(data='hello'))); "
                "print('up', flush=True); rclpy.spin(n)")
        graph = subprocess.Popen([sys.executable, "-c", code, str(lease.domain_id)],
                                 stdout=subprocess.PIPE, text=True,
                                 env=graph_env(dict(os.environ), lease.domain_id))
        tool = None
        try:
            assert graph.stdout is not None and graph.stdout.readline() == "up\n"
            assert _shm_ports(graph.pid)  # the graph's own participants use shared memory
            listed = subprocess.run([HELI_SIL, "node", "list", "--domain-id",
                                     str(lease.domain_id)], capture_output=True, text=True,
                                    timeout=60)
            assert listed.returncode == 0 and "/a_graph_node" in listed.stdout, listed
            tool = subprocess.Popen([HELI_SIL, "topic", "echo", "/chatter", "--domain-id",
                                     str(lease.domain_id), "--timeout", "60"],
                                    stdout=subprocess.PIPE, stderr=subprocess.DEVNULL,
                                    text=True, env={k: v for k, v in os.environ.items()
                                                    if k != INSPECTION_NICE_ENV})
            assert tool.stdout is not None and tool.stdout.readline() == "data: hello\n"
            workers = psutil.Process(tool.pid).children()  # it got a message: matched
            assert len(workers) == 1
            assert _shm_ports(workers[0].pid) == set()  # a writer would open them: what held
            # a real-time run up
        finally:
            for proc in (tool, graph):
                if proc is not None:
                    proc.kill()
                    proc.wait()
    finally:
        lease.release()


def test_an_inspection_tool_works_in_a_niced_session_of_its_own_and_ends_on_ctrl_c():
    lease = DomainLease()  # a domain with nobody on it: echo waits for its topic
    try:
        proc = subprocess.Popen([HELI_SIL, "topic", "echo", "/nothing_here", "--domain-id",
                                 str(lease.domain_id), "--timeout", "60"],
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                                env={k: v for k, v in os.environ.items()
                                     if k != INSPECTION_NICE_ENV})
        try:
            assert wait_for(lambda: bool(psutil.Process(proc.pid).children()), 30, 0.05)
            children = psutil.Process(proc.pid).children()
            assert len(children) == 1, "the tool did not fork its worker"
            worker = children[0]
            own = os.getpriority(os.PRIO_PROCESS, 0)  # `nice make test`: more, not less
            want = max(INSPECTION_NICE, own)
            # it takes its niceness just after the fork
            assert wait_for(lambda: worker.nice() == want, 10, 0.05), worker.nice()
            assert os.getsid(worker.pid) == worker.pid  # its own session (autogroup)
            assert psutil.Process(proc.pid).nice() == own
            time.sleep(1.0)  # into its wait for the topic
            proc.send_signal(signal.SIGINT)  # what the terminal's Ctrl-C sends: to the parent
            _, err = proc.communicate(timeout=20)
        finally:
            if proc.poll() is None:
                proc.kill()
        assert proc.returncode == 130, err
        assert "heli-sil: interrupted" in err, err
        assert not worker.is_running() or worker.status() == psutil.STATUS_ZOMBIE
    finally:
        lease.release()


@pytest.mark.parametrize(("text", "expected"), [("", INSPECTION_NICE), ("0", 0), ("5", 5),
                                                ("40", 19)])
def test_the_inspection_niceness_is_a_setting(monkeypatch, text, expected):
    monkeypatch.setenv(INSPECTION_NICE_ENV, text)
    assert inspection_nice() == expected


def test_a_bad_inspection_niceness_is_refused_naming_the_setting(monkeypatch):
    monkeypatch.setenv(INSPECTION_NICE_ENV, "high")
    with pytest.raises(SystemExit, match=f"{INSPECTION_NICE_ENV}='high': not an integer"):
        inspection_nice()


def test_a_real_time_run_asks_for_priority_only_where_the_machine_allows(monkeypatch):
    monkeypatch.setattr(process, "may_raise_priority", lambda nice=REALTIME_NICE: True)
    env: dict[str, str] = {}
    assert f"niceness {REALTIME_NICE}" in ask_realtime_priority(env)
    assert env == {REALTIME_NICE_ENV: str(REALTIME_NICE)}
    monkeypatch.setattr(process, "may_raise_priority", lambda nice=REALTIME_NICE: False)
    env = {}
    assert "needs root, CAP_SYS_NICE" in ask_realtime_priority(env)
    assert env == {}
    monkeypatch.setattr(process, "may_raise_priority", lambda nice=REALTIME_NICE: True)
    monkeypatch.setattr(os, "getpriority", lambda which, who: 5)  # `nice heli-sil run`
    assert "niced" in ask_realtime_priority(env) and env == {}


def test_a_node_takes_the_real_time_niceness_for_itself_and_its_session():
    if not process.may_raise_priority():
        pytest.skip("this machine gives no negative niceness (no root, CAP_SYS_NICE or "
                    "RLIMIT_NICE): the nodes stay at 0, as the run says")
    code = ("import os; from heli_sil.process import take_realtime_priority as t; os.setsid(); "
            "print(t(), os.getpriority(os.PRIO_PROCESS, 0), "
            "open('/proc/self/autogroup').read().split()[-1])")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         env=dict(os.environ, **{REALTIME_NICE_ENV: str(REALTIME_NICE)}),
                         check=True, timeout=60).stdout.split()
    assert out == [str(REALTIME_NICE)] * 3
