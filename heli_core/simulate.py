"""Closed loop without ROS: plant, reference and one controller stepped in one process.

The sample loop is the same one the ROS graph runs in lockstep: at sample k the plant's
angles q_k and the reference at t_k go to the controller, whose command is held over
[t_k, t_k + T]. Randomness: ``SeedSequence(seed)`` spawns one stream for the plant's
disturbance and one for the controller's initial weights (heli_core.seeding). Controllers are
laws by name (heli_core.law): no branch on the kind here.
"""

from __future__ import annotations

import csv
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from heli_core.design import Design, design
from heli_core.excitation import ExcitationReference
from heli_core.law import Controller, Reference, make_law
from heli_core.metrics import mean_absolute_error_deg
from heli_core.plant import Plant, draw_disturbance
from heli_core.reference import CircleReference
from heli_core.scenario import LoadedScenario
from heli_core.seeding import rng_streams

Array = NDArray[np.float64]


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


def simulate(loaded: LoadedScenario, kind: str, seed: int | None = None,
             duration_s: float | None = None, gains: Design | None = None) -> Trajectory:
    """Run the closed loop of the law ``kind`` for ``duration_s`` (the scenario's default)."""
    s = loaded.scenario
    seed = s.seed if seed is None else seed
    n = s.samples_in(duration_s)
    gains = design(loaded) if gains is None else gains
    plant_rng, controller_rng = rng_streams(seed)
    plant = Plant(loaded.plant_config(), np.deg2rad(s.initial_posture_deg), plant_rng)
    controller = Controller(make_law(kind, gains, s), plant.angles_rad, controller_rng)
    times = np.arange(n, dtype=np.float64) * s.sample_time_s
    ref_pos, ref_vel, ref_acc = loaded.reference().sample(times)
    angles = np.empty((n, 3))
    volts = np.empty((n, 2))
    nn_volts = np.zeros(n)
    for k in range(n):
        angles[k] = plant.angles_rad
        command = controller.step(angles[k], Reference(ref_pos[k], ref_vel[k], ref_acc[k]),
                                  s.sample_time_s)
        volts[k] = plant.step(command)
        nn_volts[k] = 0.5 * controller.nn_volts
    return Trajectory(times, angles, ref_pos, volts, nn_volts)


def simulate_batch(loaded: LoadedScenario, kind: str, seeds: list[int],
                   duration_s: float | None = None, gains: Design | None = None,
                   references: Sequence[CircleReference | ExcitationReference] | None = None
                   ) -> Array:
    """(theta, psi) MAE in degrees of one run per seed, all runs stepped together (B, 2).

    Run b equals ``simulate(loaded, kind, seeds[b])`` up to floating-point rounding: the same
    law, plant and reference over arrays of runs; each run's disturbance is drawn from its
    own generator (drawn for the whole run at once, which is the same stream).
    ``references`` gives run b its own reference (the calibration study's circles); by
    default every run follows the scenario's.
    """
    s = loaded.scenario
    n = s.samples_in(duration_s)
    gains = design(loaded) if gains is None else gains
    cfg = loaded.plant_config()
    streams = [rng_streams(seed) for seed in seeds]
    disturbance = np.stack([draw_disturbance(cfg, plant_rng, (n,)) for plant_rng, _ in streams],
                           axis=1)  # (n, B, 3)
    q0 = np.broadcast_to(np.deg2rad(s.initial_posture_deg), (len(seeds), 3))
    plant = Plant(cfg, q0, streams[0][0])  # the draws above replace its generator's
    controller = Controller(make_law(kind, gains, s), plant.angles_rad,
                            [c for _, c in streams])
    times = np.arange(n, dtype=np.float64) * s.sample_time_s
    if references is None:
        ref_pos, ref_vel, ref_acc = loaded.reference().sample(times)
    else:
        if len(references) != len(seeds):
            raise ValueError(f"{len(references)} references for {len(seeds)} runs")
        ref_pos, ref_vel, ref_acc = (np.stack(parts, axis=1) for parts in zip(
            *(r.sample(times) for r in references), strict=True))  # (n, B, 2) each
    abs_error = np.zeros((len(seeds), 2))
    shape = (len(seeds), 2)
    for k in range(n):
        angles = plant.angles_rad
        abs_error += np.abs(ref_pos[k] - angles[:, [0, 2]])
        ref = Reference(np.broadcast_to(ref_pos[k], shape), np.broadcast_to(ref_vel[k], shape),
                        np.broadcast_to(ref_acc[k], shape))
        plant.step(controller.step(angles, ref, s.sample_time_s), disturbance[k])
    return np.asarray(np.rad2deg(abs_error / n))
