"""The LQR-based PID of paper §4 (Quanser's controller, MODEL_NOTES §4).

u = u_trim - K (x_hat - x_ref), with x_hat built from the measured angles, rates from the
scenario's rate estimate (heli_core.filters), and the clamped integrals of the elevation and
travel errors. This is a PID on elevation and travel with rate feedback on roll. Rates of
the reference are fed in x_ref when ``feed_reference_rates`` is set (a tracking LQR), else
x_ref holds only positions.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numba import njit
from numpy.typing import NDArray

from heli_core.config import require
from heli_core.controller_settings import PidSettings
from heli_core.filters import DerivativeFilter, DerivativeState, derivative_step, filter_sample
from heli_core.signals import LawOutput, Reference

Array = NDArray[np.float64]


@dataclass(frozen=True)
class PidGains:
    """Gains and settings of the LQR-based PID."""

    k: Array  # (2, 8) LQR gain, internal state order
    trim_volts: Array  # (2,)
    derivative: DerivativeFilter
    saturation_volts: float
    feed_reference_rates: bool = True

    def __post_init__(self) -> None:
        require(np.shape(self.k) == (2, 8), f"K must be 2x8, got shape {np.shape(self.k)}")
        require(bool(np.all(np.isfinite(self.k))), "K must be finite")
        require(np.shape(self.trim_volts) == (2,), "trim_volts must have 2 entries")
        require(self.saturation_volts > 0.0, "saturation_volts must be > 0")
        object.__setattr__(self, "k", np.ascontiguousarray(self.k, dtype=float))
        object.__setattr__(self, "trim_volts", np.ascontiguousarray(self.trim_volts,
                                                                    dtype=float))
        object.__setattr__(self, "kernel_parameters", np.array(
            [self.saturation_volts, 1.0 if self.feed_reference_rates else 0.0]))
        gain = np.max(np.abs(self.k[:, 6:8]), axis=0)  # derived once: the gains are frozen
        object.__setattr__(self, "_limit", np.where(
            gain > 0.0, self.saturation_volts / np.maximum(gain, 1e-300), np.inf))

    kernel_parameters: Array = field(init=False, repr=False, compare=False)  # for _step
    _limit: Array = field(init=False, repr=False, compare=False)

    @classmethod
    def of_design(cls, k: Array, trim_volts: Array, settings: PidSettings, sample_time_s: float,
                  saturation_volts: float) -> PidGains:
        """The PID of an LQR gain with a scenario's rate estimate (heli_core.design)."""
        return cls(k=k, trim_volts=trim_volts, derivative=DerivativeFilter(
            settings.derivative_cutoff_rad_s, sample_time_s, settings.rate_estimate,
            settings.derivative_damping), saturation_volts=saturation_volts,
            feed_reference_rates=settings.feed_reference_rates)

    @property
    def integrator_limit_rad_s(self) -> Array:
        """Anti-windup clamp: the integral whose term alone reaches saturation (per integral)."""
        return self._limit


@dataclass(frozen=True)
class PidState:
    """Controller state: the rate filter and the two integrals (rad s)."""

    rates: DerivativeState
    integrals_rad_s: Array  # (..., 2): int(theta - theta_r), int(psi - psi_r)

    @classmethod
    def initial(cls, first_angles_rad: Array) -> PidState:
        """State before the first sample: rates at rest, integrals empty."""
        angles = np.asarray(first_angles_rad, dtype=float)
        return cls(DerivativeState.at_rest(angles), np.zeros(angles.shape[:-1] + (2,)))


@njit(cache=True)
def _error(ff: float, angles: Array, rates: Array, rp: Array, rv: Array, out: Array) -> None:
    """x_hat - x_ref over the first six internal states into out (6,); rates fed when ff."""
    out[0] = angles[0] - rp[0]
    out[1] = angles[1]
    out[2] = angles[2] - rp[1]
    out[3] = rates[0] - ff * rv[0]
    out[4] = rates[1]
    out[5] = rates[2] - ff * rv[1]


@njit(cache=True)
def _step(k: Array, trim: Array, limit: Array, prm: Array, fc: Array, angles: Array,
          rp: Array, rv: Array, memory: Array, integrals: Array, dt: float,
          volts: Array) -> None:
    """One sample of B runs, state updated in place: u = u_trim - K (x_hat - x_ref).

    prm: saturation, feed-forward of the reference rates (1 or 0); fc: the rate estimate's
    coefficients, memory (B, 4, 3) its state (heli_core.filters).
    """
    err, rates = np.empty(6), np.empty(3)
    for b in range(angles.shape[0]):
        for i in range(3):
            rates[i] = filter_sample(fc, memory[b], angles[b, i], i)
        _error(prm[1], angles[b], rates, rp[b], rv[b], err)
        for j in range(2):
            u = trim[j] - k[j, 6] * integrals[b, 0] - k[j, 7] * integrals[b, 1]
            for i in range(6):
                u -= k[j, i] * err[i]
            volts[b, j] = min(max(u, -prm[0]), prm[0])
        integrals[b, 0] = min(max(integrals[b, 0] + dt * err[0], -limit[0]), limit[0])
        integrals[b, 1] = min(max(integrals[b, 1] + dt * err[2], -limit[1]), limit[1])


