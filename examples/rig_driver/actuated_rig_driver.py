"""A rig driver whose rig is not the project's model: a dress rehearsal for ``heli-sil validate``.

It takes the plant node's place in a graph (``heli-sil run|excite|validate --plant-cmd``) as a
real rig's driver would: it publishes /clock, /joint_states (encoder angles, quantised at the
resolution Quanser states for this rig: 4096 counts/rev for elevation and pitch, 8192 for
travel) and /diagnostics with standard messages, answers /voltages in lockstep (lockstep only:
a missing answer holds the last command, and after the plant's ``command_timeout_s`` it applies
0 V), writes the run's summary for the orchestrator that started it, and exits after its last
sample (and a linger, so that the recorder takes the last states).

Its rig is its own (``--truth FILE``), and so is its structure: the rigid body of
``heli_core`` (eq. (1), the stops, the scenario's mass step and disturbance) driven by motors
that the project's model does not have. The model's thrust is ``F = Kf V`` at once; here,
per motor, the rotor speed, in volts-equivalent ``w``, lags its command through a dead band,
and the thrust is curved in it:

    tau dw/dt = dz(V) - w,     dz(V) = sign(V) max(|V| - dead_band, 0),
    F = Kf (w + c w |w|),

with ``V`` the command saturated at the run's ``saturation_volts``, ``tau`` the rotor's lag
(``lag_time_constant_s``), ``c`` the curvature (``thrust_curvature_per_v``). The lag is on the
rotor speed, before the curve: not a lag on the thrust. The body is integrated at 1 kHz
(``heli_core.kernels.step``, 10 sub-steps of 1 ms per 10 ms sample); across each sub-step the
command is held, so ``w`` is advanced exactly (``w <- dz + (w - dz) e^(-h/tau)``) and the
kernel is given the sub-step's mean thrust over Kf, ``mean(w + c w|w|)``, as its volts (the
integral of the exponential and of its square, split where ``w`` changes sign).

The truth file is a parameter set (``heli_core/data/params`` format: ``values``, optionally
``friction``; without one, the run's friction) plus the driver's own ``motors:`` section and,
optionally, ``disturbance_std_n_m: [theta, phi, psi]`` (default: the run's scenario
disturbance, drawn as the plant draws it from the run's seed, so the same seed gives the same
draws). A truth that does not rest on its table with the motors off, or cannot hover inside
the saturation, is refused at start (exit 2). ``lighter.yaml`` and ``heavier.yaml`` beside it
are two such rigs (README.md there).
"""

import argparse
import math
import os
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.node import Node
from rclpy.utilities import remove_ros_args
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState

from heli_core import kernels
from heli_core.config import ConfigError, build, load_yaml, require
from heli_core.model import Friction, Rig
from heli_core.params import MEASURED, HeliParams, RigFriction
from heli_core.plant import draw_disturbance, saturate
from heli_core.scenario import LoadedScenario
from heli_core.seeding import rng_streams
from heli_core.stops import Stops
from heli_sil.contract import cdr
from heli_sil.contract import graph as g
from heli_sil.contract.plant_settings import SETTINGS
from heli_sil.contract.run_summary import SUMMARY_FILE_ENV, RunSummary, write_summary_file
from heli_sil.ros import common as ros
from heli_sil.ros.scenario_parameters import ScenarioParameters

COUNTS_PER_REV = np.array([4096.0, 4096.0, 8192.0])  # elevation, pitch (roll), travel
SUBSTEPS = 10  # 1 kHz inside a 100 Hz sample
STATUS = f"{g.PLANT.name}: plant"  # the plant's DiagnosticStatus name (the orchestrator reads it)
HOVER_LIMIT_VOLTS = 4.0  # a shipped truth hovers below this, before and after the mass step
# the plant's settings this driver honours, with the plant's defaults
DRIVER_SETTINGS = {k: SETTINGS[k] for k in ("command_timeout_s", "lockstep_wait_s",
                                            "startup_timeout_s", "linger_s",
                                            "min_clock_subscribers", "min_command_publishers")}


@dataclass(frozen=True)
class Motors:
    """The driver's motors (module docstring): rotor lag, dead band, thrust curvature."""

    lag_time_constant_s: float  # tau of the rotor speed
    dead_band_volts: float  # |V| below this turns no rotor
    thrust_curvature_per_v: float  # c in F = Kf (w + c w|w|)

    def __post_init__(self) -> None:
        require(math.isfinite(self.lag_time_constant_s) and self.lag_time_constant_s > 0,
                f"motors.lag_time_constant_s must be > 0, got {self.lag_time_constant_s!r}")
        require(0.0 <= self.dead_band_volts < 5.0,
                f"motors.dead_band_volts must lie in [0, 5), got {self.dead_band_volts!r}")
        require(0.0 <= self.thrust_curvature_per_v <= 1.0, "motors.thrust_curvature_per_v "
                f"must lie in [0, 1], got {self.thrust_curvature_per_v!r}")


