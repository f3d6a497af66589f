"""The simulated helicopter as a sampled system: what the plant node and batch runs step.

Per sample k: the controller's command is saturated and held (zero-order hold) over
[t_k, t_k + T]; the disturbance tau_d,k is drawn once per sample and held too; the model is
integrated with ``substeps`` RK4 steps; the elevation stop is enforced after each sub-step.
The disturbance mass is added at the mass-step time. Randomness comes only from the
``numpy.random.Generator`` passed in.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from heli_core.config import require
from heli_core.integrate import rk4_step
from heli_core.model import Friction, Rig, accelerations
from heli_core.params import HeliParams

Array = NDArray[np.float64]


@dataclass(frozen=True)
class PlantConfig:
    """Everything the plant needs besides its state and random generator."""

    params: HeliParams
    friction: Friction
    saturation_volts: float
    sample_time_s: float
    substeps: int
    disturbance_std_n_m: float  # per axis, per sample; 0 disables tau_d
    disturbance_bound_n_m: float  # Property 2: |tau_d,i| <= bound (draws are clipped)
    mass_step_time_s: float
    mass_step_added_kg: float  # at point C; 0 means no step
    elevation_stop: bool = True

    def __post_init__(self) -> None:
        require(self.saturation_volts > 0.0, "saturation_volts must be > 0")
        require(self.sample_time_s > 0.0, "sample_time_s must be > 0")
        require(self.substeps >= 1, f"substeps must be >= 1, got {self.substeps}")
        require(self.disturbance_std_n_m >= 0.0, "disturbance std must be >= 0")
        require(self.disturbance_bound_n_m >= 0.0, "disturbance bound must be >= 0")
        require(self.mass_step_added_kg >= 0.0, "mass_step_added_kg must be >= 0")

    def mass_step_active(self, time_s: float) -> bool:
        """Whether the disturbance mass sits on the body at ``time_s`` (from its time on)."""
        # half a sample of tolerance: k * T in floating point must not miss the step time
        return time_s >= self.mass_step_time_s - 0.5 * self.sample_time_s / self.substeps

    @property
    def elevation_stop_rad(self) -> float:
        """Lower elevation stop (the table)."""
        return float(np.deg2rad(self.params.elevation_rest_deg))


def saturate(volts: Array, limit_volts: float) -> Array:
    """Clip motor commands to +-limit."""
    return np.clip(volts, -limit_volts, limit_volts)


def draw_disturbance(cfg: PlantConfig, rng: np.random.Generator, shape: tuple[int, ...] = ()
                     ) -> Array:
    """tau_d for one sample: N(0, std^2) per axis, clipped to the bound (paper Property 2)."""
    draw = rng.standard_normal(shape + (3,)) * cfg.disturbance_std_n_m
    return np.clip(draw, -cfg.disturbance_bound_n_m, cfg.disturbance_bound_n_m)


def step_state(cfg: PlantConfig, rig: Rig, x: Array, volts_applied: Array,
               disturbance_n_m: Array) -> Array:
    """Advance x = [q, q'] (..., 6) by one sample with held inputs."""
    def f(xx: Array) -> Array:
        q, dq = xx[..., :3], xx[..., 3:]
        ddq = accelerations(rig, cfg.friction, q, dq, volts_applied, disturbance_n_m)
        return np.concatenate([dq, ddq], axis=-1)

    h = cfg.sample_time_s / cfg.substeps
    stop = cfg.elevation_stop_rad
    for _ in range(cfg.substeps):
        x = rk4_step(f, x, h)
        if cfg.elevation_stop:
            # Inelastic stop: the body cannot pass through the table.
            below = x[..., 0] < stop
            if np.any(below):
                x = x.copy()
                x[..., 0] = np.where(below, stop, x[..., 0])
                x[..., 3] = np.where(below, np.maximum(x[..., 3], 0.0), x[..., 3])
    return x


class Plant:
    """Sampled plant with its own simulated clock: ``step(volts)`` advances one sample."""

    def __init__(self, cfg: PlantConfig, q0_rad: Array, rng: np.random.Generator) -> None:
        self.cfg = cfg
        self.rng = rng
        self.step_index = 0
        q0 = np.asarray(q0_rad, dtype=float)
        self.x = np.concatenate([q0, np.zeros_like(q0)], axis=-1)
        self._rig_before = Rig.from_params(cfg.params)
        self._rig_after = Rig.from_params(cfg.params, cfg.mass_step_added_kg)

    @property
    def time_s(self) -> float:
        """Simulated time of the current state."""
        return self.step_index * self.cfg.sample_time_s

    @property
    def angles_rad(self) -> Array:
        """What the encoders measure: q (..., 3)."""
        return np.asarray(self.x[..., :3].copy())

    def step(self, volts_cmd: Array) -> Array:
        """Apply a command over one sample; returns the saturated volts actually applied."""
        applied = saturate(np.asarray(volts_cmd, dtype=float), self.cfg.saturation_volts)
        tau_d = draw_disturbance(self.cfg, self.rng, self.x.shape[:-1])
        rig = self._rig_after if self.cfg.mass_step_active(self.time_s) else self._rig_before
        self.x = step_state(self.cfg, rig, self.x, applied, tau_d)
        self.step_index += 1
        return applied
