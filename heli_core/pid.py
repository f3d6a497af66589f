"""The LQR-based PID of paper §4 (Quanser's controller, MODEL_NOTES §4).

u = u_trim - K (x_hat - x_ref), with x_hat built from the measured angles, rates from the
filtered derivative, and the clamped integrals of the elevation and travel errors. This is a
PID on elevation and travel with rate feedback on roll. Rates of the reference are fed in
x_ref when ``feed_reference_rates`` is set (a tracking LQR), else x_ref holds only positions.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from heli_core.config import require
from heli_core.filters import DerivativeFilter, DerivativeState, derivative_step
from heli_core.law import LawOutput, Reference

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

    @property
    def integrator_limit_rad_s(self) -> Array:
        """Anti-windup clamp: the integral whose term alone reaches saturation (per integral)."""
        gain = np.max(np.abs(self.k[:, 6:8]), axis=0)
        return np.where(gain > 0.0, self.saturation_volts / np.maximum(gain, 1e-300), np.inf)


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


def _error(g: PidGains, angles_rad: Array, rates: Array, ref_pos: Array, ref_vel: Array
           ) -> Array:
    """x_hat - x_ref over the first six internal states (..., 6); rates fed when configured."""
    ff = 1.0 if g.feed_reference_rates else 0.0
    return np.concatenate([
        angles_rad[..., 0:1] - ref_pos[..., 0:1],
        angles_rad[..., 1:2],
        angles_rad[..., 2:3] - ref_pos[..., 1:2],
        rates[..., 0:1] - ff * ref_vel[..., 0:1],
        rates[..., 1:2],
        rates[..., 2:3] - ff * ref_vel[..., 1:2],
    ], axis=-1)


def pid_step(g: PidGains, s: PidState, angles_rad: Array, ref_pos: Array, ref_vel: Array,
             dt_s: float) -> tuple[PidState, Array]:
    """One sample: measured [theta, phi, psi] and reference [theta, psi] (pos, vel) -> volts."""
    rates_state, rates = derivative_step(g.derivative, s.rates, angles_rad)
    err = np.concatenate([_error(g, angles_rad, rates, ref_pos, ref_vel), s.integrals_rad_s],
                         axis=-1)
    volts = g.trim_volts - np.einsum("ij,...j->...i", g.k, err)
    volts = np.clip(volts, -g.saturation_volts, g.saturation_volts)
    position_error = np.stack([err[..., 0], err[..., 2]], axis=-1)
    limit = g.integrator_limit_rad_s
    integrals = np.clip(s.integrals_rad_s + dt_s * position_error, -limit, limit)
    return PidState(rates_state, integrals), volts


def pid_bumpless_state(g: PidGains, s: PidState, angles_rad: Array, ref_pos: Array,
                       ref_vel: Array, volts_now: Array) -> PidState:
    """State from which ``pid_step(g, state, angles_rad, ...)`` gives ``volts_now``.

    Bumpless transfer by back-calculation: the two integrals are chosen so that the law's
    output for the measurement it is about to answer equals ``volts_now`` (K's integral
    columns form an invertible 2x2 block), then clamped to the anti-windup limits. The rate
    filter, which has followed the earlier measurements, is kept.
    """
    _, rates = derivative_step(g.derivative, s.rates, angles_rad)  # what the step will see
    err6 = _error(g, np.asarray(angles_rad, float), rates, np.asarray(ref_pos, float),
                  np.asarray(ref_vel, float))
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
