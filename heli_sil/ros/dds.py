"""The DDS settings a graph's processes get from their environment (no rclpy import).

One place for them: the orchestrator, the graph that stays up and the controller on another
host all start their nodes with ``graph_env``.
"""

from __future__ import annotations

import os
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

# Fast DDS reads its XML profiles from this file (Fast DDS 2.x: rmw_fastrtps in Jazzy)
PROFILES_ENV = "FASTRTPS_DEFAULT_PROFILES_FILE"
PROFILE_FILE = Path(__file__).with_name("fastdds_profile.xml")  # why: see the file
# an inspection tool's: UDP on loopback, no shared memory (why: see the file)
INSPECTION_PROFILE_FILE = Path(__file__).with_name("fastdds_inspection.xml")
RANGE_ENV = "ROS_AUTOMATIC_DISCOVERY_RANGE"
TRANSPORTS_ENV = "FASTDDS_BUILTIN_TRANSPORTS"


def graph_env(env: dict[str, str], domain_id: int, remote: bool = False) -> dict[str, str]:
    """``env`` for a graph's nodes on ``domain_id``: domain, discovery, the Fast DDS profile.

    One host: discovery on LOCALHOST only, no static peers (a graph stays on its machine). A
    controller on another host (``remote``: --remote-controller, --netns, ``heli-sil
    controller``): the user's settings, SUBNET by default, so that ROS_STATIC_PEERS and
    FASTDDS_BUILTIN_TRANSPORTS reach the nodes (README, "The controller on a second
    machine"). A profile file the user set is kept (theirs then decides the timing).
    """
    env = dict(env, ROS_DOMAIN_ID=str(domain_id), PYTHONUNBUFFERED="1")
    env.setdefault(PROFILES_ENV, str(PROFILE_FILE))
    if remote:
        env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "SUBNET")
        return env
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    env.pop("ROS_STATIC_PEERS", None)
    return env


def inspection_env(env: dict[str, str]) -> dict[str, str]:
    """``env`` for a participant that looks at a graph without ever holding its writers up.

    No shared memory (fastdds_inspection.xml says why): on this machine only (the range unset
    or LOCALHOST), UDP on loopback with the localhost peers, under SYSTEM_DEFAULT (rmw's
    LOCALHOST would bring shared memory back); with another range the user chose (SUBNET, to
    look at a graph on other hosts), UDP. A profile or transports the user set decide alone.
    Fast DDS reads a profile file once per process: for the process's first participant (an
    inspection tool's only one), not for a watch beside other participants.
    """
    env = dict(env)
    if env.get(PROFILES_ENV, str(PROFILE_FILE)) != str(PROFILE_FILE) or TRANSPORTS_ENV in env:
        env.setdefault(RANGE_ENV, "LOCALHOST")
    elif env.get(RANGE_ENV, "LOCALHOST") == "LOCALHOST":
        env.update({PROFILES_ENV: str(INSPECTION_PROFILE_FILE), RANGE_ENV: "SYSTEM_DEFAULT"})
        env.pop("ROS_LOCALHOST_ONLY", None)  # rcl's older switch: LOCALHOST again (the
        # profile is loopback-only already)
    else:
        env[TRANSPORTS_ENV] = "UDPv4"
    return env


# the environment Fast DDS and rcl read when a participant is made (a watch's, a tool's)
_DDS_ENV_PREFIXES = ("ROS_", "RMW_", "FASTRTPS_", "FASTDDS_")
# rcl reads os.environ when a participant is made, so the swap is process-wide: two watches
# made from two threads at once must not see each other's settings
_ENVIRONMENT_LOCK = threading.Lock()


@contextmanager
def participant_environment(env: dict[str, str]) -> Iterator[None]:
    """os.environ's DDS settings as ``env`` has them, while a participant is made."""
    with _ENVIRONMENT_LOCK:
        keys = {k for k in (*os.environ, *env) if k.startswith(_DDS_ENV_PREFIXES)}
        saved = {k: os.environ.get(k) for k in keys}
        for k in keys:
            if k in env:
                os.environ[k] = env[k]
            else:
                os.environ.pop(k, None)
        try:
            yield
        finally:
            for k, v in saved.items():
                if v is None:
                    os.environ.pop(k, None)
                else:
                    os.environ[k] = v


# Fast DDS's shared-memory ports are boost::interprocess segments in /dev/shm. Their first 4
# bytes are the segment's state, 2 once it is initialised; a process opening one waits, with no
# bound, until the file has a size and that state (boost's managed_open_or_create_impl). A
# creator SIGKILLed between creating the file and initialising it (a node killed with its
# supervisor while it starts: heli_sil.process.bind_to_parent) leaves one that hangs every
# later participant given that port, on any domain; `fastdds shm clean` leaves it (seen: a
# zero-sized fastrtps_port7006 held `heli-sil topic echo` in rcl_node_init for minutes).
SHM_DIR = Path("/dev/shm")
SHM_INITIALISED = 2
SHM_GRACE_S = 10.0  # a creator takes microseconds; older and unheld, it is not coming back


def broken_shm_ports(shm_dir: Path = SHM_DIR, now_s: float | None = None) -> list[Path]:
    """The Fast DDS port files that were never initialised and are older than the grace.

    Who holds one open does not matter: every process that tried it since waits on it, and
    its creator, had it lived, would have initialised it within microseconds. ``now_s``: the
    wall time to age them against (default: now).
    """
    now_s = time.time() if now_s is None else now_s
    broken = []
    for path in sorted(shm_dir.glob("fastrtps_port*")):
        if path.name.endswith("_el"):
            continue
        try:
            if now_s - path.stat().st_mtime < SHM_GRACE_S:
                continue
            with path.open("rb") as fh:
                head = fh.read(4)
        except OSError:  # gone meanwhile, or not ours to read
            continue
        if len(head) < 4 or int.from_bytes(head, "little") != SHM_INITIALISED:
            broken.append(path)
    return broken


def remove_broken_shm_ports(shm_dir: Path = SHM_DIR) -> list[str]:
    """Remove the broken port files (broken_shm_ports); their names, for a log line.

    New participants then create the port afresh; the ones already waiting on the old file
    stay stuck (they hold it), which is why the graph's start and the CLI's inspection node
    remove them before they create theirs.
    """
    removed = []
    for path in broken_shm_ports(shm_dir):
        try:
            path.unlink()
            removed.append(path.name)
        except OSError:
            continue
    return removed
