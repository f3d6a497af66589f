"""Closed loop without ROS: plant, reference and one controller stepped in one process.

The sample loop is the same one the ROS graph runs in lockstep: at sample k the plant's
angles q_k and the reference at t_k go to the controller, whose command is held over
[t_k, t_k + T]. Randomness: ``SeedSequence(seed)`` spawns one stream for the plant's
disturbance and one for the controller's initial weights (``rng_streams``).
"""

from __future__ import annotations

import csv
import enum
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from heli_core.design import Design, design
from heli_core.filters import derivative_step
from heli_core.metrics import mean_absolute_error_deg
from heli_core.nnpd import N_INPUTS, NnpdState, nnpd_bumpless_state, nnpd_step
from heli_core.pid import PidState, pid_bumpless_state, pid_step
from heli_core.plant import Plant, check_state, draw_disturbance, saturate, step_state
from heli_core.reference import CircleReference
from heli_core.scenario import LoadedScenario

Array = NDArray[np.float64]


class ControllerKind(enum.Enum):
    """The two controllers of the paper."""

    PID = "pid"
    NNPD = "nnpd"


def rng_streams(seed: int) -> tuple[np.random.Generator, np.random.Generator]:
    """(plant disturbance, controller initialisation) generators from one seed."""
    plant_seq, controller_seq = np.random.SeedSequence(seed).spawn(2)
    return np.random.default_rng(plant_seq), np.random.default_rng(controller_seq)


class Controller:
    """One controller's law with its state, stepping once per sample (used by nodes too)."""

    def __init__(self, kind: ControllerKind, gains: Design, sample_time_s: float,
                 first_angles_rad: Array, rng: np.random.Generator | list[np.random.Generator],
                 initial_input_weight_scale: float = 0.0) -> None:
        """``first_angles_rad`` (3,) or (B, 3); for a batch, one generator per run."""
        self.kind = kind
        self.design = gains
        self.dt_s = sample_time_s
        self.nn_volts: Array = np.zeros(np.shape(first_angles_rad)[:-1])
        if kind is ControllerKind.PID:
            self.pid_state = PidState.initial(first_angles_rad)
        else:
            g = gains.nnpd
            v0 = None
            if initial_input_weight_scale > 0.0:
                s, shape = initial_input_weight_scale, (N_INPUTS, g.n_hidden)
                v0 = (np.stack([r.uniform(-s, s, shape) for r in rng]) if isinstance(rng, list)
                      else rng.uniform(-s, s, shape))
            self.nnpd_state = NnpdState.initial(g, first_angles_rad, v0)

    def observe(self, angles_rad: Array) -> None:
        """Follow the measurements without acting.

        An inactive controller keeps its rate estimate warm, so it takes over without a
        derivative kick.
        """
        if self.kind is ControllerKind.PID:
            rates, _ = derivative_step(self.design.pid.derivative, self.pid_state.rates,
                                       angles_rad)
            self.pid_state = PidState(rates, self.pid_state.integrals_rad_s)
        else:
            rates, _ = derivative_step(self.design.nnpd.derivative, self.nnpd_state.rates,
                                       angles_rad)
            self.nnpd_state = NnpdState(rates, self.nnpd_state.w, self.nnpd_state.v)

    def take_over(self, angles_rad: Array, ref_pos: Array, ref_vel: Array, ref_acc: Array,
                  volts_now: Array | None) -> None:
        """Prepare to act from the live state.

        The PID aligns its integrals so its output continues ``volts_now``; the NNPD aligns
        its NN output bias so its sum voltage does (bumpless transfer, both by
        back-calculation).
        """
        if volts_now is None:
            return
        if self.kind is ControllerKind.PID:
            self.pid_state = pid_bumpless_state(self.design.pid, self.pid_state, angles_rad,
                                                ref_pos, ref_vel, volts_now)
        else:
            self.nnpd_state = nnpd_bumpless_state(self.design.nnpd, self.nnpd_state,
                                                  angles_rad, ref_pos, ref_vel, ref_acc,
                                                  volts_now)

    def step(self, angles_rad: Array, ref_pos: Array, ref_vel: Array, ref_acc: Array) -> Array:
        """Command [V_front, V_rear] answering the measured angles."""
        if self.kind is ControllerKind.PID:
            self.pid_state, volts = pid_step(self.design.pid, self.pid_state, angles_rad,
                                             ref_pos, ref_vel, self.dt_s)
            return volts
        self.nnpd_state, out = nnpd_step(self.design.nnpd, self.nnpd_state, angles_rad,
                                         ref_pos, ref_vel, ref_acc, self.dt_s)
        self.nn_volts = out.nn_volts
        return out.volts


