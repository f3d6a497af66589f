"""ControllerNode: one shell for both laws (pid_controller_node, nnpd_controller_node).

A lifecycle node (rclpy.lifecycle), so exactly one controller acts at a time and swapping is
done through the standard lifecycle services (``ros2 lifecycle set`` does the same). While
active it answers every /joint_states sample with one /voltages command carrying the state's
stamp (and its own name in ``header.frame_id``, so a bag shows who acted when), as soon as it
holds the reference for that stamp. While inactive it follows the measurements (its rate
estimate stays warm) and watches /voltages; on activation it takes over bumplessly and
answers a state nobody has answered yet, so in lockstep no sample goes without a command.
Parameters carry the LQR weights, the derived gain (``lqr.gain``, read it with a parameter
get) and the law's settings; a live set is validated by redesigning, and an accepted one
swaps the gains while the law keeps its state (filters, integrals, NN weights).
"""

from __future__ import annotations

import time
from collections import Counter

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from lifecycle_msgs.msg import TransitionEvent
from rcl_interfaces.msg import ParameterDescriptor, SetParametersResult
from rclpy.lifecycle import LifecycleNode, LifecycleState, TransitionCallbackReturn
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory

from heli_core.config import ConfigError
from heli_core.design import Design, design
from heli_core.law import Controller, Reference, make_law
from heli_core.scenario import LoadedScenario
from heli_core.seeding import rng_streams
from heli_sil.contract import cdr
from heli_sil.contract.graph import (
    CONTROLLERS,
    DIAGNOSTICS,
    JOINT_STATES,
    MOTOR_NAMES,
    NN_VOLTAGES,
    NODE_PARAMETERS,
    NODE_READ_ONLY,
    REFERENCE,
    REFERENCE_JOINTS,
    VOLTAGES,
    parse_command,
)
from heli_sil.contract.intake import StateIntake
from heli_sil.contract.ownership import Claims
from heli_sil.contract.run_protocol import RunOrder
from heli_sil.ros.common import (
    DIAGNOSTICS_PERIOD_S,
    MatchedPublisher,
    SampleCpu,
    declare_min_subscribers,
    diagnostic_array,
    graph_qos,
    publish_unless_shut_down,
    run_node,
    spin_until_shutdown,
)
from heli_sil.ros.run_link import RunLink, Tally, declare_run_link
from heli_sil.ros.scenario_parameters import ScenarioParameters

GAIN_PARAMETER = "lqr.gain"
RELEASE_WAIT_S = 0.25  # activation: how long a holder's release (already sent) may take
CLAIM_WINDOW_SAMPLES = 5  # a writer that answered this recently holds /voltages (the
# plant's default command timeout, 0.05 s at 100 Hz: after it the plant stops applying them)


