"""ControllerNode: one shell for both laws (pid_controller_node, nnpd_controller_node).

A lifecycle node (rclpy.lifecycle), so exactly one controller acts at a time and swapping is
done through the standard lifecycle services (``ros2 lifecycle set`` does the same). While
active it answers every /joint_states sample with one /voltages command carrying the state's
stamp and its own name in ``header.frame_id``; while inactive it follows the measurements and
watches /voltages, so that an activation takes over bumplessly. Wiring only: what it answers,
and when a scheduled swap switches, is heli_sil.contract.controller_loop (the rules:
AnswerRules); the parameters and the design are controller_parameters, the endpoints and an
activation's checks controller_endpoints.
"""

from __future__ import annotations

import time

import numpy as np
from rclpy.lifecycle import LifecycleNode, LifecycleState, TransitionCallbackReturn
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory

from heli_sil.contract import graph as g
from heli_sil.contract.answering import ScheduledSwitch, Switch
from heli_sil.contract.controller_loop import ControllerLoop
from heli_sil.contract.run_protocol import RunOrder
from heli_sil.ros import common as ros
from heli_sil.ros import controller_endpoints as endpoints
from heli_sil.ros.controller_parameters import ControllerParameters
from heli_sil.ros.run_link import RunLink, Tally


class ControllerNode(LifecycleNode):
    """A controller of ``kind`` wired to the graph."""

    def __init__(self, kind: str) -> None:
        super().__init__(f"{kind}_controller")
        self.kind = kind
        self.settings = s = ControllerParameters(
            self, kind, on_redesign=lambda law, scenario: self.loop.redesign(law, scenario))
        self.cpu = ros.SampleCpu()
        self.loop = ControllerLoop(self.get_name(), s.loaded.scenario, s.swap,
                                   s.activation_timeout_s, s.make_controller, time.monotonic)
        self.rules = self.loop.rules
        self.tally = Tally(subscribed=(g.JOINT_STATES, g.REFERENCE, g.VOLTAGES))
        self.status = endpoints.StatusOutput(self, self.tally, s.session, self._report)
        self.handover = endpoints.Handover(self, self.rules.claims, self._on_transition,
                                           s.activation_timeout_s)
        self._plant = endpoints.PlantPresence(self) if s.exit_when_plant_leaves else None
        self.get_logger().info(f"{kind} controller ready; LQR gain rows "
                               f"{np.round(s.design.lqr.k, 4).tolist()}")
        self._starting = True  # autostart: the MatchedPublisher holds, nothing waits
        if s.autostart != "unconfigured":
            self.trigger_configure()
        if s.autostart == "active":
            self.trigger_activate()
        self._starting = False
        if s.session:  # runs on a conductor's orders (heli_sil.contract.run_protocol)
            RunLink(self, self.tally, self._reset_run, go=self.status.go, end=self.status.end)

    def _reset_run(self, order: RunOrder) -> None:
        """A session's reset: now what a freshly started node with the run's parameters is."""
        autostart, swap = self.settings.for_run(order)
        self.loop.new_run(self.settings.loaded.scenario, swap)
        if autostart == "inactive" and self.rules.active:
            self.trigger_deactivate()
        elif autostart == "active":
            self._starting = True
            if self.rules.active:
                self.rules.activated()  # takes over again, as an activation at a fresh start
            else:
                self.trigger_activate()
            self._starting = False

    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Create the endpoints (publishers stay silent until activated)."""
        s = self.settings
        self.commands = endpoints.CommandOutput(self, self.kind, s.min_subscribers,
                                                s.min_nn_subscribers, self.tally)
        qos = ros.graph_qos()
        # raw CDR in and out (heli_sil.contract.cdr): no rclpy message objects per sample
        for kind, topic, callback in ((JointState, g.JOINT_STATES, self._on_state),
                                      (JointTrajectory, g.REFERENCE, self._on_reference),
                                      (JointState, g.VOLTAGES, self._on_command_seen)):
            self.create_subscription(kind, topic, callback, qos, raw=True)
        self.handover.subscribe()  # the other controllers' lifecycle states
        return TransitionCallbackReturn.SUCCESS

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Take over from the live state and answer a state nobody has answered."""
        if not self.handover.admit(self.commands.publishers, check=not self._starting):
            return TransitionCallbackReturn.FAILURE
        result = super().on_activate(state)
        self.commands.send(self.loop.activated())
        self.get_logger().info("active: answering /joint_states")
        return result

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Stop acting; keep following the measurements."""
        self.rules.deactivated()
        self.get_logger().info("inactive: following the measurements only")
        return super().on_deactivate(state)

    def _on_transition(self, peer: str, label: str) -> None:
        self._switch(self.rules.lifecycle(peer, label, time.monotonic()))

    def _on_command_seen(self, data: bytes) -> None:
        self.tally.received[g.VOLTAGES] += 1
        if not self.rules.active:  # active: our own commands, known to the rules undecoded
            self._switch(self.loop.command_seen(data))

    def _on_state(self, data: bytes) -> None:
        self.cpu.tick()
        self.tally.received[g.JOINT_STATES] += 1
        msg, reason = self.loop.state(data)
        if reason:
            self.get_logger().error(f"refused a joint state ({reason}): names {list(msg.name)}, "
                                    f"position {list(msg.position)}; no command answers it",
                                    throttle_duration_sec=5.0)
            return
        self._switch(self.rules.switches(time.monotonic()))
        self.commands.send(self.loop.answer())

    def _on_reference(self, data: bytes) -> None:
        self.tally.received[g.REFERENCE] += 1
        command, why = self.loop.reference(data)
        if why:
            self.get_logger().warn(why, throttle_duration_sec=5.0)
        self.commands.send(command)

    def _switch(self, switches: list[ScheduledSwitch]) -> None:
        for due in switches:
            (self.trigger_activate if due.switch is Switch.ACTIVATE else self.trigger_deactivate)()
            self.get_logger().info(f"scheduled swap: {due.switch.value}d at t = {due.t_s:.2f} s")

    def _report(self) -> endpoints.Report:  # with the NN's norms (the PID's would change the set)
        return (self.rules.newest_stamp_ns,
                *self.loop.report(self.handover.refused, with_law=self.kind == "nnpd"))

    def plant_left(self) -> bool:
        """With ``exit_when_plant_leaves``: the plant was matched and is gone."""
        return self._plant is not None and self._plant.left()


def run_controller(kind: str) -> int:
    """A controller node's main(): spin until Ctrl-C, shutdown, or the plant has left."""
    def spin(node: ControllerNode) -> None:
        ros.spin_until_shutdown(node, until=node.plant_left)
    return ros.run_node(lambda: ControllerNode(kind), spin=spin)  # type: ignore[arg-type]
