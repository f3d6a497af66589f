"""A controller's answering rules, as a pure object: which state to answer, and when.

No rclpy and no clock, as the plant's ``CommandArbiter`` (heli_sil.contract.commands): the
controller node (heli_sil.ros.controller_node) hands over the states, references and commands
it receives, its lifecycle transitions and the wall time, carries out what ``AnswerRules``
decides (``Observe``, ``Answer``, ``ScheduledSwitch``) and reports what it sent. The rules:

- One state waits at a time, the newest (``pending``). A state that a newer one replaces
  before it was answered (its reference had not come, or the controller is inactive) is
  observed: the law filters every state once, so its rate estimate sees every sample. While
  active, such a state counts ``superseded``.
- An active controller answers the pending state as soon as it holds the reference point for
  that stamp: the state may come first, or the reference. A point is used once, so a state
  delivered twice is answered once.
- An activation takes over bumplessly: its first answer continues the command in force (the
  newest seen on /voltages, or its own). A pending state that was already answered (by the
  outgoing controller, seen on /voltages) is observed, not answered a second time.
- The scheduled swap (``swap.deactivate_at_s``, ``swap.activate_at_s``): each controller
  switches itself at the first state at or after its time, so a lockstep swap is the same
  each time and the plant knows nothing of controllers. The outgoing one deactivates before
  answering that state; the incoming one activates once it has seen the command that
  answered the state before it and no other writer holds /voltages (``Claims``), or once it
  has waited ``activation_timeout_s`` of wall time for that.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass

import numpy as np

from heli_core.signals import Array, Reference
from heli_sil.contract import cdr
from heli_sil.contract.graph import REFERENCE_JOINTS
from heli_sil.contract.ownership import Claims

STAMP_SLACK_S = 1e-9  # a swap time equal to a sample's time falls on that sample


@dataclass(frozen=True)
class Horizon:
    """A /reference message's points: point j is for the sample at ``stamp_ns + offsets_ns[j]``.

    ``positions``, ``velocities``, ``accelerations``: (n, 2) in REFERENCE_JOINTS order
    ([theta_r, psi_r]; rad, rad/s, rad/s^2).
    """

    stamp_ns: int
    offsets_ns: tuple[int, ...]
    positions: Array
    velocities: Array
    accelerations: Array


def read_horizon(data: bytes) -> tuple[Horizon | None, str]:
    """(the horizon in a /reference message's CDR, or None; why it is ignored)."""
    try:
        msg = cdr.decode_joint_trajectory(data)
    except cdr.CdrError as err:
        return None, f"ignoring a malformed reference: {err}"
    names = list(msg.joint_names)
    if any(j not in names for j in REFERENCE_JOINTS) or not msg.points:
        return None, f"ignoring reference with joints {names}"
    columns = [names.index(j) for j in REFERENCE_JOINTS]
    try:  # arrays, not objects per point
        pos, vel, acc = (np.array([getattr(p, f) for p in msg.points], dtype=float)[:, columns]
                         for f in ("positions", "velocities", "accelerations"))
    except (IndexError, ValueError):
        return None, "ignoring a reference whose points lack values"
    return Horizon(msg.stamp_ns, tuple(p.time_from_start_ns for p in msg.points),
                   pos, vel, acc), ""


@dataclass(frozen=True)
class Observe:
    """Let the law follow this state without answering it."""

    angles: Array  # [theta, phi, psi] in rad


@dataclass(frozen=True)
class Answer:
    """Answer the state at ``stamp_ns``; then report it with ``AnswerRules.answered``.

    ``take_over_from``: the first answer after an activation prepares the law from the live
    state to continue this command (``Controller.take_over``); None: no take-over (not the
    first answer, or no command seen to continue).
    """

    stamp_ns: int
    angles: Array
    reference: Reference
    take_over_from: Array | None


class Switch(enum.Enum):
    """A lifecycle transition the scheduled swap asks for."""

    ACTIVATE = "activate"
    DEACTIVATE = "deactivate"


@dataclass(frozen=True)
class ScheduledSwitch:
    """Trigger ``switch`` now: the state at ``t_s`` is the swap's sample."""

    switch: Switch
    t_s: float


@dataclass(frozen=True)
class SwapTimes:
    """A controller's scheduled swap, in simulated time; negative: never."""

    activate_at_s: float = -1.0
    deactivate_at_s: float = -1.0


class AnswerRules:
    """What one controller answers, over a run (``new_run`` starts the next one).

    ``claims``: who holds /voltages, fed here with the states and the commands seen (the node
    feeds it the peers' lifecycle events through ``lifecycle``). ``period_ns``: the sample
    time. ``activation_timeout_s``: the longest a scheduled activation waits (wall time).
    The lifecycle state (``active``) outlasts a run; it changes only through ``activated``
    and ``deactivated``, which the node calls from its transitions, whoever asked for them.
    """

    def __init__(self, claims: Claims, period_ns: int, activation_timeout_s: float,
                 swap: SwapTimes = SwapTimes()) -> None:
        self.claims = claims
        self.activation_timeout_s = activation_timeout_s
        self.active = False
        self.new_run(period_ns, swap)

    def new_run(self, period_ns: int, swap: SwapTimes) -> None:
        """A run's start: no state, no reference, nothing answered; the lifecycle stays."""
        self.period_ns = period_ns
        self._swap_at = {Switch.ACTIVATE: swap.activate_at_s,
                         Switch.DEACTIVATE: swap.deactivate_at_s}
        self.pending: tuple[int, Array] | None = None  # (stamp, angles) not yet answered
        self._references: dict[int, tuple[Horizon, int]] = {}  # stamp: (horizon, point)
        self.newest_stamp_ns = 0  # of the newest state
        self.last_answered_ns = -1  # the newest stamp any writer was seen to answer
        self.last_command: Array | None = None  # the command that answered it
        self._taking_over = False  # the next answer is the first after an activation
        self._wait_since_s: float | None = None  # a due activation waits, since then
        self.answers = 0  # states this controller answered
        self.superseded = 0  # states replaced while active before they could be answered
        self.claims.new_run()

    @property
    def awaiting_activation(self) -> bool:
        """A scheduled activation is due and waits for a command or a release."""
        return self._wait_since_s is not None

    def state(self, stamp_ns: int, angles: Array) -> Observe | None:
        """A state the intake admitted: it is pending now; the one it replaces is observed.

        Then ask ``switches`` (the state may be the swap's) and ``answer``.
        """
        replaced = self.pending
        if replaced is not None and self.active:
            self.superseded += 1
        self.pending = (stamp_ns, angles)
        self.newest_stamp_ns = stamp_ns
        self.claims.state(stamp_ns)
        return None if replaced is None else Observe(replaced[1])

    def reference(self, horizon: Horizon) -> Answer | None:
        """A horizon's points are kept (a later one for the same stamp overwrites)."""
        for j, offset in enumerate(horizon.offsets_ns):
            self._references[horizon.stamp_ns + offset] = (horizon, j)
        return self.answer()

    def answer(self) -> Answer | None:
        """The pending state's answer, if active and its reference point is here."""
        if not self.active or self.pending is None:
            return None
        stamp, angles = self.pending
        found = self._references.pop(stamp, None)
        if found is None:
            return None  # it waits for its reference (or, answered already, for the next)
        horizon, j = found
        self.pending = None
        take_over_from = self.last_command if self._taking_over else None
        self._taking_over = False
        return Answer(stamp, angles, Reference(horizon.positions[j], horizon.velocities[j],
                                               horizon.accelerations[j]), take_over_from)

    def answered(self, stamp_ns: int, volts: Array) -> None:
        """The node sent ``volts`` answering the state at ``stamp_ns`` (an ``Answer``'s)."""
        self.last_answered_ns, self.last_command = stamp_ns, np.array(volts)
        self.answers += 1

    def command_seen(self, writer: str, stamp_ns: int, volts: Array,
                     now_s: float) -> list[ScheduledSwitch]:
        """A valid command on /voltages from another writer; an activation it lets through."""
        self.claims.command(writer, stamp_ns)
        if stamp_ns <= self.last_answered_ns:
            return []
        self.last_answered_ns, self.last_command = stamp_ns, np.array(volts)
        return self.switches(now_s) if self.awaiting_activation else []

    def lifecycle(self, peer: str, label: str, now_s: float) -> list[ScheduledSwitch]:
        """A peer controller's lifecycle state; an activation its release lets through."""
        self.claims.lifecycle(peer, label)
        return self.switches(now_s) if self.awaiting_activation else []

    def switches(self, now_s: float) -> list[ScheduledSwitch]:
        """The scheduled switches due at the newest state, in the order to trigger them.

        Each is given once. A deactivation is due when active; an activation when inactive
        (after the deactivation, if both fall on one state), once the command answering the
        state before this one was seen and nobody holds /voltages, or once it has waited
        ``activation_timeout_s`` from ``now_s`` of its first try.
        """
        t_s = self.newest_stamp_ns * 1e-9
        due: list[ScheduledSwitch] = []
        active = self.active
        if active and self._due(Switch.DEACTIVATE, t_s):
            self._swap_at[Switch.DEACTIVATE] = -1.0
            due.append(ScheduledSwitch(Switch.DEACTIVATE, t_s))
            active = False  # a deactivation cannot fail
        if active or not self._due(Switch.ACTIVATE, t_s):
            return due
        if self._wait_since_s is None:
            self._wait_since_s = now_s
        patient = now_s - self._wait_since_s < self.activation_timeout_s
        if patient and self.last_answered_ns < self.newest_stamp_ns - self.period_ns:
            return due  # the outgoing controller's last command is still on its way
        if patient and self.claims.holder() is not None:
            return due  # the outgoing controller's release (its lifecycle event) is on its way
        self._swap_at[Switch.ACTIVATE] = -1.0
        self._wait_since_s = None
        return [*due, ScheduledSwitch(Switch.ACTIVATE, t_s)]

    def _due(self, switch: Switch, t_s: float) -> bool:
        return 0.0 <= self._swap_at[switch] <= t_s + STAMP_SLACK_S

    def activated(self) -> Observe | Answer | None:
        """The node became active: take over; the pending state, unless already answered."""
        self.active = True
        self._taking_over = True
        if self.pending is not None and self.pending[0] <= self.last_answered_ns:
            _, angles = self.pending
            self.pending = None
            return Observe(angles)  # another controller answered it
        return self.answer()

    def deactivated(self) -> None:
        """The node became inactive: it answers nothing more, and keeps following."""
        self.active = False