class ControllerNode(LifecycleNode):
    """A controller of ``kind`` wired to the graph."""

    def __init__(self, kind: str) -> None:
        super().__init__(f"{kind}_controller")
        self.kind = kind
        name = self.get_name()
        self._params = ScenarioParameters(
            self, NODE_PARAMETERS[name], on_change=self._redesign, validate=self._try_design,
            read_only=NODE_READ_ONLY[name])
        self._design: Design = self._candidate
        self._setting_gain = False
        self.declare_parameter(GAIN_PARAMETER, self._gain_list(), ParameterDescriptor(
            description="LQR gain K (2x8, row-major: V_front then V_rear; columns theta, phi, "
                        "psi, dtheta, dphi, dpsi, int_theta, int_psi), derived from lqr.* "
                        "[unit: V per state unit]"))
        self.add_on_set_parameters_callback(self._guard_gain)
        self._command_cdr = cdr.JointStateEncoder(MOTOR_NAMES, "effort", self.get_name())
        self.cpu = SampleCpu()
        self.claims = Claims(self.get_name(), [d.name for d in CONTROLLERS.values()],
                             int(round(CLAIM_WINDOW_SAMPLES * self.loaded.scenario.sample_time_s
                                       * 1e9)))
        self._clear_run()
        self.session = declare_run_link(self)
        self.tally = Tally(subscribed=(JOINT_STATES, REFERENCE, VOLTAGES))
        self._publishing = not self.session  # diagnostics (in a session: while a run is on)
        self._diag_pub = self.create_publisher(DiagnosticArray, DIAGNOSTICS, graph_qos())
        self.create_timer(DIAGNOSTICS_PERIOD_S, self._publish_diagnostics)
        self._min_subscribers = declare_min_subscribers(self)
        autostart = self.declare_parameter("autostart", "active", ParameterDescriptor(
            description="lifecycle state to reach at start: active, inactive or unconfigured",
            read_only=True)).value
        if autostart not in ("active", "inactive", "unconfigured"):
            raise ConfigError(f"autostart must be active, inactive or unconfigured, "
                              f"got {autostart!r}")
        self.activation_timeout_s = float(self.declare_parameter(
            "activation_timeout_s", 5.0, ParameterDescriptor(
                description="activation through the lifecycle service waits this long for "
                            "min_subscribers matched /voltages subscriptions, else the "
                            "transition fails [unit: s]", read_only=True)).value)
        if not np.isfinite(self.activation_timeout_s) or self.activation_timeout_s <= 0:
            raise ConfigError(f"activation_timeout_s must be a finite number > 0, "
                              f"got {self.activation_timeout_s}")
        self._min_nn_subscribers = int(self.declare_parameter(
            "min_nn_subscribers", 0, ParameterDescriptor(
                description="hold /nnpd/nn_voltages until this many subscriptions are "
                            "matched (the orchestrator sets its readers: the recorder)",
                read_only=True)).value)
        # the scheduled swap: each controller changes its own state at the sample boundary,
        # so it is deterministic in lockstep and the plant knows nothing of controllers
        self._swap_at = {what: float(self.declare_parameter(
            f"swap.{what}_at_s", -1.0, ParameterDescriptor(
                description=f"{what} this controller at the first state at or after this "
                            "simulated time (negative: never) [unit: s]",
                read_only=True)).value) for what in ("activate", "deactivate")}
        # a controller started on its own on another host (heli-sil controller) ends with
        # the run: once the plant it answered has left the graph
        self.exit_when_plant_leaves = bool(self.declare_parameter(
            "exit_when_plant_leaves", False, ParameterDescriptor(
                description="end (exit 0) once the /joint_states publisher that was matched "
                            "has gone: the plant's run is over", read_only=True)).value)
        self._plant_seen, self._plant_checked_at = False, 0.0
        self._transition_subs: dict[str, object] = {}
        self._refused_activation: str | None = None
        self._starting = True  # autostart: the MatchedPublisher holds, nothing waits
        self._active = False
        k = self._design.lqr.k
        self.get_logger().info(f"{kind} controller ready; LQR gain rows "
                               f"{np.round(k, 4).tolist()}")
        if autostart != "unconfigured":
            self.trigger_configure()
        if autostart == "active":
            self.trigger_activate()
        self._starting = False
        if self.session:  # runs on a conductor's orders (heli_sil.contract.run_protocol)
            RunLink(self, self.tally, self._reset_run, go=self._go, end=self._end)

    def _clear_run(self) -> None:
        """The state of one run, as at start-up (a session's reset clears it again)."""
        self._controller: Controller | None = None
        self._pending: tuple[int, np.ndarray] | None = None
        self._references: dict[int, tuple[list[np.ndarray], int]] = {}  # stamp: (arrays, row)
        self.answered = 0
        self._intake = StateIntake()  # /joint_states refused, counted per reason
        self._compute_s: list[float] = []
        # loop timing as this node sees it (wall time): gaps between /joint_states arrivals and
        # the wait from a state's arrival to its answer (the reference may come after it)
        self._state_gaps_s: list[float] = []
        self._answer_waits_s: list[float] = []
        self._state_arrival: tuple[int, float] | None = None
        self._superseded = 0  # states replaced by a newer one before they could be answered
        self._saturated = 0
        self._last_stamp = 0
        self._activation_wait_since: float | None = None
        self._taking_over = False  # the first answer after activation starts bumplessly
        self._last_answered = -1  # newest stamp any controller answered (seen on /voltages)
        self._last_command: np.ndarray | None = None
        self.claims.new_run()  # the commands seen; the others' lifecycle states stay

    @property
    def refused_states(self) -> Counter[str]:
        """The /joint_states refused this run, per reason."""
        return self._intake.refused

    def _reset_run(self, order: RunOrder) -> None:
        """A session's reset: the run's design, swap times and lifecycle state, fresh state.

        Afterwards the node is what a freshly started one with the run's parameters is: the
        law is built at the run's first state, an active controller takes over bumplessly.
        """
        settings = order.settings(self.get_name())
        autostart = settings.get("autostart", "active")
        if autostart not in ("active", "inactive"):
            raise ConfigError(f"autostart must be active or inactive in a session, "
                              f"got {autostart!r}")
        self._params.for_run(order.scenario_file, settings)  # validated by a design
        self._design = self._candidate
        self._set_gain_parameter()
        self._clear_run()
        self._swap_at = {what: float(settings.get(f"swap.{what}_at_s", -1.0))
                         for what in ("activate", "deactivate")}
        if autostart == "inactive" and self._active:
            self.trigger_deactivate()
        elif autostart == "active":
            self._starting = True
            if self._active:
                self._taking_over = True  # as on_activate does at a fresh start
            else:
                self.trigger_activate()
            self._starting = False

    def _go(self, order: RunOrder) -> None:
        self._publishing = True

    def _end(self, order: RunOrder) -> None:
        """Stop publishing for the run: its last diagnostics, then silence until the next."""
        if self._publishing:
            self._publish_diagnostics()
            self._publishing = False

    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Create the endpoints (publishers stay silent until activated)."""
        # +1: our own /voltages subscription (below) is matched to our publisher too
        self._pub = MatchedPublisher(
            self, self.create_lifecycle_publisher(JointState, VOLTAGES, graph_qos()),
            self._min_subscribers + 1)
        self._nn_pub = (MatchedPublisher(
            self, self.create_lifecycle_publisher(JointState, NN_VOLTAGES, graph_qos()),
            self._min_nn_subscribers) if NN_VOLTAGES in CONTROLLERS[self.kind].publishes
            else None)
        # raw CDR in and out (heli_sil.contract.cdr): no rclpy message objects per sample
        self.create_subscription(JointState, JOINT_STATES, self._on_state, graph_qos(),
                                 raw=True)
        self.create_subscription(JointTrajectory, REFERENCE, self._on_reference, graph_qos(),
                                 raw=True)
        self.create_subscription(JointState, VOLTAGES, self._on_command_seen, graph_qos(),
                                 raw=True)
        for peer in sorted(self.claims.peers):  # the other controllers' lifecycle states
            self._transition_subs[peer] = self.create_subscription(
                TransitionEvent, f"/{peer}/transition_event",
                lambda event, peer=peer: self._on_transition(peer, event), 10)
        return TransitionCallbackReturn.SUCCESS

    def _on_transition(self, peer: str, event: TransitionEvent) -> None:
        self.claims.lifecycle(peer, event.goal_state.label)
        if self._activation_wait_since is not None:
            self._scheduled_swap(self._last_stamp)  # the release it waited for came

    def _take_transitions(self) -> None:
        """Take the lifecycle events already received (the executor is busy with us).

        A swap deactivates the holder before it activates us; the holder's event left
        before its answer to the swap, but may still wait in our subscription's queue. The
        executor's own take (rclpy.executors.Executor._take_subscription), done here.
        """
        for peer, sub in self._transition_subs.items():
            with sub.handle:  # type: ignore[attr-defined]
                while (taken := sub.handle.take_message(  # type: ignore[attr-defined]
                        TransitionEvent, False)) is not None:
                    self._on_transition(peer, taken[0])

    def _claim(self) -> str | None:
        """Why the command interface cannot be claimed now (after waiting for a release)."""
        deadline = time.monotonic() + RELEASE_WAIT_S
        while True:
            self._take_transitions()
            refusal, may_change = self.claims.verdict()
            if refusal is None or not may_change or time.monotonic() > deadline:
                return refusal
            time.sleep(0.005)

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Take over from the live state and answer a state nobody has answered.

        Activated through the service (a swap), the transition completes only once every
        expected subscriber of /voltages is matched: the plant steps on as soon as the swap
        returns, and a command held for a late match would leave samples without one. Sleeping
        here is safe: matching runs on the middleware's threads, not this executor.
        """
        if not self._starting and (refusal := self._claim()) is not None:
            self._refused_activation = refusal
            self.get_logger().error(f"activation refused: {refusal}")
            return TransitionCallbackReturn.FAILURE
        if not self._starting and not self._wait_until_heard():
            return TransitionCallbackReturn.FAILURE
        self._refused_activation = None
        result = super().on_activate(state)
        self._active = True
        self._taking_over = True
        if self._pending is not None and self._controller is not None:
            stamp, angles = self._pending
            if stamp <= self._last_answered:
                self._controller.observe(angles)  # the other controller answered it
                self._pending = None
            else:
                self._try_answer()
        self.get_logger().info("active: answering /joint_states")
        return result

    def _wait_until_heard(self) -> bool:
        publishers = [p for p in (self._pub, self._nn_pub) if p is not None]
        deadline = time.monotonic() + self.activation_timeout_s
        while not all(p.flush() for p in publishers):
            if time.monotonic() > deadline:
                counts = {p.publisher.topic_name: (p.publisher.get_subscription_count(),
                                                   p.min_subscribers) for p in publishers}
                self.get_logger().error(
                    f"activation refused: after {self.activation_timeout_s} s the matched "
                    f"subscriptions (have, want) are {counts}; commands would not be heard")
                return False
            time.sleep(0.005)
        return True

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Stop acting; keep following the measurements."""
        self._active = False
        self.get_logger().info("inactive: following the measurements only")
        return super().on_deactivate(state)

    def _on_command_seen(self, data: bytes) -> None:
        self.tally.received[VOLTAGES] += 1
        if self._active:
            return  # our own commands: _try_answer keeps track of them without a decode
        try:
            msg = cdr.decode_joint_state(data)
        except cdr.CdrError:
            return  # the plant counts malformed commands
        volts, _ = parse_command(list(msg.name), list(msg.effort))
        stamp = msg.stamp_ns
        if volts is not None:
            self.claims.command(msg.frame_id, stamp)
        if volts is not None and stamp > self._last_answered:
            self._last_answered = stamp
            self._last_command = np.array(volts)
            if self._activation_wait_since is not None:
                self._scheduled_swap(self._last_stamp)  # the answer it waited for came

    def _gain_list(self) -> list[float]:
        return [float(v) for v in self._design.lqr.k.reshape(-1)]

    def _guard_gain(self, params: list[Parameter]) -> SetParametersResult:
        if any(p.name == GAIN_PARAMETER for p in params) and not self._setting_gain:
            return SetParametersResult(
                successful=False, reason=f"{GAIN_PARAMETER} is derived from lqr.q_weights, "
                "lqr.q_state_order and lqr.r_weights; set those instead")
        return SetParametersResult(successful=True)

    def _try_design(self, loaded: LoadedScenario) -> None:
        """Validation of a candidate scenario: it must give a valid design."""
        try:
            self._candidate = design(loaded)
        except (np.linalg.LinAlgError, ValueError) as err:
            if isinstance(err, ConfigError):
                raise
            raise ConfigError(f"the LQR design fails for these weights: {err}") from err

    def _redesign(self, loaded: LoadedScenario) -> None:
        self._design = self._candidate
        if self._controller is not None:
            self._controller.law = make_law(self.kind, self._design, loaded.scenario)
        self._set_gain_parameter()
        self.get_logger().info("parameters changed: gains redesigned")

    def _set_gain_parameter(self) -> None:
        self._setting_gain = True
        try:
            self.set_parameters([Parameter(GAIN_PARAMETER, value=self._gain_list())])
        finally:
            self._setting_gain = False

    def _publish_diagnostics(self) -> None:
        if not self._publishing:
            return
        dt = self.loaded.scenario.sample_time_s
        values: dict[str, object] = {"state": "active" if self._active else "inactive",
                                     "answered": self.answered,
                                     "saturation_time_s": f"{self._saturated * dt:.2f}"}
        if self._compute_s:
            recent = np.asarray(self._compute_s[-1000:]) * 1e6
            values["compute_mean_us"] = f"{recent.mean():.1f}"
            values["compute_max_us"] = f"{recent.max():.1f}"
            self._compute_s = self._compute_s[-1000:]
        # the last second's worst cases: which side of a late command was slow
        if self._state_gaps_s:
            values["state_gap_max_ms"] = f"{max(self._state_gaps_s) * 1e3:.1f}"
            self._state_gaps_s.clear()
        if self._answer_waits_s:
            values["answer_wait_max_ms"] = f"{max(self._answer_waits_s) * 1e3:.1f}"
            self._answer_waits_s.clear()
        values["superseded_states"] = self._superseded
        values["refused_states"] = sum(self.refused_states.values())
        c = self._controller
        if c is not None and self.kind == "nnpd":  # the NN's norms (the PID's own keys would
            values.update(c.law.diagnostics(c.state))  # change the documented set)
        refused = sum(self.refused_states.values())
        message = f"refused {dict(self.refused_states)} joint states" if refused else "ok"
        if self._refused_activation is not None and not self._active:
            message = f"activation refused: {self._refused_activation}"
        self.tally.published[DIAGNOSTICS] += 1
        publish_unless_shut_down(self, self._diag_pub, diagnostic_array(
            self._last_stamp, f"{self.get_name()}: law",
            refused > 0 or self._refused_activation is not None, message, values))

    def plant_left(self) -> bool:
        """With ``exit_when_plant_leaves``: the plant was matched and is gone (checked at 2 Hz)."""
        now = time.monotonic()
        if not self.exit_when_plant_leaves or now - self._plant_checked_at < 0.5:
            return False
        self._plant_checked_at = now
        plants = self.count_publishers(JOINT_STATES)
        self._plant_seen = self._plant_seen or plants > 0
        if self._plant_seen and plants == 0:
            self.get_logger().info("the plant has left the graph (its run ended, or the link "
                                   "to it is lost); ending")
            return True
        return False

    @property
    def loaded(self) -> LoadedScenario:
        """The scenario as the parameters currently say."""
        return self._params.loaded

    def _on_state(self, data: bytes) -> None:
        self.cpu.tick()
        self.tally.received[JOINT_STATES] += 1
        msg, angles, reason = self._intake.admit(data)
        if angles is None:
            self.get_logger().error(f"refused a joint state ({reason}): names {list(msg.name)}, "
                                    f"position {list(msg.position)}; no command answers it",
                                    throttle_duration_sec=5.0)
            return
        if self._controller is None:
            s = self.loaded.scenario
            _, controller_rng = rng_streams(s.seed)
            self._controller = Controller(make_law(self.kind, self._design, s), angles,
                                          controller_rng)
        now = time.monotonic()
        if self._state_arrival is not None:
            self._state_gaps_s.append(now - self._state_arrival[1])
        if self._pending is not None:
            # each state is filtered once: an unanswered one too (realtime, the reference
            # came late), so the rate estimate sees every sample
            self._controller.observe(self._pending[1])
            if self._active:
                self._superseded += 1
        self._pending = (msg.stamp_ns, angles)
        self._state_arrival = (self._pending[0], now)
        self._last_stamp = self._pending[0]  # diagnostics carry the newest state's time
        self.claims.state(self._last_stamp)
        self._scheduled_swap(self._pending[0])
        self._try_answer()

    def _scheduled_swap(self, stamp: int) -> None:
        """Deactivate (or activate) at the first state at or after ``swap.*_at_s``.

        The outgoing controller stops before answering that state; the incoming one takes
        over from the command that answered the state before it, so it waits for that
        command to arrive on /voltages (bounded by activation_timeout_s of wall time).
        """
        t_s = stamp * 1e-9
        if self._active and 0.0 <= self._swap_at["deactivate"] <= t_s + 1e-9:
            self._swap_at["deactivate"] = -1.0
            self.trigger_deactivate()
            self.get_logger().info(f"scheduled swap: deactivated at t = {t_s:.2f} s")
        if self._active or not 0.0 <= self._swap_at["activate"] <= t_s + 1e-9:
            return
        period_ns = int(round(self.loaded.scenario.sample_time_s * 1e9))
        if self._activation_wait_since is None:
            self._activation_wait_since = time.monotonic()
        waited = time.monotonic() - self._activation_wait_since
        if self._last_answered < stamp - period_ns and waited < self.activation_timeout_s:
            return  # the outgoing controller's last command is still on its way
        if self.claims.holder() is not None and waited < self.activation_timeout_s:
            return  # the outgoing controller's release (its lifecycle event) is on its way
        self._swap_at["activate"] = -1.0
        self._activation_wait_since = None
        self.trigger_activate()
        self.get_logger().info(f"scheduled swap: activated at t = {t_s:.2f} s")

    def _on_reference(self, data: bytes) -> None:
        self.tally.received[REFERENCE] += 1
        try:
            msg = cdr.decode_joint_trajectory(data)
        except cdr.CdrError as err:
            self.get_logger().warn(f"ignoring a malformed reference: {err}",
                                   throttle_duration_sec=5.0)
            return
        names = list(msg.joint_names)
        if any(j not in names for j in REFERENCE_JOINTS) or not msg.points:
            self.get_logger().warn(f"ignoring reference with joints {names}",
                                   throttle_duration_sec=5.0)
            return
        columns = [names.index(j) for j in REFERENCE_JOINTS]
        try:  # point j is for the sample at stamp + time_from_start; arrays, not objects
            parts = [np.array([getattr(p, f) for p in msg.points], dtype=float)[:, columns]
                     for f in ("positions", "velocities", "accelerations")]
        except (IndexError, ValueError):
            self.get_logger().warn("ignoring a reference whose points lack values",
                                   throttle_duration_sec=5.0)
            return
        for j, p in enumerate(msg.points):  # a later publication overwrites (a live change)
            self._references[msg.stamp_ns + p.time_from_start_ns] = (parts, j)
        self._try_answer()

    def _try_answer(self) -> None:
        if not self._active or self._pending is None or self._controller is None:
            return
        stamp, angles = self._pending
        found = self._references.pop(stamp, None)  # the run's references came at once
        if found is None:
            return
        (pos, vel, acc), j = found
        ref = Reference(pos[j], vel[j], acc[j])
        self._pending = None
        start = time.perf_counter()
        if self._taking_over:
            self._taking_over = False
            self._controller.take_over(angles, ref, self._last_command)
        volts = self._controller.step(angles, ref, self.loaded.scenario.sample_time_s)
        self._compute_s.append(time.perf_counter() - start)
        if self._state_arrival is not None and self._state_arrival[0] == stamp:
            self._answer_waits_s.append(time.monotonic() - self._state_arrival[1])
        if np.any(np.abs(volts) >= self.loaded.scenario.saturation_volts):
            self._saturated += 1
        self._pub.publish(self._command_cdr.encode(stamp, volts.tolist()))
        self.tally.published[VOLTAGES] += 1
        self._last_answered, self._last_command = stamp, np.array(volts)
        if self._nn_pub is not None:
            half = 0.5 * float(self._controller.nn_volts)
            self._nn_pub.publish(self._command_cdr.encode(stamp, (half, half)))
            self.tally.published[NN_VOLTAGES] += 1
        self.answered += 1


def run_controller(kind: str) -> int:
    """A controller node's main(): spin until Ctrl-C, shutdown, or the plant has left."""
    def spin(node: ControllerNode) -> None:
        spin_until_shutdown(node, until=node.plant_left)
    return run_node(lambda: ControllerNode(kind), spin=spin)  # type: ignore[arg-type]