def _batch(a: Array, width: int) -> Array:
    """A writable contiguous float64 copy shaped (B, width)."""
    return np.array(a, dtype=float).reshape(-1, width)


def pid_step(g: PidGains, s: PidState, angles_rad: Array, ref_pos: Array, ref_vel: Array,
             dt_s: float) -> tuple[PidState, Array]:
    """One sample: measured [theta, phi, psi] and reference [theta, psi] (pos, vel) -> volts.

    Shapes (..., 3) and (..., 2); the compiled _step does the arithmetic, one run at a time.
    """
    batch = np.shape(angles_rad)[:-1]
    angles = _batch(angles_rad, 3)
    n = len(angles)
    rp, rv = (_batch(a, 2) if np.size(a) == 2 * n else
              np.array(np.broadcast_to(np.asarray(a, float).reshape(-1, 2), (n, 2)))
              for a in (ref_pos, ref_vel))
    memory = s.rates.stacked(3)
    integrals, volts = _batch(np.broadcast_to(s.integrals_rad_s, (n, 2)), 2), np.empty((n, 2))
    _step(g.k, g.trim_volts, g.integrator_limit_rad_s, g.kernel_parameters,
          g.derivative.coefficients, angles, rp, rv, memory, integrals, dt_s, volts)
    return (PidState(DerivativeState.from_stacked(memory, batch),
                     integrals.reshape(batch + (2,))), volts.reshape(batch + (2,)))


def pid_bumpless_state(g: PidGains, s: PidState, angles_rad: Array, ref_pos: Array,
                       ref_vel: Array, volts_now: Array) -> PidState:
    """State from which ``pid_step(g, state, angles_rad, ...)`` gives ``volts_now``.

    Bumpless transfer by back-calculation: the two integrals are chosen so that the law's
    output for the measurement it is about to answer equals ``volts_now`` (K's integral
    columns form an invertible 2x2 block), then clamped to the anti-windup limits. The rate
    filter, which has followed the earlier measurements, is kept.
    """
    _, rates = derivative_step(g.derivative, s.rates, angles_rad)  # what the step will see
    err6 = np.empty(6)
    _error(g.kernel_parameters[1], np.asarray(angles_rad, float), np.asarray(rates, float),
           np.asarray(ref_pos, float), np.asarray(ref_vel, float), err6)
    rhs = g.trim_volts - g.k[:, :6] @ err6 - np.asarray(volts_now, dtype=float)
    integrals = np.linalg.solve(g.k[:, 6:8], rhs)
    limit = g.integrator_limit_rad_s
    return PidState(s.rates, np.clip(integrals, -limit, limit))


@dataclass(frozen=True)
class PidLaw:
    """The LQR-based PID as a ControlLaw (heli_core.law)."""

    gains: PidGains

    def initial(self, first_angles_rad: Array, rng: Any) -> PidState:
        """Rates at rest, integrals empty (the PID draws nothing at random)."""
        return PidState.initial(first_angles_rad)

    def observe(self, state: PidState, angles_rad: Array) -> PidState:
        """Keep the rate filter warm; the integrals wait."""
        rates, _ = derivative_step(self.gains.derivative, state.rates, angles_rad)
        return PidState(rates, state.integrals_rad_s)

    def take_over(self, state: PidState, angles_rad: Array, ref: Reference, volts_now: Array
                  ) -> PidState:
        """Integrals back-calculated so the output continues ``volts_now``."""
        return pid_bumpless_state(self.gains, state, angles_rad, ref.pos, ref.vel, volts_now)

    def step(self, state: PidState, angles_rad: Array, ref: Reference, dt_s: float
             ) -> tuple[PidState, LawOutput]:
        """pid_step as a law."""
        new, volts = pid_step(self.gains, state, angles_rad, ref.pos, ref.vel, dt_s)
        return new, LawOutput(volts, np.zeros(np.shape(volts)[:-1]))

    def diagnostics(self, state: PidState) -> dict[str, str]:
        """The integrals, which carry the trim's error."""
        return {"integral_theta_rad_s": f"{float(np.ravel(state.integrals_rad_s)[0]):.4f}",
                "integral_psi_rad_s": f"{float(np.ravel(state.integrals_rad_s)[1]):.4f}"}