@dataclass(frozen=True)
class TruthFile:
    """A truth file's shape (config.build checks it: unknown keys, types, sources)."""

    name: str
    description: str
    values: HeliParams
    motors: Motors
    friction: RigFriction | None = None
    disturbance_std_n_m: tuple[float, float, float] | None = None


def load_truth(path: Path) -> TruthFile:
    """The truth file at ``path``, every measured value with its source (ConfigError)."""
    notes: dict[str, str] = {}
    try:
        truth = build(TruthFile, load_yaml(path), "", notes)
    except ConfigError as err:
        raise ConfigError(f"{path}: {err}") from err
    missing = [f"values.{k}" for k in MEASURED if f"values.{k}" not in notes]
    if missing:
        raise ConfigError(f"{path}: every measured value needs a source; none for {missing}")
    if truth.disturbance_std_n_m is not None:
        require(all(s >= 0.0 for s in truth.disturbance_std_n_m),
                f"{path}: disturbance_std_n_m must be >= 0, got {truth.disturbance_std_n_m}")
    return truth


def friction_of(truth: TruthFile, run_friction: Friction) -> Friction:
    """The truth's friction; the run's when the truth has none."""
    f = truth.friction
    return run_friction if f is None else Friction(
        f.viscous_n_m_s_per_rad, f.coulomb_n_m, f.coulomb_velocity_scale_rad_s)


def dead_band(volts: np.ndarray, band_volts: float) -> np.ndarray:
    """dz(V) = sign(V) max(|V| - band, 0): the rotor speed a held command settles at."""
    return np.sign(volts) * np.maximum(np.abs(volts) - band_volts, 0.0)


def _square_integral(a: float, b: float, tau: float, t1: float, t2: float) -> float:
    """Integral over [t1, t2] of (a + b e^(-t/tau))^2."""
    e1, e2 = math.exp(-t1 / tau), math.exp(-t2 / tau)
    return (a * a * (t2 - t1) + 2.0 * a * b * tau * (e1 - e2)
            + 0.5 * b * b * tau * (e1 * e1 - e2 * e2))


def motor_substep(w0: float, target: float, h_s: float, m: Motors) -> tuple[float, float]:
    """(w after h_s, the mean of w + c w|w| over it) for a held target (exact)."""
    tau, c = m.lag_time_constant_s, m.thrust_curvature_per_v
    a, b = target, w0 - target  # w(t) = a + b e^(-t/tau)
    decay = math.exp(-h_s / tau)
    w1 = a + b * decay
    linear = a * h_s + b * tau * (1.0 - decay)
    if w0 * w1 >= 0.0:  # one sign over the sub-step
        sign = math.copysign(1.0, w0 if w0 != 0.0 else w1)
        square = sign * _square_integral(a, b, tau, 0.0, h_s)
    else:  # w crosses zero once, at e^(-t/tau) = -a/b
        t0 = -tau * math.log(-a / b)
        square = (math.copysign(1.0, w0) * _square_integral(a, b, tau, 0.0, t0)
                  + math.copysign(1.0, w1) * _square_integral(a, b, tau, t0, h_s))
    return w1, (linear + c * square) / h_s


def hover_command_volts(truth: TruthFile, added_mass_kg: float = 0.0) -> float:
    """The command per motor that holds the level arm: dz^-1 of the curve's inverse.

    The hover thrust over Kf is the model's hover volts of the true rig; w + c w^2 = u gives
    w = (sqrt(1 + 4 c u) - 1) / (2 c), and the command is w plus the dead band.
    """
    u = Rig.from_params(truth.values, added_mass_kg).hover_volts()
    c = truth.motors.thrust_curvature_per_v
    w = u if c == 0.0 else (math.sqrt(1.0 + 4.0 * c * u) - 1.0) / (2.0 * c)
    return w + truth.motors.dead_band_volts


