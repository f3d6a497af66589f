"""A scenario: every setting of an experiment, with the reason for each open choice.

The paper's experiment is ``heli_core/data/scenarios/paper.yaml``; each value the paper leaves
open carries a ``reason`` there, which ``heli-sil scenario show`` prints.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from heli_core.config import ConfigError, build, flatten, load_yaml, require, unflatten
from heli_core.model import Friction
from heli_core.params import ParameterSet, load_parameter_set
from heli_core.plant import PlantConfig
from heli_core.reference import CircleReference


class DisturbanceMeaning(enum.Enum):
    """How to read the 0.01 of the paper's tau_d ~ N(0; 0.01)."""

    VARIANCE = "variance"
    STD = "std"


class MassStepMeaning(enum.Enum):
    """How to read the paper's "+17.8 % mass" step (docs/scenario.md)."""

    NONE = "none"  # no step at all (a control experiment)
    IMBALANCE_FRACTION = "imbalance_fraction"  # m_d La = f |m_h La - m_w Lw|
    BODY_MASS_FRACTION = "body_mass_fraction"  # m_d = f m_h
    ADDED_MASS_KG = "added_mass_kg"  # m_d = value, in kg


@dataclass(frozen=True)
class ReferenceSettings:
    """The circle for point C."""

    radius_deg: float
    period_s: float
    center_pitch_deg: float
    center_yaw_deg: float
    lead_in_s: float
    direction: int = 1


@dataclass(frozen=True)
class MassStepSettings:
    """The disturbance-mass step."""

    time_s: float
    value: float
    interpretation: MassStepMeaning


@dataclass(frozen=True)
class DisturbanceSettings:
    """tau_d: i.i.d. normal per axis and sample, clipped at bound_sigmas (Property 2)."""

    value: float
    meaning: DisturbanceMeaning
    bound_sigmas: float

    @property
    def std_n_m(self) -> float:
        """Standard deviation in N m."""
        return float(np.sqrt(self.value)) if self.meaning is DisturbanceMeaning.VARIANCE \
            else self.value


@dataclass(frozen=True)
class LqrSettings:
    """Q, R and the state order Q is written in."""

    q_weights: tuple[float, ...]
    q_state_order: tuple[str, ...]
    r_weights: tuple[float, float]
    design_with_friction: bool = False


@dataclass(frozen=True)
class PidSettings:
    """LQR-based PID settings."""

    derivative_cutoff_rad_s: float
    feed_reference_rates: bool


@dataclass(frozen=True)
class NnpdSettings:
    """NN hyperparameters of paper §4 and the rate filter."""

    n_hidden: int
    f_gain: float
    g_gain: float
    e_modification: float
    robust_gain: float
    weight_bound: float
    derivative_cutoff_rad_s: float
    initial_input_weight_scale: float = 0.0  # V(0) ~ U(-s, s); 0: V(0) = 0 as in the paper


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
        require(self.saturation_volts > 0, "saturation_volts must be > 0")
        require(0.0 <= self.hover_margin_fraction < 1.0, "hover_margin_fraction must be in [0, 1)")
        require(self.seed >= 0, f"seed must be >= 0, got {self.seed}")
        require(self.disturbance.value >= 0 and self.disturbance.bound_sigmas > 0,
                "disturbance value must be >= 0 and bound_sigmas > 0")
        require(self.mass_step.value >= 0, "mass_step.value must be >= 0")
        require(self.nnpd.initial_input_weight_scale >= 0,
                "nnpd.initial_input_weight_scale must be >= 0")

    @property
    def n_samples(self) -> int:
        """Samples in a run of duration_s."""
        return int(round(self.duration_s / self.sample_time_s))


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
            return ms.value * abs(p.imbalance_kg_m) / p.arm_body_m
        if ms.interpretation is MassStepMeaning.BODY_MASS_FRACTION:
            return ms.value * p.body_mass_kg
        return ms.value

    def plant_config(self) -> PlantConfig:
        """The plant's configuration for this scenario."""
        s = self.scenario
        std = s.disturbance.std_n_m
        return PlantConfig(
            params=self.parameters.params, friction=s.friction,
            saturation_volts=s.saturation_volts, sample_time_s=s.sample_time_s,
            substeps=s.substeps, disturbance_std_n_m=std,
            disturbance_bound_n_m=s.disturbance.bound_sigmas * std,
            mass_step_time_s=s.mass_step.time_s, mass_step_added_kg=self.added_mass_kg())

    def reference(self) -> CircleReference:
        """The circle, starting from the initial posture."""
        r, q0 = self.scenario.reference, np.deg2rad(self.scenario.initial_posture_deg)
        return CircleReference(
            radius_rad=float(np.deg2rad(r.radius_deg)), period_s=r.period_s,
            center_theta_rad=float(np.deg2rad(r.center_pitch_deg)),
            center_psi_rad=float(np.deg2rad(r.center_yaw_deg)), lead_in_s=r.lead_in_s,
            start_theta_rad=float(q0[0]), start_psi_rad=float(q0[2]), direction=r.direction)

    def hover_volts(self) -> tuple[float, float]:
        """Hover voltage per motor before and after the mass step."""
        p = self.parameters.params
        return p.hover_volts(), p.hover_volts(self.added_mass_kg())

    def check_feasible(self) -> None:
        """Reject a scenario whose hover lies outside the saturation with the margin."""
        limit = (1.0 - self.scenario.hover_margin_fraction) * self.scenario.saturation_volts
        for label, volts in zip(("before", "after"), self.hover_volts(), strict=True):
            if abs(volts) > limit:
                raise ConfigError(
                    f"{self.path}: infeasible: hover voltage {label} the mass step is "
                    f"{volts:+.2f} V per motor, outside +-{limit:.2f} V "
                    f"({self.scenario.saturation_volts} V saturation less "
                    f"{self.scenario.hover_margin_fraction:.0%} margin)")


def default_scenario_path() -> Path:
    """The paper's scenario as shipped."""
    return Path(str(resources.files("heli_core") / "data" / "scenarios" / "paper.yaml"))


def load_scenario(path: str | Path | None = None, check: bool = True) -> LoadedScenario:
    """Load and validate a scenario file (the paper's by default)."""
    file = Path(path) if path is not None else default_scenario_path()
    reasons: dict[str, str] = {}
    try:
        scenario = build(Scenario, load_yaml(file), "", reasons)
    except ConfigError as err:
        raise ConfigError(f"{file}: {err}") from err
    loaded = LoadedScenario(scenario, load_parameter_set(scenario.parameter_set), file, reasons)
    if check:
        loaded.check_feasible()
    return loaded


def with_overrides(base: LoadedScenario, values: dict[str, Any]) -> LoadedScenario:
    """``base`` with dotted settings replaced (``{"mass_step.value": 0.0}``), fully revalidated."""
    merged = flatten(base.scenario)
    unknown = sorted(set(values) - set(merged))
    if unknown:
        raise ConfigError(f"unknown scenario setting(s): {', '.join(unknown)}")
    merged.update(values)
    scenario = build(Scenario, unflatten(merged), "", {})
    parameters = base.parameters
    if scenario.parameter_set != base.scenario.parameter_set:
        parameters = load_parameter_set(scenario.parameter_set)
    loaded = LoadedScenario(scenario, parameters, base.path, base.reasons)
    loaded.check_feasible()
    return loaded