@dataclass(frozen=True)
class Trajectory:
    """One run, sampled at t_k: angles q_k, reference at t_k and the command answering q_k."""

    time_s: Array  # (N,)
    angles_rad: Array  # (N, 3) [theta, phi, psi]
    reference_rad: Array  # (N, 2) [theta_r, psi_r]
    volts: Array  # (N, 2) applied [V_front, V_rear]
    nn_volts: Array  # (N,) NN part of each motor's command, T_bar^+ f_hat / 2 (0 for the PID)

    def mae_deg(self) -> tuple[float, float]:
        """(theta, psi) MAE of eq. (45) in degrees."""
        mae = mean_absolute_error_deg(self.reference_rad,
                                      self.angles_rad[:, [0, 2]])
        return float(mae[0]), float(mae[1])

    def write_csv(self, path: Path) -> None:
        """Columns: time, angles, references (rad), volts, NN volts."""
        path.parent.mkdir(parents=True, exist_ok=True)
        with path.open("w", newline="", encoding="utf-8") as fh:
            w = csv.writer(fh)
            w.writerow(["time_s", "theta_rad", "phi_rad", "psi_rad", "theta_ref_rad",
                        "psi_ref_rad", "v_front_volts", "v_rear_volts",
                        "nn_volts_per_motor"])
            for k in range(len(self.time_s)):
                w.writerow([f"{self.time_s[k]:.6f}", *(repr(float(v)) for v in self.angles_rad[k]),
                            *(repr(float(v)) for v in self.reference_rad[k]),
                            *(repr(float(v)) for v in self.volts[k]),
                            repr(float(self.nn_volts[k]))])


def simulate(loaded: LoadedScenario, kind: ControllerKind, seed: int | None = None,
             duration_s: float | None = None, gains: Design | None = None) -> Trajectory:
    """Run the closed loop for ``duration_s`` (the scenario's by default)."""
    s = loaded.scenario
    seed = s.seed if seed is None else seed
    n = int(round((s.duration_s if duration_s is None else duration_s) / s.sample_time_s))
    gains = design(loaded) if gains is None else gains
    plant_rng, controller_rng = rng_streams(seed)
    plant = Plant(loaded.plant_config(), np.deg2rad(s.initial_posture_deg), plant_rng)
    controller = Controller(kind, gains, s.sample_time_s, plant.angles_rad, controller_rng,
                            s.nnpd.initial_input_weight_scale)
    ref = loaded.reference()
    times = np.arange(n, dtype=np.float64) * s.sample_time_s
    ref_pos, ref_vel, ref_acc = ref.sample(times)
    angles = np.empty((n, 3))
    volts = np.empty((n, 2))
    nn_volts = np.zeros(n)
    for k in range(n):
        angles[k] = plant.angles_rad
        command = controller.step(angles[k], ref_pos[k], ref_vel[k], ref_acc[k])
        volts[k] = plant.step(command)
        nn_volts[k] = 0.5 * controller.nn_volts
    return Trajectory(times, angles, ref_pos, volts, nn_volts)


def run_seeds(seed: int, n_runs: int) -> list[int]:
    """One integer seed per Monte Carlo run, spawned from ``seed`` (SeedSequence.spawn).

    Run i of a Monte Carlo is the single run ``simulate(..., seed=run_seeds(S, N)[i])``, so a
    run can be repeated alone, in-process or through the graph.
    """
    children = np.random.SeedSequence(seed).spawn(n_runs)
    return [int(child.generate_state(1)[0]) for child in children]


def simulate_batch(loaded: LoadedScenario, kind: ControllerKind, seeds: list[int],
                   duration_s: float | None = None, gains: Design | None = None,
                   references: list[CircleReference] | None = None) -> Array:
    """(theta, psi) MAE in degrees of one run per seed, all runs stepped together (B, 2).

    Run b equals ``simulate(loaded, kind, seeds[b])`` up to floating-point rounding: the same
    laws, plant step and reference over arrays of runs; each run's disturbance is drawn from
    its own generator (drawn for the whole run at once, which is the same stream).
    ``references`` gives run b its own reference (the calibration study's circles); by
    default every run follows the scenario's.
    """
    s = loaded.scenario
    n = int(round((s.duration_s if duration_s is None else duration_s) / s.sample_time_s))
    gains = design(loaded) if gains is None else gains
    cfg = loaded.plant_config()
    streams = [rng_streams(seed) for seed in seeds]
    disturbance = np.stack([draw_disturbance(cfg, plant_rng, (n,)) for plant_rng, _ in streams],
                           axis=1)  # (n, B, 3)
    q0 = np.broadcast_to(np.deg2rad(s.initial_posture_deg), (len(seeds), 3))
    x = np.concatenate([q0, np.zeros_like(q0)], axis=-1)
    controller = Controller(kind, gains, s.sample_time_s, x[:, :3].copy(),
                            [c for _, c in streams], s.nnpd.initial_input_weight_scale)
    times = np.arange(n, dtype=np.float64) * s.sample_time_s
    if references is None:
        ref_pos, ref_vel, ref_acc = loaded.reference().sample(times)
    else:
        if len(references) != len(seeds):
            raise ValueError(f"{len(references)} references for {len(seeds)} runs")
        ref_pos, ref_vel, ref_acc = (np.stack(parts, axis=1) for parts in zip(
            *(r.sample(times) for r in references), strict=True))  # (n, B, 2) each
    rigs = loaded.rigs()
    stops = cfg.stops
    abs_error = np.zeros((len(seeds), 2))
    for k in range(n):
        angles = x[:, :3]
        abs_error += np.abs(ref_pos[k] - angles[:, [0, 2]])
        shape = angles.shape[:-1] + (2,)
        command = controller.step(angles, np.broadcast_to(ref_pos[k], shape),
                                  np.broadcast_to(ref_vel[k], shape),
                                  np.broadcast_to(ref_acc[k], shape))
        rig = rigs[1] if cfg.mass_step_active(k * s.sample_time_s) else rigs[0]
        x = step_state(cfg, rig, x, saturate(command, cfg.saturation_volts), disturbance[k],
                       stops)
        check_state(x, stops, (k + 1) * s.sample_time_s)
    return np.asarray(np.rad2deg(abs_error / n))
