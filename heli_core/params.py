"""Physical parameters of the 3-DOF helicopter, loaded from data files with provenance.

Only measured or configured quantities are stored; everything derived from them (motor mass,
inertias, stops in rad, actuation authority) is computed, so it cannot go stale; the hover
voltage is the model's (``heli_core.model.Rig.hover_volts``).
Model and sources: ``docs/model.md`` and MODEL_NOTES §3.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path

from heli_core.config import ConfigError, build, load_yaml, require


def hover_volts(gravity_moment_n_m: float, thrust_per_volt_n_per_v: float, arm_body_m: float,
                elevation_rad: float = 0.0) -> float:
    """Voltage per motor holding the arm at ``elevation_rad`` with zero roll.

    The elevation row of eq. (1) at rest: G_theta = g((2m + m_d) La - m_w Lw) cos(theta)
    = 2 Kf La cos(0) V, with ``gravity_moment_n_m`` = g((2m + m_d) La - m_w Lw).
    """
    return (gravity_moment_n_m * math.cos(elevation_rad)
            / (2.0 * thrust_per_volt_n_per_v * arm_body_m))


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
    elevation_rest_deg: float = -27.5  # lower elevation stop: the body rests on the table here
    elevation_upper_stop_deg: float = 36.0  # upper elevation stop
    roll_stop_deg: float = 32.0  # roll stops at +-this

    def __post_init__(self) -> None:
        for name in ("thrust_per_volt_n_per_v", "body_mass_kg", "counterweight_mass_kg",
                     "arm_body_m", "arm_counterweight_m", "arm_motor_m", "gravity_m_s2"):
            value = getattr(self, name)
            require(isinstance(value, float | int) and math.isfinite(value) and value > 0.0,
                    f"{name} must be a finite number > 0, got {value!r}")
        require(math.isfinite(self.elevation_rest_deg) and -90.0 < self.elevation_rest_deg < 0.0,
                f"elevation_rest_deg must lie in (-90, 0), got {self.elevation_rest_deg!r}")
        require(math.isfinite(self.elevation_upper_stop_deg)
                and 0.0 < self.elevation_upper_stop_deg < 90.0,
                "elevation_upper_stop_deg must lie in (0, 90), "
                f"got {self.elevation_upper_stop_deg!r}")
        require(math.isfinite(self.roll_stop_deg) and 0.0 < self.roll_stop_deg < 90.0,
                f"roll_stop_deg must lie in (0, 90), got {self.roll_stop_deg!r}")

    @property
    def motor_mass_kg(self) -> float:
        """Mass of one motor assembly, m = m_h / 2 (symmetric motors)."""
        return self.body_mass_kg / 2.0

    @property
    def imbalance_kg_m(self) -> float:
        """Net static moment m_h La - m_w Lw; positive means body-heavy."""
        return (self.body_mass_kg * self.arm_body_m
                - self.counterweight_mass_kg * self.arm_counterweight_m)

    @property
    def stops_rad(self) -> tuple[tuple[float, float, float], tuple[float, float, float]]:
        """(lower, upper) limits of q = [theta, phi, psi] in rad; travel has none (slip ring)."""
        th_lo, th_hi = math.radians(self.elevation_rest_deg), math.radians(
            self.elevation_upper_stop_deg)
        roll = math.radians(self.roll_stop_deg)
        return (th_lo, -roll, -math.inf), (th_hi, roll, math.inf)

    def rest_problem(self) -> str | None:
        """Why this rig would not rest on its table with the motors off (None: it does).

        The body must be heavier than its counterweight (m_h La > m_w Lw): then gravity turns
        the arm down at every elevation inside the stops and, at 0 V, it falls onto the table.
        """
        if self.imbalance_kg_m > 0.0:
            return None
        return (f"does not rest on its table with the motors off: it is counterweight-heavy "
                f"(m_h La - m_w Lw = {self.imbalance_kg_m:+.4f} kg m), so at 0 V the body "
                f"lifts off the table (hover voltage {self.hover_volts:+.2f} V per motor)")

    @property
    def hover_volts(self) -> float:
        """Voltage per motor holding the level arm, no disturbance mass (``hover_volts``)."""
        return hover_volts(self.gravity_m_s2 * self.imbalance_kg_m,
                           self.thrust_per_volt_n_per_v, self.arm_body_m)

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
class RigFriction:
    """Friction a parameter set carries (an identified one does): heli_core.model.Friction's.

    A scenario that uses such a set takes its friction from it (heli_core.scenario): the
    friction was measured on that rig. Kept apart from Friction because the model imports us.
    """

    viscous_n_m_s_per_rad: tuple[float, float, float]
    coulomb_n_m: tuple[float, float, float]
    coulomb_velocity_scale_rad_s: float


# Bounds of the actuator options: a motor lag of a second, a dead band of the whole 5 V
# saturation or a thrust curve that doubles its slope within 1 V describe no rig's motors.
MAX_LAG_S = 1.0
MAX_DEAD_BAND_V = 5.0
MAX_CURVATURE_PER_V = 0.5


@dataclass(frozen=True)
class RigActuator:
    """Each motor between its command and its thrust (issue 32): new physics, off by default.

    The paper's model turns a command V into the thrust Kf V at once (eq. 1); a real motor
    does not. Three options of a rig, each zero in ``paper`` and ``paper_calibrated``:
    - ``dead_band_volts`` d: small commands give no thrust (brushes and bearings' static
      friction hold the rotor): v = sign(V) max(|V| - d, 0);
    - ``thrust_curvature_per_v`` c: thrust grows faster than the voltage (a propeller's
      thrust goes with the square of its speed): thrust volts u = v + c v |v| (monotone);
    - ``lag_time_constant_s`` tau: the rotor's inertia makes the thrust lag its static value
      u by a first-order lag, tau F' = Kf u - F.
    The plant applies the thrust Kf a, ``a`` the lagged thrust volts (heli_core.kernels.
    step_actuated); with every option zero a = V exactly and the plant is the paper's.
    """

    lag_time_constant_s: float = 0.0
    dead_band_volts: float = 0.0
    thrust_curvature_per_v: float = 0.0

    def __post_init__(self) -> None:
        for name, top in (("lag_time_constant_s", MAX_LAG_S), ("dead_band_volts", MAX_DEAD_BAND_V),
                          ("thrust_curvature_per_v", MAX_CURVATURE_PER_V)):
            value = getattr(self, name)
            require(isinstance(value, float | int) and math.isfinite(value)
                    and 0.0 <= value <= top,
                    f"actuator.{name} must be a number in [0, {top:g}], got {value!r}")

    @property
    def ideal(self) -> bool:
        """The paper's actuator: thrust Kf V at once (every option zero)."""
        return (self.lag_time_constant_s == 0.0 and self.dead_band_volts == 0.0
                and self.thrust_curvature_per_v == 0.0)

    def thrust_volts(self, volts: float) -> float:
        """The static thrust volts u of a held command V (dead band, then the curve)."""
        v = max(abs(volts) - self.dead_band_volts, 0.0)
        return math.copysign(v + self.thrust_curvature_per_v * v * v, volts)

    def command_volts(self, thrust_volts: float) -> float:
        """The held command whose static thrust volts are ``thrust_volts`` (the inverse)."""
        u, c = abs(thrust_volts), self.thrust_curvature_per_v
        v = u if c == 0.0 else (math.sqrt(1.0 + 4.0 * c * u) - 1.0) / (2.0 * c)
        return math.copysign(v + self.dead_band_volts, thrust_volts) if u > 0.0 else 0.0

    def slope(self, volts: float) -> float:
        """dU/dV of the static curve at a command beyond the dead band (1 for the paper's)."""
        v = max(abs(volts) - self.dead_band_volts, 0.0)
        return 1.0 + 2.0 * self.thrust_curvature_per_v * v if v > 0.0 else 0.0

    def as_array(self) -> tuple[float, float, float]:
        """(tau, d, c): the compiled step's constants (heli_core.kernels.step_actuated)."""
        return (float(self.lag_time_constant_s), float(self.dead_band_volts),
                float(self.thrust_curvature_per_v))