def truth_rules(truth: TruthFile, loaded: LoadedScenario) -> list[tuple[str, bool, str]]:
    """The truth against the run: (rule, holds, what was found).

    At 0 V it rests on its table (body-heavy, and its elevation Coulomb friction cannot hold
    it in the air), and its hover command lies inside the saturation less the scenario's
    margin, before and after the mass step. A disturbance draw above the weight torque on the
    table is not refused: it lifts the resting body by micro-radians for one sample, and the
    body falls back (the stops are inelastic); the driver integrates that as it comes.
    """
    s, p = loaded.scenario, truth.values
    friction = friction_of(truth, s.friction)
    g0 = Rig.from_params(p).gravity_moment_n_m
    lower, upper = p.stops_rad
    least = g0 * min(math.cos(lower[0]), math.cos(upper[0]))
    problem = p.rest_problem()
    if problem is None and friction.coulomb_n_m[0] >= least:
        problem = (f"its elevation Coulomb friction {friction.coulomb_n_m[0]} N m holds it in "
                   f"the air (gravity {least:.3f} N m)")
    rest = ("rests on its table at 0 V", problem is None, problem or (
        f"body-heavy by {p.imbalance_kg_m:+.4f} kg m: gravity pulls it down with at least "
        f"{least:.3f} N m, its weight torque on the table {g0 * math.cos(lower[0]):.3f} N m"))
    limit = (1.0 - s.hover_margin_fraction) * s.saturation_volts
    hovers = (hover_command_volts(truth), hover_command_volts(truth, loaded.added_mass_kg()))
    hover = ("hover inside the saturation margin", all(0 < v <= limit for v in hovers),
             f"hover command {hovers[0]:+.2f} V before and {hovers[1]:+.2f} V after the mass "
             f"step (limit {limit:.2f} V)")
    return [rest, hover]


def quantise(q: np.ndarray) -> np.ndarray:
    """What the encoders read: the angle in whole counts."""
    step = 2 * math.pi / COUNTS_PER_REV
    return np.round(q / step) * step


