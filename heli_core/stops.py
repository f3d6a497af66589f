"""Mechanical stops: inelastic impacts through the mass matrix, resting contact, events.

The elevation has a lower stop (the table) and an upper one, the roll one each way, the travel
none (slip ring). Limits come from the parameter set (``HeliParams.stops_rad``).

Impact. A joint i that reaches its stop while moving into it stops in an inelastic impact: an
impulse along that coordinate only, e_i Lambda, changes the momentum M q' so that q_i' = 0:

    q'+ = q'- - M^-1 e_i q_i'- / (M^-1)_ii     (several joints at once: the block of M^-1)

Since M13 and M23 are not zero, the other rates change too (an elevation impact with roll or
travel rates moves both). The kinetic energy lost is (q_i'-)^2 / (2 (M^-1)_ii) >= 0.

Contact. While a joint rests on its stop and the free motion would push it further in, it is
held: q_i'' = 0, with the contact torque of ``model.locked_accelerations``; it lifts off as
soon as that torque would have to pull. Which joints impact and which are held is the
(two-joint) linear complementarity problem, solved by trying the subsets in turn.

Events. Within a sub-step the integrator stops where a free joint reaches its stop (located on
the cubic Hermite interpolant of the step, refined by bisection), the impact is applied there
and the rest of the sub-step is integrated with the joint held. Positions are therefore never
clamped by more than the event-location error, so the stop cannot add energy.

The arithmetic is compiled (heli_core.kernels: ``substep``, ``impact``, ``resolve_impacts``,
``held_joints``); this module gives it shapes, names and the rig's constants.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from heli_core import kernels
from heli_core.kernels import AT_REST_RAD_S, AT_STOP_RAD
from heli_core.model import NO_FRICTION, Friction, Rig
from heli_core.params import HeliParams

Array = NDArray[np.float64]
Mask = NDArray[np.bool_]
__all__ = ["AT_REST_RAD_S", "AT_STOP_RAD", "Stops", "held_joints", "impact", "resolve_impacts",
           "substep"]


@dataclass(frozen=True)
class Stops:
    """Joint limits of q = [theta, phi, psi] in rad (infinite where there is no stop)."""

    lower_rad: tuple[float, float, float]
    upper_rad: tuple[float, float, float]

    @classmethod
    def of(cls, p: HeliParams) -> Stops:
        """The stops of a parameter set."""
        lower, upper = p.stops_rad
        return cls(lower, upper)

    def __post_init__(self) -> None:
        # the arrays every sub-step compares against, built once (frozen: no stale copy)
        object.__setattr__(self, "lower", np.asarray(self.lower_rad, dtype=float))
        object.__setattr__(self, "upper", np.asarray(self.upper_rad, dtype=float))

    lower: Array = field(init=False, repr=False, compare=False)  # lower_rad as an array
    upper: Array = field(init=False, repr=False, compare=False)  # upper_rad as an array

    def outside(self, q: Array, tolerance_rad: float = 1e-9) -> Mask:
        """Which coordinates lie beyond a stop by more than ``tolerance_rad`` (..., 3)."""
        return np.asarray((q < self.lower - tolerance_rad) | (q > self.upper + tolerance_rad))


def _states(q: Array, dq: Array) -> Array:
    q, dq = np.broadcast_arrays(np.asarray(q, float), np.asarray(dq, float))
    return np.ascontiguousarray(np.concatenate([q, dq], axis=-1).reshape(-1, 6))


def impact(rig: Rig, q: Array, dq: Array, joints: Mask) -> tuple[Array, Array]:
    """(q'+, impulse) of an inelastic impact that stops the ``joints`` (mask (..., 3)).

    q'+ = q'- - M^-1 J^T (J M^-1 J^T)^-1 J q'-, J the rows e_i of the stopped joints; the
    impulse is e_i Lambda_i with Lambda = -(J M^-1 J^T)^-1 J q'-. Where no joint is masked,
    q' is returned unchanged.
    """
    c, x = kernels.constants(rig, NO_FRICTION), _states(q, dq)
    mask = np.broadcast_to(joints, np.shape(q)).reshape(-1, 3)
    out, imp = np.empty((len(x), 3)), np.zeros((len(x), 3))
    for i in range(len(x)):
        lam = np.empty(2)
        kernels.impact(c, x[i], bool(mask[i, 0]), bool(mask[i, 1]), out[i], lam)
        imp[i, :2] = lam
    return out.reshape(np.shape(dq)), imp.reshape(np.shape(dq))


def resolve_impacts(rig: Rig, q: Array, dq: Array, stops: Stops) -> Array:
    """Q' after every impact due at q: joints on a stop and moving into it (the LCP)."""
    c, x = kernels.constants(rig, NO_FRICTION), _states(q, dq)
    for row in x:
        kernels.resolve_impacts(c, stops.lower, stops.upper, row)
    return x[:, 3:].reshape(np.shape(dq))


def held_joints(rig: Rig, friction: Friction, q: Array, dq: Array, volts: Array,
                disturbance_n_m: Array | None, stops: Stops) -> Mask:
    """Joints at rest on a stop that the stop has to hold (the resting-contact LCP)."""
    c, x = kernels.constants(rig, friction), _states(q, dq)
    u = np.broadcast_to(np.asarray(volts, float), (len(x), 2))
    d = np.zeros((len(x), 3)) if disturbance_n_m is None else np.broadcast_to(
        np.asarray(disturbance_n_m, float), (len(x), 3))
    held = np.zeros((len(x), 3), dtype=bool)
    for i in range(len(x)):
        held[i, :2] = kernels.held_joints(c, stops.lower, stops.upper, x[i], u[i], d[i])
    return held.reshape(np.shape(q))


def substep(rig: Rig, friction: Friction, x: Array, volts: Array,
            disturbance_n_m: Array | None, h_s: float, stops: Stops, substeps: int = 1
            ) -> Array:
    """Advance x = [q, q'] (..., 6) by ``substeps`` sub-steps of ``h_s`` with held inputs.

    Each sub-step stops at each contact (heli_core.kernels.substep).
    """
    shape = np.shape(x)
    flat = np.array(np.asarray(x, dtype=float).reshape(-1, 6))
    n = len(flat)
    # writable contiguous copies: a read-only view is another type to Numba (a recompile)
    u = np.array(np.broadcast_to(np.asarray(volts, float), shape[:-1] + (2,)).reshape(n, 2))
    d = np.zeros((n, 3)) if disturbance_n_m is None else np.array(
        np.broadcast_to(np.asarray(disturbance_n_m, float), shape[:-1] + (3,)).reshape(n, 3))
    kernels.step(kernels.constants(rig, friction), stops.lower, stops.upper, flat, u, d, h_s,
                 substeps)
    return flat.reshape(shape)