IDEAL_ACTUATOR = RigActuator()


@dataclass(frozen=True)
class RigEncoders:
    """What the rig's encoders read (issue 32): each joint's angle in whole counts.

    The paper's model measures the angles exactly; a real rig's encoders quantise them
    (Quanser states 4096 counts/rev for elevation and pitch, 8192 for travel). The
    controllers see the quantised angles, and at 0.088 deg a count the NNPD's elevation
    error grows by a third (examples/rig_driver: 0.30 to 0.40 deg), so a set of a real rig
    says its resolution (heli-sil identify reads it off the bags' angle lattice).
    """

    counts_per_rev: tuple[float, float, float]  # [theta, phi, psi]; 0: read exactly

    def __post_init__(self) -> None:
        require(len(self.counts_per_rev) == 3 and all(
            isinstance(c, float | int) and math.isfinite(c) and (c == 0 or 16 <= c <= 1e8)
            for c in self.counts_per_rev),
            f"encoders.counts_per_rev must be 3 counts, each 0 (exact) or in [16, 1e8], got "
            f"{self.counts_per_rev!r}")


@dataclass(frozen=True)
class RigDisturbance:
    """The rig's own disturbance (issue 32): what its residuals say acts on each axis.

    An identified set carries it (heli-sil identify: the equation error's level per axis);
    a scenario draws it instead of its own reading with ``disturbance.source: rig``.
    """

    std_n_m: tuple[float, float, float]  # per axis [theta, phi, psi], per sample

    def __post_init__(self) -> None:
        require(len(self.std_n_m) == 3 and all(
            isinstance(v, float | int) and math.isfinite(v) and 0.0 <= v <= 10.0
            for v in self.std_n_m),
            f"disturbance.std_n_m must be 3 numbers in [0, 10] N m, got {self.std_n_m!r}")


