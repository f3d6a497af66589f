"""Swapping controllers through the standard lifecycle services (as ``ros2 lifecycle set``).

The active controller is deactivated, then the target activated (ros2_control's model: one
controller claims the command interface at a time); if the target refuses, the controller
that was stopped is activated again. In lockstep no sample goes without a
command: the plant waits, and the incoming controller answers the pending state on
activation (heli_sil.ros.controller_node).
"""

from __future__ import annotations

import time
from typing import Any

from lifecycle_msgs.msg import Transition
from lifecycle_msgs.srv import ChangeState, GetState

from heli_core.errors import HeliSilError
from heli_sil.contract.graph import CONTROLLERS


def controller_nodes() -> list[str]:
    """The controller nodes the graph contract declares."""
    return [d.name for d in CONTROLLERS.values()]
SERVICE_TIMEOUT_S = 10.0
PRESENCE_TIMEOUT_S = 5.0  # how long a controller's get_state may take to appear


class SwapError(HeliSilError, RuntimeError):
    """A swap could not be done; the message says why."""


def _ready_client(inspector: Any, srv_type: Any, name: str,
                  timeout_s: float = SERVICE_TIMEOUT_S) -> Any:
    """A client of ``name`` whose service is discovered (SwapError if it does not appear).

    ``inspector`` has ``node`` and ``wait(future, timeout_s)`` (spinning its executor).
    """
    client = inspector.node.create_client(srv_type, name)
    deadline = time.monotonic() + timeout_s
    while not client.service_is_ready():
        if time.monotonic() > deadline:
            inspector.node.destroy_client(client)
            raise SwapError(f"service {name} not available (is the node running on this "
                            "domain?)")
        inspector.wait(None, 0.02)
    return client


def _request(inspector: Any, client: Any, request: Any) -> Any:
    result = inspector.wait(client.call_async(request), SERVICE_TIMEOUT_S)
    if result is None:
        raise SwapError(f"no answer from {client.service_name}")
    return result


def _call(inspector: Any, srv_type: Any, name: str, request: Any,
          timeout_s: float = SERVICE_TIMEOUT_S) -> Any:
    """One service call through a client made for it."""
    client = _ready_client(inspector, srv_type, name, timeout_s)
    try:
        return _request(inspector, client, request)
    finally:
        inspector.node.destroy_client(client)


def lifecycle_state(inspector: Any, node: str) -> str:
    """The lifecycle state label of ``node`` (e.g. 'active')."""
    return str(_call(inspector, GetState, f"/{node}/get_state", GetState.Request())
               .current_state.label)


def change_state(inspector: Any, node: str, transition_id: int, client: Any = None) -> None:
    """Trigger one lifecycle transition or raise SwapError."""
    request = ChangeState.Request()
    request.transition.id = transition_id
    name = f"/{node}/change_state"
    result = (_call(inspector, ChangeState, name, request) if client is None
              else _request(inspector, client, request))
    if not result.success:
        raise SwapError(f"{node} refused the transition {transition_id}")


def swap(inspector: Any, to: str, current: str | None = None,
         present: list[str] | None = None) -> str:
    """Deactivate the active controller and activate ``to``; returns what was done.

    ``present``: the controllers discovery found (heli_sil.ros.discovery); only those are
    asked for their state. None: every declared one is, each waited for a while.
    """
    if to not in controller_nodes():
        raise SwapError(f"unknown controller {to!r}; choose from {', '.join(controller_nodes())}")
    if current is None:
        active = [c for c in (controller_nodes() if present is None else present)
                  if c != to and _state_or_none(inspector, c) == "active"]
        current = active[0] if active else None
    target_state = lifecycle_state(inspector, to)
    if target_state == "active":
        return f"{to} is already active"
    if target_state == "unconfigured":
        change_state(inspector, to, Transition.TRANSITION_CONFIGURE)
    # Discover both services first: between the deactivation and the activation no
    # controller acts, and in real time that gap must be two round trips, not a discovery.
    clients = {node: _ready_client(inspector, ChangeState, f"/{node}/change_state")
               for node in (current, to) if node is not None}
    try:
        if current is not None:
            change_state(inspector, current, Transition.TRANSITION_DEACTIVATE, clients[current])
        try:
            change_state(inspector, to, Transition.TRANSITION_ACTIVATE, clients[to])
        except SwapError as err:
            if current is None:
                raise
            # never leave the plant without a controller: the one we stopped takes over again
            change_state(inspector, current, Transition.TRANSITION_ACTIVATE, clients[current])
            raise SwapError(f"{err}; {current} is active again") from err
    finally:
        for client in clients.values():
            inspector.node.destroy_client(client)
    return f"{current or 'no controller'} -> {to}"


def _state_or_none(inspector: Any, node: str) -> str | None:
    """The node's state from its get_state service, or None if that never appears.

    Asked directly rather than read from the node list: discovery may not list a running
    controller yet, and activating the target next to an active one would be wrong.
    """
    try:
        return str(_call(inspector, GetState, f"/{node}/get_state", GetState.Request(),
                         timeout_s=PRESENCE_TIMEOUT_S).current_state.label)
    except SwapError:
        return None
