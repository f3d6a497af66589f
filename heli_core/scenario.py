"""A scenario: every setting of an experiment, with the reason for each open choice.

The paper's experiment is ``heli_core/data/scenarios/paper.yaml``; each value the paper leaves
open carries a ``reason`` there, which ``heli-sil scenario show`` prints.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from heli_core.actuator import command_curve
from heli_core.authority import tracking_remedy
from heli_core.closed_loop import elevation_answer
from heli_core.config import ConfigError, build, flatten, load_yaml, require, unflatten
from heli_core.disturbance import disturbance_std
from heli_core.excitation import HOVER_THETA_DEG, ExcitationReference
from heli_core.lqr import LqrDesign, design_lqr_with
from heli_core.model import Friction, Rig
from heli_core.params import ParameterSet, load_parameter_set
from heli_core.pid import PidGains
from heli_core.plant import PlantConfig
from heli_core.reference import CircleReference, ReferenceStart
from heli_core.settings import (  # the settings' shapes; re-exported from here
    DisturbanceMeaning,
    DisturbanceSettings,
    DisturbanceSource,
    ExcitationSettings,
    GainMapping,
    LqrSettings,
    MassStepMeaning,
    MassStepSettings,
    NnpdSettings,
    PidSettings,
    ReferenceKind,
    ReferenceSettings,
)
from heli_core.table_lift import lift_rule
from heli_core.tracking import followed_thrust

Array = NDArray[np.float64]
__all__ = ["DisturbanceMeaning", "DisturbanceSettings", "DisturbanceSource", "ExcitationSettings",
           "GainMapping", "LoadedScenario", "ReferenceStart", "LqrSettings", "MassStepMeaning",
           "MassStepSettings", "NnpdSettings", "PidSettings",
           "ReferenceKind", "ReferenceSettings", "Scenario", "builtin_scenarios",
           "default_scenario_path", "load_scenario", "with_overrides", "with_parameter_set"]


# Bound on a run's samples: 10^8 is 11.6 days at 100 Hz (a soak is hours); beyond it the sample
# count and the per-run arrays stop being meaningful (a fuzzer found 1e308 s overflowing).
MAX_SAMPLES = 10**8


@dataclass(frozen=True)
class Scenario:
    """All settings of one experiment."""

    name: str
    description: str
    parameter_set: str
    sample_time_s: float
    substeps: int
    duration_s: float
    saturation_volts: float
    hover_margin_fraction: float
    initial_posture_deg: tuple[float, float, float]  # [theta, phi, psi]
    seed: int
    reference: ReferenceSettings
    mass_step: MassStepSettings
    disturbance: DisturbanceSettings
    friction: Friction
    lqr: LqrSettings
    pid: PidSettings
    nnpd: NnpdSettings

    def __post_init__(self) -> None:
        require(self.sample_time_s > 0, f"sample_time_s must be > 0, got {self.sample_time_s}")
        require(self.substeps >= 1, f"substeps must be >= 1, got {self.substeps}")
        require(self.duration_s > 0, f"duration_s must be > 0, got {self.duration_s}")
        require(self.duration_s / self.sample_time_s <= MAX_SAMPLES,
                f"duration_s / sample_time_s must be at most {MAX_SAMPLES:.0e} samples, got "
                f"{self.duration_s:g} s / {self.sample_time_s:g} s")
        require(self.saturation_volts > 0, "saturation_volts must be > 0")
        require(0.0 <= self.hover_margin_fraction < 1.0, "hover_margin_fraction must be in [0, 1)")
        require(self.seed >= 0, f"seed must be >= 0, got {self.seed}")
        require(self.disturbance.value >= 0 and self.disturbance.bound_sigmas > 0,
                "disturbance value must be >= 0 and bound_sigmas > 0")
        require(self.mass_step.value >= 0, "mass_step.value must be >= 0")
        require(self.nnpd.initial_input_weight_scale >= 0,
                "nnpd.initial_input_weight_scale must be >= 0")
        require(self.nnpd.initial_output_weight_scale >= 0,
                "nnpd.initial_output_weight_scale must be >= 0")

    @property
    def n_samples(self) -> int:
        """Samples in a run of duration_s."""
        return self.samples_in(None)

    def samples_in(self, duration_s: float | None) -> int:
        """Samples in a run of ``duration_s`` (the scenario's when None): t_k = k T < t_f."""
        return int(round((self.duration_s if duration_s is None else duration_s)
                         / self.sample_time_s))


@dataclass(frozen=True)
class LoadedScenario:
    """A scenario with its parameter set, its file and the reasons given in it."""

    scenario: Scenario
    parameters: ParameterSet
    path: Path
    reasons: dict[str, str] = field(default_factory=dict)

    def added_mass_kg(self) -> float:
        """The disturbance mass at point C after the step, per the chosen interpretation."""
        ms, p = self.scenario.mass_step, self.parameters.params
        if ms.interpretation is MassStepMeaning.NONE:
            return 0.0
        if ms.interpretation is MassStepMeaning.IMBALANCE_FRACTION:
            return ms.value * max(p.imbalance_kg_m, 0.0) / p.arm_body_m
        if ms.interpretation is MassStepMeaning.BODY_MASS_FRACTION:
            return ms.value * p.body_mass_kg
        return ms.value

    def plant_config(self) -> PlantConfig:
        """The plant's configuration for this scenario."""
        s = self.scenario
        std, weights = self.disturbance_std()
        return PlantConfig(
            params=self.parameters.params, friction=s.friction,
            saturation_volts=s.saturation_volts, sample_time_s=s.sample_time_s,
            substeps=s.substeps, disturbance_std_n_m=std,
            disturbance_bound_n_m=s.disturbance.bound_sigmas * std,
            mass_step_time_s=s.mass_step.time_s, mass_step_added_kg=self.added_mass_kg(),
            actuator=self.parameters.actuator, disturbance_axis_weights=weights,
            encoder_counts_per_rev=(self.parameters.encoders.counts_per_rev
                                    if self.parameters.encoders else (0.0, 0.0, 0.0)))

    def disturbance_std(self) -> tuple[float, tuple[float, float, float]]:
        """(std in N m, each axis's share of it): heli_core.disturbance.disturbance_std."""
        return disturbance_std(self.scenario.disturbance, self.parameters)

    def reference(self) -> CircleReference | ExcitationReference:
        """The reference of ``reference.kind``, starting from the initial posture."""
        r, q0 = self.scenario.reference, np.deg2rad(self.scenario.initial_posture_deg)
        if r.kind is ReferenceKind.EXCITATION:
            e = r.excitation
            return ExcitationReference(
                start_theta_rad=float(q0[0]), start_psi_rad=float(q0[2]),
                seed=self.scenario.seed, lead_in_s=r.lead_in_s, multisine_s=e.multisine_s,
                elevation_accel_rad_s2=e.elevation_accel_rad_s2,
                travel_accel_rad_s2=e.travel_accel_rad_s2,
                travel_sweep_deg=e.travel_sweep_deg, step_deg=e.step_deg)
        radius_theta = float(np.deg2rad(r.radius_pitch_deg))
        if r.start is ReferenceStart.AT_START:  # centre and lead-in follow from q_i
            centre, lead_in = (float(q0[0]) + radius_theta, float(q0[2])), 0.0
        else:
            centre = (float(np.deg2rad(r.center_pitch_deg)), float(np.deg2rad(r.center_yaw_deg)))
            lead_in = r.lead_in_s
        return CircleReference(
            radius_theta_rad=radius_theta, radius_psi_rad=float(np.deg2rad(r.radius_yaw_deg)),
            period_s=r.period_s, center_theta_rad=centre[0], center_psi_rad=centre[1],
            lead_in_s=lead_in, start_theta_rad=float(q0[0]), start_psi_rad=float(q0[2]),
            direction=r.direction)

    def rigs(self) -> tuple[Rig, Rig]:
        """The rig's model constants before and after the mass step."""
        p = self.parameters.params
        return Rig.from_params(p), Rig.from_params(p, self.added_mass_kg())

    def hover_volts(self) -> tuple[float, float]:
        """Hover command per motor before and after the mass step (through the actuator)."""
        act = self.parameters.actuator
        before, after = self.rigs()
        return act.command_volts(before.hover_volts()), act.command_volts(after.hover_volts())

    def rule_times_s(self) -> Array:
        """The run's sample times the rules look at: all of them, up to the circle's repeat.

        After its lead-in the circle repeats every ``period_s``, and so does what it needs
        within each mass regime (before and after the step): one period after the later of
        the regime's start and the lead-in's end covers the rest of the regime. A run of
        hours is checked as fast as one of a minute.
        """
        s, ref = self.scenario, self.scenario.reference
        times = np.arange(s.n_samples, dtype=np.float64) * s.sample_time_s
        if ref.kind is not ReferenceKind.CIRCLE:
            return times  # not periodic: every sample
        keep = np.zeros(len(times), dtype=bool)
        for start, end in ((0.0, s.mass_step.time_s), (s.mass_step.time_s, np.inf)):
            covered = max(start, ref.lead_in_s) + ref.period_s + s.sample_time_s
            keep |= (times >= start) & (times < end) & (times < covered)
        return times[keep]

    def lqr_design(self) -> LqrDesign:
        """The LQR a run designs on this set (paper §4; heli_core.design.design)."""
        s = self.scenario
        try:
            return design_lqr_with(Rig.from_params(self.parameters.params), s.friction, s.lqr)
        except ConfigError:  # a bad setting, named already (ConfigError is a ValueError)
            raise
        except (np.linalg.LinAlgError, ValueError) as err:  # a rule needs it: name it
            raise ConfigError(f"the LQR design fails for these weights: {err}") from err

    def pid_gains(self, lqr: LqrDesign) -> PidGains:
        """The LQR-based PID of ``lqr`` with the scenario's rate estimate and saturation."""
        s = self.scenario
        return PidGains.of_design(lqr.k, lqr.trim_volts, s.pid, s.sample_time_s,
                                  s.saturation_volts)

    def tracking_need(self, times: Array | None = None) -> tuple[Array, Array]:
        """(volts per motor, roll in rad) the reference needs at each sample.

        What the loop follows, quasi-statically (heli_core.tracking.followed_thrust); the
        excitation's motor-lag sines, far above its bandwidth, as the loop answers them: the
        PID designed on this set in the linear closed loop of heli_core.closed_loop.
        """
        s, act = self.scenario, self.parameters.actuator
        times = self.rule_times_s() if times is None else times
        ref = self.reference()
        motion = (ref.sample(times, lag=False) if isinstance(ref, ExcitationReference)
                  else ref.sample(times))
        upward, lateral = followed_thrust(self.rigs(), s.mass_step.time_s, s.friction, times,
                                          *motion)
        answer_volts = np.zeros_like(times)
        if isinstance(ref, ExcitationReference):
            answer_volts = ref.lag_answer(times, elevation_answer(
                self.rigs()[0], s.friction, act, self.pid_gains(self.lqr_design()),
                float(np.deg2rad(HOVER_THETA_DEG)), s.sample_time_s, ref.lag_sines()[0]))
        # the command giving the followed thrust (the rig's actuator: its dead band and
        # curve), plus the loop's answer to what it does not follow; the roll (a slower loop)
        # sees the followed thrust only
        return (command_curve(act, np.hypot(upward, lateral)) + answer_volts,
                np.arctan2(lateral, upward))

    def consistency(self) -> list[tuple[str, bool, str]]:
        """The physical rules a scenario must meet: (rule, holds, what was found)."""
        s, p = self.scenario, self.parameters.params
        limit = (1.0 - s.hover_margin_fraction) * s.saturation_volts
        rules: list[tuple[str, bool, str]] = []
        # 1. rests on its table at 0 V: body-heavy, and friction cannot hold it in the air
        problem = p.rest_problem()
        lower, upper = p.stops_rad
        before, after = self.rigs()
        # in the air, gravity pulls least at the stop farther from level (cos is concave)
        weakest = "upper" if np.cos(upper[0]) <= np.cos(lower[0]) else "lower"
        least_pull = before.gravity_moment_n_m * min(np.cos(lower[0]), np.cos(upper[0]))
        if problem is None and s.friction.coulomb_n_m[0] >= least_pull:
            problem = (f"Coulomb friction on the elevation ({s.friction.coulomb_n_m[0]} N m) "
                       f"can hold the body in the air against gravity ({least_pull:.3f} N m "
                       f"at the {weakest} stop)")
        rules.append(("rests on its table at 0 V", problem is None, problem or (
            f"body-heavy by {p.imbalance_kg_m:+.4f} kg m: at 0 V gravity pulls it down at "
            f"every elevation with at least {least_pull:.3f} N m, more than the elevation "
            f"Coulomb friction ({s.friction.coulomb_n_m[0]} N m)")))
        # 1b. the disturbance cannot lift the resting body: decided physically when it could
        rules.append(("the disturbance cannot lift the resting body off its table",
                      *lift_rule(self.plant_config(), s.disturbance, s.seed)))
        # 2. hover inside the saturation with margin, before and after the step
        hovers = self.hover_volts()
        ok = all(0.0 < v <= limit for v in hovers)
        rules.append(("hover inside the saturation margin", ok,
                      f"hover voltage per motor {hovers[0]:+.2f} V before and "
                      f"{hovers[1]:+.2f} V after the mass step; needs to lie in (0, "
                      f"{limit:.2f}] V ({s.saturation_volts} V saturation less "
                      f"{s.hover_margin_fraction:.0%} margin)"))
        # 3. authority left to track: the reference inside the stops, its need inside margins
        pos, _, _ = self.reference().sample(self.rule_times_s())
        theta_lo, theta_hi = float(pos[:, 0].min()), float(pos[:, 0].max())
        volts, roll = self.tracking_need()
        roll_limit = (1.0 - s.hover_margin_fraction) * p.roll_stop_deg
        need = float(volts.max()), float(np.rad2deg(np.abs(roll)).max())  # V, deg
        inside = lower[0] <= theta_lo and theta_hi <= upper[0]
        ok = inside and need[0] <= limit and need[1] <= roll_limit
        found = (f"the reference spans elevation {np.rad2deg(theta_lo):+.1f} to "
                 f"{np.rad2deg(theta_hi):+.1f} deg (stops {p.elevation_rest_deg:+.1f} to "
                 f"{p.elevation_upper_stop_deg:+.1f}); following it needs up to "
                 f"{need[0]:.2f} V per motor (limit {limit:.2f} V) and {need[1]:.1f} deg of "
                 f"roll (limit {roll_limit:.1f} deg)")
        rules.append(("authority left to track", ok, found if ok else found + "; " + (
            tracking_remedy(s.reference.kind, p, s.saturation_volts, (theta_lo, theta_hi),
                            need, s.hover_margin_fraction))))
        # 4. the start inside the stops
        q0 = np.deg2rad(s.initial_posture_deg)
        ok = bool(np.all(q0 >= np.asarray(lower)) and np.all(q0 <= np.asarray(upper)))
        rules.append(("initial posture inside the stops", ok,
                      f"q_i = {list(s.initial_posture_deg)} deg"))
        return rules

    def check_feasible(self) -> None:
        """Refuse a scenario that breaks a physical rule, naming the rule and the numbers."""
        broken = [f"{rule}: {text}" for rule, ok, text in self.consistency() if not ok]
        if broken:
            raise ConfigError(f"{self.path}: refused: " + "; ".join(broken))


def _scenario_folder() -> Path:
    return Path(str(resources.files("heli_core") / "data" / "scenarios"))


def default_scenario_path() -> Path:
    """The paper's scenario as shipped."""
    return _scenario_folder() / "paper.yaml"


def builtin_scenarios() -> list[str]:
    """Names of the scenarios shipped with the project (``paper``, ...)."""
    return sorted(p.stem for p in _scenario_folder().glob("*.yaml"))


def load_scenario(path: str | Path | None = None, check: bool = True) -> LoadedScenario:
    """Load and validate a scenario: a file, or a shipped one by name (the paper's default)."""
    file = Path(path) if path is not None else default_scenario_path()
    if path is not None and file.suffix != ".yaml" and not file.exists():
        if str(path) not in builtin_scenarios():
            raise ConfigError(f"no scenario file {path} and no shipped scenario of that name; "
                              f"shipped: {', '.join(builtin_scenarios())}")
        file = _scenario_folder() / f"{path}.yaml"
    reasons: dict[str, str] = {}
    data = load_yaml(file)  # its errors name the file already
    try:
        scenario = build(Scenario, data, "", reasons)
    except ConfigError as err:
        raise ConfigError(f"{file}: {err}") from err
    if scenario.parameter_set.endswith(".yaml") and not Path(scenario.parameter_set).is_absolute():
        # a set the scenario names by file (an identified one) lies beside the scenario
        scenario = replace(scenario, parameter_set=str((file.parent / scenario.parameter_set)
                                                        .resolve()))
    parameters = load_parameter_set(scenario.parameter_set)
    scenario = _rig_friction(scenario, parameters, reasons)
    loaded = LoadedScenario(scenario, parameters, file, reasons)
    if check:
        loaded.check_feasible()
    return loaded


def _rig_friction(scenario: Scenario, parameters: ParameterSet, reasons: dict[str, str]
                  ) -> Scenario:
    """The scenario with the friction of its parameter set, when the set carries one.

    An identified set (``heli-sil identify``) was measured with its friction: that rig's
    friction replaces the scenario's, and the reason says so.
    """
    f = parameters.friction
    if f is None:
        return scenario
    for leaf in ("viscous_n_m_s_per_rad", "coulomb_n_m", "coulomb_velocity_scale_rad_s"):
        reasons[f"friction.{leaf}"] = (f"from the parameter set {parameters.name}: "
                                       + parameters.sources.get(f"friction.{leaf}", ""))
    return replace(scenario, friction=Friction(f.viscous_n_m_s_per_rad, f.coulomb_n_m,
                                               f.coulomb_velocity_scale_rad_s))


def with_parameter_set(base: LoadedScenario, name_or_path: str | Path, check: bool = True
                       ) -> LoadedScenario:
    """``base`` on another parameter set (a shipped name or a file, e.g. an identified one).

    The set's friction, when it carries one, replaces the scenario's (``_rig_friction``).
    """
    text = str(Path(name_or_path).resolve()) if str(name_or_path).endswith(".yaml") \
        else str(name_or_path)
    parameters = load_parameter_set(text)
    reasons = dict(base.reasons)
    reasons["parameter_set"] = f"given on the command line: {text}"
    scenario = _rig_friction(replace(base.scenario, parameter_set=text), parameters, reasons)
    loaded = LoadedScenario(scenario, parameters, base.path, reasons)
    if check:
        loaded.check_feasible()
    return loaded


def with_overrides(base: LoadedScenario, values: dict[str, Any], check: bool = True
                   ) -> LoadedScenario:
    """``base`` with dotted settings replaced (``{"mass_step.value": 0.0}``), revalidated.

    ``check``: the physical rules too (``check_feasible``), as ``load_scenario``'s.
    """
    merged = flatten(base.scenario)
    unknown = sorted(set(values) - set(merged))
    if unknown:
        raise ConfigError(f"unknown scenario setting(s): {', '.join(unknown)}")
    merged.update(values)
    scenario = build(Scenario, unflatten(merged), "", {})
    parameters = base.parameters
    reasons = base.reasons
    if scenario.parameter_set != base.scenario.parameter_set:
        parameters = load_parameter_set(scenario.parameter_set)
        reasons = dict(base.reasons)
    scenario = _rig_friction(scenario, parameters, reasons)
    loaded = LoadedScenario(scenario, parameters, base.path, reasons)
    if check:
        loaded.check_feasible()
    return loaded
