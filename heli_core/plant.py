"""The simulated helicopter as a sampled system: what the plant node and batch runs step.

Per sample k: the controller's command is saturated and held (zero-order hold) over
[t_k, t_k + T]; the disturbance tau_d,k is drawn once per sample and held too; the model is
integrated with ``substeps`` RK4 steps, each stopping at the mechanical stops' contacts
(``heli_core.stops``: inelastic impacts through M, resting contact). The disturbance mass is
added at the mass-step time. Randomness comes only from the ``numpy.random.Generator`` passed
in. A state that is not finite or lies beyond a stop is never returned: ``PlantFault``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from heli_core import actuator, kernels
from heli_core.config import require
from heli_core.errors import HeliSilError
from heli_core.model import Friction, Rig
from heli_core.params import IDEAL_ACTUATOR, HeliParams, RigActuator
from heli_core.stops import Stops, substep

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
    actuator: RigActuator = IDEAL_ACTUATOR  # the motors (the rig's option; the paper's: ideal)
    # each axis's share of the std and the bound: a rig's own disturbance (issue 32)
    disturbance_axis_weights: tuple[float, float, float] = (1.0, 1.0, 1.0)
    # what the encoders read: whole counts per revolution of each joint, 0 exact (the paper's)
    encoder_counts_per_rev: tuple[float, float, float] = (0.0, 0.0, 0.0)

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
    def stops(self) -> Stops:
        """The mechanical stops of the rig."""
        return Stops.of(self.params)

    def rig_at(self, time_s: float) -> Rig:
        """The rig's constants at ``time_s``: with the disturbance mass from the step on."""
        return Rig.from_params(self.params, self.mass_step_added_kg
                               if self.mass_step_active(time_s) else 0.0)


def saturate(volts: Array, limit_volts: float) -> Array:
    """Clip motor commands to +-limit."""
    return np.clip(volts, -limit_volts, limit_volts)


def draw_disturbance(cfg: PlantConfig, rng: np.random.Generator, shape: tuple[int, ...] = ()
                     ) -> Array:
    """tau_d for one sample: N(0, std^2) per axis, clipped to the bound (paper Property 2)."""
    w = np.asarray(cfg.disturbance_axis_weights)  # (1, 1, 1) but for a rig's own: exact
    draw = rng.standard_normal(shape + (3,)) * cfg.disturbance_std_n_m * w
    return np.asarray(np.clip(draw, -cfg.disturbance_bound_n_m * w, cfg.disturbance_bound_n_m * w))


class PlantFault(HeliSilError, RuntimeError):
    """The plant would produce a non-finite state or one beyond its stops; it stops there."""

    def __init__(self, time_s: float, state: Array, reason: str) -> None:
        self.time_s, self.state, self.reason = time_s, np.asarray(state), reason
        super().__init__(f"plant fault at t = {time_s:.2f} s: {reason}")


def step_state(cfg: PlantConfig, rig: Rig, x: Array, volts_applied: Array,
               disturbance_n_m: Array, stops: Stops | None = None) -> Array:
    """Advance x = [q, q'] (..., 6) by one sample with held inputs and the stops.

    The one plant step (compiled: heli_core.kernels): Plant and the batch runner come
    through here; the benchmark's solve_ivp baseline shares its physics.
    """
    stops = cfg.stops if stops is None else stops
    return substep(rig, cfg.friction, x, volts_applied, disturbance_n_m,
                   cfg.sample_time_s / cfg.substeps, stops, cfg.substeps)


def step_actuated_state(cfg: PlantConfig, rig: Rig, x: Array, thrust_volts: Array,
                        volts_applied: Array, disturbance_n_m: Array,
                        stops: Stops | None = None) -> tuple[Array, Array]:
    """``step_state`` with the rig's actuator: (x, thrust volts) (..., 6) and (..., 2) after.

    ``thrust_volts`` is each motor's lagged thrust / Kf at the sample's start
    (heli_core.actuator). The plant's own actuated step, for the identification's windows.
    """
    stops = cfg.stops if stops is None else stops
    shape = np.shape(x)
    flat = np.array(np.asarray(x, dtype=float).reshape(-1, 6))
    n = len(flat)

    def rows(v: Array, width: int) -> Array:  # writable contiguous (n, width) for Numba
        return np.array(np.broadcast_to(np.asarray(v, float), shape[:-1] + (width,))
                        .reshape(n, width))
    a, u, d = rows(thrust_volts, 2), rows(volts_applied, 2), rows(disturbance_n_m, 3)
    actuator.step_actuated(kernels.constants(rig, cfg.friction),
                           np.array(cfg.actuator.as_array()), stops.lower, stops.upper, flat, a,
                           u, d, cfg.sample_time_s / cfg.substeps, cfg.substeps)
    return flat.reshape(shape), a.reshape(shape[:-1] + (2,))


