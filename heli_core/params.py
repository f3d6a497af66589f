"""Physical parameters of the 3-DOF helicopter, loaded from data files with provenance.

Only measured or configured quantities are stored; everything derived from them (motor mass,
inertias, hover voltage, actuation authority) is computed, so it cannot go stale.
Model and sources: ``docs/model.md`` and MODEL_NOTES §3.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path

from heli_core.config import ConfigError, build, load_yaml, require


@dataclass(frozen=True)
class HeliParams:
    """Constants of the point-mass model (MODEL_NOTES §2-3). SI units, angles in degrees."""

    thrust_per_volt_n_per_v: float  # Kf
    body_mass_kg: float  # m_h, both motor assemblies together
    counterweight_mass_kg: float  # m_w
    arm_body_m: float  # La, elevation pivot to the rotor bar (point C)
    arm_counterweight_m: float  # Lw, elevation pivot to the counterweight
    arm_motor_m: float  # Lh, roll axis to each motor
    gravity_m_s2: float = 9.81
    elevation_rest_deg: float = -27.5  # the arm rests on the table here (lower stop)

    def __post_init__(self) -> None:
        for name in ("thrust_per_volt_n_per_v", "body_mass_kg", "counterweight_mass_kg",
                     "arm_body_m", "arm_counterweight_m", "arm_motor_m", "gravity_m_s2"):
            value = getattr(self, name)
            require(isinstance(value, float | int) and math.isfinite(value) and value > 0.0,
                    f"{name} must be a finite number > 0, got {value!r}")
        require(math.isfinite(self.elevation_rest_deg) and -90.0 < self.elevation_rest_deg < 0.0,
                f"elevation_rest_deg must lie in (-90, 0), got {self.elevation_rest_deg!r}")

    @property
    def motor_mass_kg(self) -> float:
        """Mass of one motor assembly, m = m_h / 2 (symmetric motors)."""
        return self.body_mass_kg / 2.0

    @property
    def imbalance_kg_m(self) -> float:
        """Net static moment m_h La - m_w Lw; positive means body-heavy."""
        return (self.body_mass_kg * self.arm_body_m
                - self.counterweight_mass_kg * self.arm_counterweight_m)

    def hover_volts(self, added_mass_at_body_kg: float = 0.0) -> float:
        """Voltage per motor holding the arm level: g(m_h La - m_w Lw + m_d La) / (2 Kf La)."""
        moment = self.imbalance_kg_m + added_mass_at_body_kg * self.arm_body_m
        return self.gravity_m_s2 * moment / (2.0 * self.thrust_per_volt_n_per_v * self.arm_body_m)

    def authority_n_m(self, saturation_volts: float) -> float:
        """Largest elevation torque of both motors at saturation, 2 V_sat Kf La."""
        return 2.0 * saturation_volts * self.thrust_per_volt_n_per_v * self.arm_body_m

    @property
    def inertias_kg_m2(self) -> tuple[float, float, float]:
        """Point-mass inertias (elevation, roll, travel) at the level trim (MODEL_NOTES §2)."""
        m, la, lh = self.motor_mass_kg, self.arm_body_m, self.arm_motor_m
        jw = self.counterweight_mass_kg * self.arm_counterweight_m**2
        return (jw + 2 * m * la**2, 2 * m * lh**2, jw + 2 * m * (la**2 + lh**2))


@dataclass(frozen=True)
class ParameterSet:
    """A named parameter set with the source of each value."""

    name: str
    description: str
    params: HeliParams
    sources: dict[str, str] = field(default_factory=dict)


@dataclass(frozen=True)
class _ParameterFile:
    name: str
    description: str
    values: HeliParams


def builtin_parameter_sets() -> list[str]:
    """Names of the parameter sets shipped with the project."""
    folder = resources.files("heli_core") / "data" / "params"
    return sorted(p.name.removesuffix(".yaml") for p in folder.iterdir()
                  if p.name.endswith(".yaml"))


def load_parameter_set(name_or_path: str | Path) -> ParameterSet:
    """Load a shipped set by name (e.g. ``quanser_2007``) or any file by path."""
    path = Path(name_or_path)
    if path.suffix != ".yaml":
        if str(name_or_path) not in builtin_parameter_sets():
            raise ConfigError(f"unknown parameter set {name_or_path!r}; "
                              f"shipped sets: {', '.join(builtin_parameter_sets())}")
        path = Path(str(resources.files("heli_core") / "data" / "params" / f"{name_or_path}.yaml"))
    notes: dict[str, str] = {}
    try:
        data = build(_ParameterFile, load_yaml(path), "", notes)
    except ConfigError as err:
        raise ConfigError(f"{path}: {err}") from err
    missing = [f"values.{k}" for k in ("thrust_per_volt_n_per_v", "body_mass_kg",
               "counterweight_mass_kg", "arm_body_m", "arm_counterweight_m", "arm_motor_m")
               if f"values.{k}" not in notes]
    if missing:
        raise ConfigError(f"{path}: every measured value needs a source; none for {missing}")
    return ParameterSet(data.name, data.description, data.values, notes)