class ActuatedRigDriver(Node):
    """The rig of ``truth`` in the plant's place: the sample loop is ``run``."""

    def __init__(self, truth: TruthFile, truth_path: Path) -> None:
        super().__init__(g.PLANT.name)
        loaded = ScenarioParameters(self, g.PLANT.parameters, read_only=g.PLANT.read_only).loaded
        self.p = ros.declare_settings(self, DRIVER_SETTINGS)
        self.min_subscribers = ros.declare_min_subscribers(self)
        self.truth = truth
        broken = [f"{rule}: {text}" for rule, ok, text in truth_rules(truth, loaded) if not ok]
        if broken:  # run_node reports it and exits 2
            raise ConfigError(f"{truth_path}: truth refused: " + "; ".join(broken))
        self.s, self.cfg = loaded.scenario, loaded.plant_config()
        friction = friction_of(self.truth, self.s.friction)
        self.consts = tuple(kernels.constants(Rig.from_params(self.truth.values, m), friction)
                            for m in (0.0, self.cfg.mass_step_added_kg))
        self.stops = Stops.of(self.truth.values)
        self.rng = rng_streams(self.s.seed)[0]  # the plant's stream of this seed
        qos = ros.graph_qos()
        self.state_pub = self.create_publisher(JointState, g.JOINT_STATES, qos)
        self.clock_pub = self.create_publisher(Clock, g.CLOCK, qos)
        self.diag_pub = self.create_publisher(DiagnosticArray, g.DIAGNOSTICS, qos)
        self.commands: dict[int, np.ndarray] = {}
        self.command_sub = self.create_subscription(JointState, g.VOLTAGES, self.on_command,
                                                    qos, raw=True)
        self.encoder = cdr.JointStateEncoder(g.JOINT_NAMES, "position")
        self.counts = {"commands_applied": 0, "missing": 0, "timeout_samples": 0}
        self.get_logger().info(
            f"truth {self.truth.name} ({truth_path}): {self.truth.motors}; hover command "
            f"{hover_command_volts(self.truth):+.3f} V per motor")

    def on_command(self, data: bytes) -> None:
        """Keep a valid /voltages command by the stamp of the state it answers."""
        msg = cdr.decode_joint_state(data)
        volts, _ = g.parse_command(list(msg.name), list(msg.effort))
        if volts is not None:
            self.commands[msg.stamp_ns] = np.array(volts)

    def disturbance(self) -> np.ndarray:
        """The sample's tau_d (1, 3): the plant's draw, or the truth's per-axis stds."""
        std = self.truth.disturbance_std_n_m
        if std is None:
            return draw_disturbance(self.cfg, self.rng).reshape(1, 3)
        sigma = np.asarray(std)
        bound = self.s.disturbance.bound_sigmas * sigma
        return np.clip(self.rng.standard_normal(3) * sigma, -bound, bound).reshape(1, 3)

    def status(self, stamp: int, k: int, x: np.ndarray, timed_out: bool, message: str) -> None:
        """Publish the plant's /diagnostics status (the keys the orchestrator reads)."""
        on_table = bool(x[0, 0] == self.stops.lower[0] and x[0, 3] == 0.0)
        values = {"mode": "lockstep", "simulated_time_s": f"{k * self.s.sample_time_s:.2f}",
                  "states": k, **self.counts, "command_timeout": str(timed_out).lower(),
                  "resting": str(on_table and timed_out).lower(),
                  "on_lower_stop": str(on_table).lower(), "driver": "actuated_rig_driver",
                  "truth": self.truth.name}
        self.diag_pub.publish(ros.diagnostic_array(stamp, STATUS, timed_out, message, values))

    def run(self) -> int:
        """The run's samples in lockstep, its summary, a linger; the exit code."""
        executor = ros.make_executor()
        executor.add_node(self)
        ros.wait_for_matches(self, executor, {
            "/joint_states subscriptions": (self.state_pub, self.min_subscribers),
            "/clock subscriptions": (self.clock_pub, int(self.p["min_clock_subscribers"])),
            "/voltages publishers": (self.command_sub, int(self.p["min_command_publishers"]))},
            float(self.p["startup_timeout_s"]))
        dt, n = self.s.sample_time_s, self.s.n_samples
        h = dt / SUBSTEPS
        timeout_samples = float(self.p["command_timeout_s"]) / dt
        self.get_logger().info(f"graph ready; running {n} samples in lockstep (actuated rig "
                               f"driver, truth {self.truth.name})")
        x = np.zeros((1, 6))
        x[0, :3] = np.deg2rad(self.s.initial_posture_deg)
        w = np.zeros(2)  # rotor speeds, volts-equivalent
        u_eff = np.zeros((1, 2))
        last, last_k, start = np.zeros(2), -1, time.monotonic()
        for k in range(n):
            stamp = int(round(k * dt * 1e9))
            self.state_pub.publish(self.encoder.encode(stamp, quantise(x[0, :3]).tolist()))
            self.clock_pub.publish(cdr.encode_clock(stamp))
            deadline = time.monotonic() + float(self.p["lockstep_wait_s"])
            while stamp not in self.commands and time.monotonic() < deadline:
                executor.spin_once(timeout_sec=0.05)
            if (cmd := self.commands.pop(stamp, None)) is not None:
                last, last_k = cmd, k
                self.counts["commands_applied"] += 1
            else:
                self.counts["missing"] += 1
            for old in [s for s in self.commands if s < stamp]:
                del self.commands[old]
            timed_out = last_k < 0 or k - last_k > timeout_samples
            self.counts["timeout_samples"] += int(timed_out)
            volts = np.zeros(2) if timed_out else saturate(last, self.cfg.saturation_volts)
            target = dead_band(volts, self.truth.motors.dead_band_volts)
            c = self.consts[1] if self.cfg.mass_step_active(k * dt) else self.consts[0]
            d = self.disturbance()
            for _ in range(SUBSTEPS):
                for i in range(2):
                    w[i], u_eff[0, i] = motor_substep(float(w[i]), float(target[i]), h,
                                                      self.truth.motors)
                kernels.step(c, self.stops.lower, self.stops.upper, x, u_eff, d, h, 1)
            if not np.all(np.isfinite(x)):
                self.get_logger().error(f"non-finite state at t = {(k + 1) * dt:.2f} s")
                return 1
            if k % 100 == 0:
                self.status(stamp, k, x, timed_out, "ok" if not timed_out else "command timeout")
        wall = time.monotonic() - start
        self.status(int(round(n * dt * 1e9)), n, x, False, "done")
        summary = RunSummary(states=n, late=0, simulated_s=n * dt, wall_s=wall, **self.counts)
        self.get_logger().info(summary.line() + " (actuated rig driver, 1 kHz, quantised "
                               "encoders)")
        if path := os.environ.get(SUMMARY_FILE_ENV):
            write_summary_file(summary, path)  # for the orchestrator that started us
        # a driver ends its run by exiting: first a linger (until stopped, or linger_s; 1 s
        # at least) so that every reader (the recorder) takes the last states and clocks
        ros.linger(self, executor, max(1.0, float(self.p["linger_s"])))
        return 0


def main() -> int:
    """Console entry: ``--truth FILE``; the ROS arguments go to rclpy."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--truth", type=Path, required=True, metavar="FILE",
                        help="the driver's true rig: a parameter set plus a motors: section")
    args = parser.parse_args(remove_ros_args(sys.argv)[1:])
    try:
        truth = load_truth(args.truth)
    except ConfigError as err:
        print(f"error: {err}", file=sys.stderr, flush=True)
        return 2
    return ros.run_node(lambda: ActuatedRigDriver(truth, args.truth),
                        spin=ActuatedRigDriver.run)  # type: ignore[arg-type]


if __name__ == "__main__":
    sys.exit(main())
