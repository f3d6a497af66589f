"""One controller's samples, without rclpy: bytes in, the commands to publish out.

The controller node's pure half, as heli_sil.contract.plant_loop is the plant's: the intake
of /joint_states (heli_sil.contract.intake), the answering rules (AnswerRules,
heli_sil.contract.answering), the law (heli_core.law.Controller, built at a run's first
state) and the timing /diagnostics reports (heli_sil.contract.controller_diagnostics). The
node feeds it the CDR it receives, triggers the lifecycle switches the rules ask for (they
come back here through ``activated``) and publishes the ``Command`` it returns. ``clock``
gives the wall time (monotonic, s) the timing is measured with.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from heli_core.law import ControlLaw, Controller
from heli_core.scenario import Scenario
from heli_core.signals import Array
from heli_sil.contract import cdr
from heli_sil.contract.answering import (
    Answer,
    AnswerRules,
    Observe,
    ScheduledSwitch,
    SwapTimes,
    read_horizon,
)
from heli_sil.contract.controller_diagnostics import ControllerDiagnostics
from heli_sil.contract.graph import CONTROLLERS, SampleClock, parse_command
from heli_sil.contract.intake import StateIntake
from heli_sil.contract.ownership import Claims

MakeController = Callable[[Array], Controller]  # the law for a run, from its first angles
CLAIM_WINDOW_SAMPLES = 5  # a writer that answered this recently holds /voltages (the
# plant's default command timeout, 0.05 s at 100 Hz: after it the plant stops applying them)


@dataclass(frozen=True)
class Command:
    """Publish ``volts`` ([V_front, V_rear]) answering the state at ``stamp_ns``.

    ``nn_volts``: the NN's part of the sum voltage (0 for a law without one).
    """

    stamp_ns: int
    volts: Array
    nn_volts: float


class ControllerLoop:
    """The controller ``name``'s runs: ``new_run`` starts the next (its lifecycle state stays).

    ``make_controller(first_angles)`` builds a run's law at its first admitted state;
    ``scenario`` is the run's (``redesign`` replaces it after an accepted live parameter set).
    The other writers it knows of are the graph's controllers (heli_sil.contract.graph).
    """

    def __init__(self, name: str, scenario: Scenario, swap: SwapTimes,
                 activation_timeout_s: float, make_controller: MakeController,
                 clock: Callable[[], float]) -> None:
        window_ns = int(round(CLAIM_WINDOW_SAMPLES * scenario.sample_time_s * 1e9))
        claims = Claims(name, [d.name for d in CONTROLLERS.values()], window_ns)
        self.rules = AnswerRules(claims, _period_ns(scenario), activation_timeout_s, swap)
        self._make_controller, self._clock = make_controller, clock
        self.new_run(scenario, swap)

    def new_run(self, scenario: Scenario, swap: SwapTimes) -> None:
        """A run's start: no law yet, nothing refused, nothing timed; the rules cleared."""
        self.scenario = scenario
        self.controller: Controller | None = None
        self.intake = StateIntake()  # /joint_states refused, counted per reason
        self.diagnostics = ControllerDiagnostics()
        self.rules.new_run(_period_ns(scenario), swap)

    def redesign(self, law: ControlLaw, scenario: Scenario) -> None:
        """An accepted live parameter set: new gains; the law's state carries on."""
        self.scenario = scenario
        if self.controller is not None:
            self.controller.law = law

    def state(self, data: bytes) -> tuple[cdr.JointStateData, str]:
        """A /joint_states message: (it decoded, why it was refused or ""); then ``answer``.

        An admitted state is pending; ask the rules for their ``switches`` before ``answer``
        (the state may be a scheduled swap's).
        """
        msg, angles, reason = self.intake.admit(data)
        if angles is None:
            return msg, reason
        if self.controller is None:
            self.controller = self._make_controller(angles)
        self.diagnostics.state_arrived(msg.stamp_ns, self._clock())
        self._carry_out(self.rules.state(msg.stamp_ns, angles))
        return msg, ""

    def reference(self, data: bytes) -> tuple[Command | None, str]:
        """A /reference message: (the answer it completes, if any; why it was ignored)."""
        horizon, why = read_horizon(data)
        if horizon is None:
            return None, why
        return self._carry_out(self.rules.reference(horizon)), ""

    def command_seen(self, data: bytes) -> list[ScheduledSwitch]:
        """Another writer's /voltages message; a scheduled activation it lets through."""
        try:
            msg = cdr.decode_joint_state(data)
        except cdr.CdrError:
            return []  # the plant counts malformed commands
        volts, _ = parse_command(list(msg.name), list(msg.effort))
        if volts is None:
            return []
        return self.rules.command_seen(msg.frame_id, msg.stamp_ns, np.array(volts),
                                       self._clock())

    def answer(self) -> Command | None:
        """The pending state's command, if the rules answer it now."""
        return self._carry_out(self.rules.answer())

    def activated(self) -> Command | None:
        """The node became active: the command for the pending state, if it answers it."""
        return self._carry_out(self.rules.activated())

    def _carry_out(self, decision: Observe | Answer | None) -> Command | None:
        c = self.controller  # there is one once a state is pending
        if c is None or decision is None:
            return None
        if isinstance(decision, Observe):
            c.observe(decision.angles)
            return None
        start = self._clock()
        if decision.take_over_from is not None:
            c.take_over(decision.angles, decision.reference, decision.take_over_from)
        volts = c.step(decision.angles, decision.reference, self.scenario.sample_time_s)
        now = self._clock()
        self.diagnostics.answered(decision.stamp_ns, now, now - start, volts,
                                  self.scenario.saturation_volts)
        self.rules.answered(decision.stamp_ns, volts)
        return Command(decision.stamp_ns, volts, float(c.nn_volts))

    def report(self, refused_activation: str | None, with_law: bool
               ) -> tuple[bool, str, dict[str, object]]:
        """(warn, message, values) for /diagnostics; ``with_law``: the law's own values too."""
        c, rules = self.controller, self.rules
        return self.diagnostics.report(
            active=rules.active, answered=rules.answers, superseded=rules.superseded,
            refused=self.intake.refused, refused_activation=refused_activation,
            sample_time_s=self.scenario.sample_time_s,
            law_values=c.law.diagnostics(c.state) if c is not None and with_law else {})


def _period_ns(scenario: Scenario) -> int:
    return SampleClock(scenario.sample_time_s).sample_ns
