"""The scenario's settings, one frozen dataclass per section of its file (heli_core.scenario).

Split from heli_core.scenario, which loads, checks and derives from them; these are only the
shapes and their own checks. heli_core.scenario re-exports every name.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass, field

import numpy as np

from heli_core.controller_settings import GainMapping, NnpdSettings, PidSettings
from heli_core.reference import ReferenceStart

__all__ = ["GainMapping", "NnpdSettings", "PidSettings", "ReferenceStart"]  # re-exported


class DisturbanceSource(enum.Enum):
    """Whose disturbance a run draws (issue 32)."""

    SCENARIO = "scenario"  # the scenario's reading of the paper's tau_d, the same on every rig
    RIG = "rig"  # the parameter set's own, per axis (an identified set carries it)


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


class ReferenceKind(enum.Enum):
    """What the reference node publishes."""

    CIRCLE = "circle"  # the paper's circle for point C (heli_core.reference)
    EXCITATION = "excitation"  # the identification experiment (heli_core.excitation)


@dataclass(frozen=True)
class ExcitationSettings:
    """The identification experiment's knobs (heli_core.excitation gives each one's reason)."""

    multisine_s: float = 40.0
    elevation_accel_rad_s2: float = 0.012
    travel_accel_rad_s2: float = 0.012
    travel_sweep_deg: float = 30.0
    step_deg: float = 14.0  # depth of the elevation pulses (a step down and back up)


@dataclass(frozen=True)
class ReferenceSettings:
    """The circle for point C (an ellipse in angles when the two radii differ).

    With ``start`` at_start the circle begins at q_i: ``center_*`` and ``lead_in_s`` are not
    used (the centre is q_i + (R_theta, 0), there is no blend).
    """

    radius_pitch_deg: float
    radius_yaw_deg: float
    period_s: float
    center_pitch_deg: float
    center_yaw_deg: float
    lead_in_s: float
    direction: int = 1
    start: ReferenceStart = ReferenceStart.BLEND
    kind: ReferenceKind = ReferenceKind.CIRCLE
    excitation: ExcitationSettings = field(default_factory=ExcitationSettings)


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
    source: DisturbanceSource = DisturbanceSource.SCENARIO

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