def check_state(x: Array, stops: Stops, time_s: float) -> None:
    """Raise PlantFault unless every state in ``x`` (..., 6) is finite and inside the stops."""
    flat = np.ascontiguousarray(np.asarray(x, dtype=float).reshape(-1, 6))
    run, kind = kernels.first_bad(flat, stops.lower, stops.upper, 1e-9)
    if run < 0:
        return
    state, where = flat[run], f" (run {run} of the batch)" if np.ndim(x) > 1 else ""
    what = "non-finite state" if kind == 1 else "state beyond the stops"
    raise PlantFault(time_s, state, f"{what}{where}: q = {state[:3].tolist()} rad, "
                     f"q' = {state[3:].tolist()} rad/s")


DRAW_BLOCK = 1000  # samples of tau_d drawn at once (the same stream as one draw per sample)


class Plant:
    """Sampled plant with its own simulated clock: ``step(volts)`` advances one sample."""

    def __init__(self, cfg: PlantConfig, q0_rad: Array, rng: np.random.Generator) -> None:
        self.cfg = cfg
        self.rng = rng
        self.step_index = 0
        q0 = np.asarray(q0_rad, dtype=float)
        self.x = np.concatenate([q0, np.zeros_like(q0)], axis=-1)
        self._stops = cfg.stops
        # the compiled step's constants before and after the mass step, built once
        self._consts = tuple(kernels.constants(Rig.from_params(cfg.params, m), cfg.friction)
                             for m in (0.0, cfg.mass_step_added_kg))
        # each motor's thrust / Kf (heli_core.actuator): none at rest, the motors off
        self.thrust_volts = np.zeros(self.x.shape[:-1] + (2,))
        self._act = None if cfg.actuator.ideal else np.array(cfg.actuator.as_array())
        counts = np.asarray(cfg.encoder_counts_per_rev, dtype=float)
        self._count_rad = (None if not np.any(counts > 0) else
                           np.where(counts > 0, 2.0 * np.pi / np.where(counts > 0, counts, 1.0),
                                    0.0))
        self._count_step = (None if self._count_rad is None else
                            np.where(self._count_rad > 0.0, self._count_rad, 1.0))
        self._draws = np.empty((0,) + self.x.shape[:-1] + (3,))
        self._next_draw = 0
        check_state(self.x, self._stops, 0.0)

    @property
    def time_s(self) -> float:
        """Simulated time of the current state."""
        return self.step_index * self.cfg.sample_time_s

    @property
    def on_lower_stop(self) -> bool:
        """At rest on the table (the lower elevation stop); a batch: every run."""
        return bool(np.all(self.x[..., 0] == self._stops.lower_rad[0])
                    and np.all(self.x[..., 3] == 0.0))

    @property
    def angles_rad(self) -> Array:
        """What the encoders measure: q (..., 3), in whole counts where the rig says so."""
        q = np.asarray(self.x[..., :3].copy())
        if self._count_rad is None:
            return q
        counted = np.round(q / self._count_step) * self._count_step
        return np.asarray(np.where(self._count_rad > 0.0, counted, q))

    def _disturbance(self) -> Array:
        """Tau_d of the sample, from a block drawn ahead (``DRAW_BLOCK`` samples at a time)."""
        if self._next_draw >= len(self._draws):
            self._draws = draw_disturbance(self.cfg, self.rng,
                                           (DRAW_BLOCK,) + self.x.shape[:-1])
            self._next_draw = 0
        self._next_draw += 1
        return np.asarray(self._draws[self._next_draw - 1])

    def step(self, volts_cmd: Array, disturbance_n_m: Array | None = None) -> Array:
        """Apply a command over one sample; returns the saturated volts actually applied.

        ``disturbance_n_m`` (..., 3) replaces this sample's draw from the plant's generator
        (a batch of runs draws each run's stream itself). PlantFault leaves the state as it
        was before the step.
        """
        cfg = self.cfg
        applied = saturate(np.asarray(volts_cmd, dtype=float), cfg.saturation_volts)
        tau_d = self._disturbance() if disturbance_n_m is None else disturbance_n_m
        c = self._consts[1] if cfg.mass_step_active(self.time_s) else self._consts[0]
        x_rows = np.array(self.x, dtype=float).reshape(-1, 6)
        n = len(x_rows)
        u = np.array(np.broadcast_to(applied, self.x.shape[:-1] + (2,)), dtype=float)
        d = np.array(np.broadcast_to(tau_d, self.x.shape[:-1] + (3,)), dtype=float)
        h = cfg.sample_time_s / cfg.substeps
        if self._act is None:  # the paper's actuator: thrust Kf V at once
            kernels.step(c, self._stops.lower, self._stops.upper, x_rows, u.reshape(n, 2),
                         d.reshape(n, 3), h, cfg.substeps)
            a_rows = u.reshape(n, 2)
        else:
            a_rows = np.array(self.thrust_volts, dtype=float).reshape(n, 2)
            actuator.step_actuated(c, self._act, self._stops.lower, self._stops.upper, x_rows,
                                   a_rows, u.reshape(n, 2), d.reshape(n, 3), h, cfg.substeps)
        x = x_rows.reshape(self.x.shape)
        check_state(x, self._stops, self.time_s + cfg.sample_time_s)
        self.x = x
        self.thrust_volts = a_rows.reshape(self.thrust_volts.shape)
        self.step_index += 1
        return applied