@dataclass(frozen=True)
class ParameterSet:
    """A named parameter set with the source of each value."""

    name: str
    description: str
    params: HeliParams
    sources: dict[str, str] = field(default_factory=dict)
    friction: RigFriction | None = None
    actuator: RigActuator = IDEAL_ACTUATOR
    disturbance: RigDisturbance | None = None
    encoders: RigEncoders | None = None


@dataclass(frozen=True)
class _ParameterFile:
    name: str
    description: str
    values: HeliParams
    friction: RigFriction | None = None
    actuator: RigActuator | None = None
    disturbance: RigDisturbance | None = None
    encoders: RigEncoders | None = None


def builtin_parameter_sets() -> list[str]:
    """Names of the parameter sets shipped with the project."""
    folder = resources.files("heli_core") / "data" / "params"
    return sorted(p.name.removesuffix(".yaml") for p in folder.iterdir()
                  if p.name.endswith(".yaml"))


def load_parameter_set(name_or_path: str | Path) -> ParameterSet:
    """Load a shipped set by name (e.g. ``quanser_body_heavy``) or any file by path.

    A set that breaks a physical rule (``rest_problem``) is refused with the rule named.
    """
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
    missing = [f"values.{k}" for k in MEASURED if f"values.{k}" not in notes]
    if missing:
        raise ConfigError(f"{path}: every measured value needs a source; none for {missing}")
    if data.actuator is not None:
        unsourced = [f"actuator.{k}" for k in ACTUATOR_FIELDS  # an option left at 0 is off
                     if getattr(data.actuator, k) != 0.0 and f"actuator.{k}" not in notes]
        if unsourced:
            raise ConfigError(f"{path}: every actuator option needs its source or physical "
                              f"reason; none for {unsourced}")
    problem = data.values.rest_problem()
    if problem is not None:
        raise ConfigError(f"{path}: parameter set {data.name!r} refused (rule: rests on its "
                          f"table at 0 V): {problem}")
    for section, leaf in (("disturbance", "std_n_m"), ("encoders", "counts_per_rev")):
        if getattr(data, section) is not None and f"{section}.{leaf}" not in notes:
            raise ConfigError(f"{path}: the rig's {section}.{leaf} needs its source")
    return ParameterSet(data.name, data.description, data.values, notes, data.friction,
                        data.actuator or IDEAL_ACTUATOR, data.disturbance, data.encoders)


# Values a parameter file must give, each with its source.
MEASURED = ("thrust_per_volt_n_per_v", "body_mass_kg", "counterweight_mass_kg", "arm_body_m",
            "arm_counterweight_m", "arm_motor_m", "elevation_rest_deg",
            "elevation_upper_stop_deg", "roll_stop_deg")
ACTUATOR_FIELDS = ("lag_time_constant_s", "dead_band_volts", "thrust_curvature_per_v")
