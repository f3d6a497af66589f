"""The DDS settings a graph's processes get from their environment (no rclpy import).

One place for them: the orchestrator, the graph that stays up and the controller on another
host all start their nodes with ``graph_env``.
"""

from __future__ import annotations

from pathlib import Path

# Fast DDS reads its XML profiles from this file (Fast DDS 2.x: rmw_fastrtps in Jazzy)
PROFILES_ENV = "FASTRTPS_DEFAULT_PROFILES_FILE"
PROFILE_FILE = Path(__file__).with_name("fastdds_profile.xml")  # why: see the file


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
