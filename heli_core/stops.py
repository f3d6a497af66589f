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
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from itertools import combinations
from typing import Any

import numpy as np
from numpy.typing import NDArray

from heli_core.integrate import rk4_step
from heli_core.model import Friction, Rig, accelerations, locked_accelerations, mass_matrix
from heli_core.params import HeliParams

Array = NDArray[np.float64]
Mask = NDArray[np.bool_]

AT_STOP_RAD = 1e-12  # a joint this close to its limit is on it (events put it exactly there)
AT_REST_RAD_S = 1e-6  # ... and at rest on it below this rate (a hop of < 1e-12 rad)
STOPPED_JOINTS = (0, 1)  # theta, phi; psi has no stop
MAX_EVENTS_PER_SUBSTEP = 6
_BISECTIONS = 24  # 6e-8 of a sub-step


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


def _side(q: Array, stops: Stops) -> tuple[Mask, Array]:
    """(on a stop, outward direction): +1 on a lower stop, -1 on an upper one, 0 elsewhere."""
    on_lower = np.abs(q - stops.lower) <= AT_STOP_RAD
    on_upper = np.abs(q - stops.upper) <= AT_STOP_RAD
    return on_lower | on_upper, np.where(on_lower, 1.0, np.where(on_upper, -1.0, 0.0))


def _subsets(candidates: Mask | None = None) -> list[tuple[int, ...]]:
    """Subsets of the stopped joints, smallest first; only of ``candidates`` if given."""
    joints = [i for i in STOPPED_JOINTS if candidates is None or candidates[i]]
    return [c for n in range(len(joints) + 1) for c in combinations(joints, n)]


def impact(rig: Rig, q: Array, dq: Array, joints: Mask) -> tuple[Array, Array]:
    """(q'+, impulse) of an inelastic impact that stops the ``joints`` (mask (..., 3)).

    q'+ = q'- - M^-1 J^T (J M^-1 J^T)^-1 J q'-, J the rows e_i of the stopped joints; the
    impulse is e_i Lambda_i with Lambda = -(J M^-1 J^T)^-1 J q'-. Where no joint is masked,
    q' is returned unchanged.
    """
    q, dq = np.asarray(q, dtype=float), np.asarray(dq, dtype=float)
    m_inv = np.linalg.inv(mass_matrix(rig, q))
    out, impulse = dq.copy(), np.zeros_like(dq)
    for subset in _subsets()[1:]:
        sel = np.all([joints[..., i] if i in subset else ~joints[..., i]
                      for i in STOPPED_JOINTS], axis=0)
        if not np.any(sel):
            continue
        idx = list(subset)
        block = m_inv[..., idx, :][..., :, idx]
        lam = -np.linalg.solve(block, dq[..., idx][..., None])[..., 0]
        new = dq + np.einsum("...ij,...j->...i", m_inv[..., :, idx], lam)
        new[..., idx] = 0.0  # exactly at rest on the stop, not 1e-17 beside it
        full = np.zeros_like(dq)
        full[..., idx] = lam
        out = np.where(sel[..., None], new, out)
        impulse = np.where(sel[..., None], full, impulse)
    return out, impulse


def _complementarity(candidates: Mask, trial: Callable[[Mask], tuple[Array, Mask]],
                     otherwise: Array) -> tuple[Mask, Array]:
    """Solve a two-joint complementarity problem by trying the subsets, smallest first.

    ``candidates`` (..., 3) are the joints that may take part; ``trial(mask)`` returns the
    outcome of letting the masked joints take part and, per run, whether that outcome is
    consistent. Each run gets the first consistent subset: (its mask, its outcome); runs with
    none keep ``otherwise`` and an empty mask.
    """
    chosen = np.zeros(np.shape(candidates), dtype=bool)
    result = np.array(otherwise, dtype=float)
    done = np.zeros(np.shape(candidates)[:-1], dtype=bool)
    for subset in _subsets(np.any(candidates.reshape(-1, 3), axis=0)):
        mask = np.zeros(np.shape(candidates), dtype=bool)
        mask[..., list(subset)] = True
        mask &= candidates
        outcome, consistent = trial(mask)
        every = np.all(mask[..., list(subset)], axis=-1) if subset else np.ones_like(done)
        take = ~done & every & consistent
        chosen = np.where(take[..., None], mask, chosen)
        result = np.where(take[..., None], outcome, result)
        done |= take
        if np.all(done):
            break
    return chosen, result


def resolve_impacts(rig: Rig, q: Array, dq: Array, stops: Stops) -> Array:
    """Q' after every impact due at q: joints on a stop and moving into it (the LCP).

    The subset S of joints that take an impulse is the one for which every impulse pushes out
    of its stop and no other joint on a stop is left moving into it.
    """
    on, out = _side(q, stops)
    on[..., 2] = False
    if not np.any(on & (out * dq < -AT_REST_RAD_S)):
        return dq

    def trial(mask: Mask) -> tuple[Array, Mask]:
        new, impulse = impact(rig, q, dq, mask)
        pushes_out = np.all(~mask | (out * impulse >= 0.0), axis=-1)
        none_inward = np.all(mask | ~on | (out * new >= -AT_REST_RAD_S), axis=-1)
        return new, pushes_out & none_inward
    return _complementarity(on, trial, dq)[1]


def held_joints(rig: Rig, friction: Friction, q: Array, dq: Array, volts: Array,
                disturbance_n_m: Array | None, stops: Stops) -> Mask:
    """Joints at rest on a stop that the stop has to hold (the resting-contact LCP).

    Held are the joints whose contact torques all push out of their stops while every other
    resting joint accelerates away from its stop.
    """
    on, out = _side(q, stops)
    resting = on & (np.abs(dq) <= AT_REST_RAD_S)
    resting[..., 2] = False
    if not np.any(resting):
        return np.zeros(np.shape(q), dtype=bool)

    def trial(mask: Mask) -> tuple[Array, Mask]:
        acc, reaction = locked_accelerations(rig, friction, q, dq, volts, disturbance_n_m, mask)
        pushes = np.all(~mask | (out * reaction >= 0.0), axis=-1)
        leaves = np.all(mask | ~resting | (out * acc >= 0.0), axis=-1)
        return acc, pushes & leaves
    return _complementarity(resting, trial, np.zeros(np.shape(q)))[0]


def _hermite_crossing(q0: Array, v0: Array, q1: Array, v1: Array, span_s: Array,
                      bound: Array) -> Array:
    """First s in (0, 1] where the cubic Hermite interpolant of a step reaches ``bound``.

    p(0) = q0 lies inside, p(1) = q1 beyond; bisection keeps that bracket.
    """
    def p(s: Array) -> Array:
        s2, s3 = s * s, s * s * s
        return ((2 * s3 - 3 * s2 + 1) * q0 + (s3 - 2 * s2 + s) * span_s * v0
                + (-2 * s3 + 3 * s2) * q1 + (s3 - s2) * span_s * v1)

    sign = np.sign(q1 - bound)  # the side beyond
    lo, hi = np.zeros_like(q0), np.ones_like(q0)
    for _ in range(_BISECTIONS):
        mid = 0.5 * (lo + hi)
        beyond = sign * (p(mid) - bound) > 0.0
        hi, lo = np.where(beyond, mid, hi), np.where(beyond, lo, mid)
    return hi


def _rhs(rig: Rig, friction: Friction, volts: Array, disturbance_n_m: Array | None,
         held: Mask | None) -> Callable[[Array], Array]:
    if held is None or not np.any(held):
        def free(xx: Array) -> Array:
            q, dq = xx[..., :3], xx[..., 3:]
            return np.concatenate([dq, accelerations(rig, friction, q, dq, volts,
                                                     disturbance_n_m)], axis=-1)
        return free

    def constrained(xx: Array) -> Array:
        q, dq = xx[..., :3], xx[..., 3:]
        acc, _ = locked_accelerations(rig, friction, q, dq, volts, disturbance_n_m, lock)
        return np.concatenate([np.where(lock, 0.0, dq), acc], axis=-1)
    lock: Mask = held
    return constrained


def _on_any_stop(q: Array, stops: Stops) -> bool:
    return bool(np.any(np.abs(q - stops.lower) <= AT_STOP_RAD)
                or np.any(np.abs(q - stops.upper) <= AT_STOP_RAD))


Integrator = Callable[[Callable[[Array], Array], Array, Any], Array]


def substep(rig: Rig, friction: Friction, x: Array, volts: Array,
            disturbance_n_m: Array | None, h_s: float, stops: Stops,
            integrator: Integrator = rk4_step) -> Array:
    """Advance x = [q, q'] (..., 6) by ``h_s`` with held inputs, stopping at each contact.

    ``integrator(f, x, dt)`` advances x' = f(x) by dt (an array (n, 1) for a batch): RK4 for
    the plant, an adaptive solver for the benchmark's baseline.
    """
    if np.ndim(x) == 1:
        # one state (a node's plant): plain RK4 on Python floats unless a stop is involved
        if not _on_any_stop(x[:3], stops):
            x1 = integrator(_rhs(rig, friction, volts, disturbance_n_m, None), x, h_s)
            if not (np.any(x1[:3] < stops.lower) or np.any(x1[:3] > stops.upper)):
                return x1
        d = None if disturbance_n_m is None else np.asarray(disturbance_n_m)[None]
        one: Array = _substep_batch(rig, friction, np.asarray(x, float)[None],
                                    np.asarray(volts, float)[None], d, h_s, stops,
                                    integrator)[0]
        return one
    shape = np.shape(x)
    flat = np.asarray(x, dtype=float).reshape(-1, 6)
    n = len(flat)
    v = np.broadcast_to(volts, shape[:-1] + (2,)).reshape(n, 2)
    d = None if disturbance_n_m is None else np.broadcast_to(
        disturbance_n_m, shape[:-1] + (3,)).reshape(n, 3)
    return _substep_batch(rig, friction, flat, v, d, h_s, stops, integrator).reshape(shape)


def _substep_batch(rig: Rig, friction: Friction, x: Array, volts: Array,
                   dist: Array | None, h_s: float, stops: Stops, integrator: Integrator
                   ) -> Array:
    """Substep of a flat batch (n, 6); only the runs with a contact event do extra work."""
    x = x.copy()
    runs = np.arange(len(x))  # runs still inside this sub-step
    remaining = np.full(len(x), h_s)
    for _ in range(MAX_EVENTS_PER_SUBSTEP):
        xs, vs = x[runs], volts[runs]
        ds = None if dist is None else dist[runs]
        held = None
        if _on_any_stop(xs[:, :3], stops):
            xs[:, 3:] = resolve_impacts(rig, xs[:, :3], xs[:, 3:], stops)
            held = held_joints(rig, friction, xs[:, :3], xs[:, 3:], vs, ds, stops)
            xs[:, 3:] = np.where(held, 0.0, xs[:, 3:])  # held: at rest exactly, not 1e-13
        f = _rhs(rig, friction, vs, ds, held)
        dt = remaining[runs][:, None]
        x1 = integrator(f, xs, dt)
        below, above = x1[:, :3] < stops.lower, x1[:, :3] > stops.upper
        crossing = below | above
        if held is not None:
            crossing &= ~held
        event = np.any(crossing, axis=-1)
        x[runs[~event]] = x1[~event]
        if not np.any(event):
            return x
        # the runs with a contact: integrate to its time, put the joint on its stop
        xs, x1, crossing, dt = xs[event], x1[event], crossing[event], dt[event]
        bound = np.where(below[event], stops.lower, stops.upper)
        s = np.where(crossing, _hermite_crossing(xs[:, :3], xs[:, 3:], x1[:, :3], x1[:, 3:],
                                                 dt, bound), 1.0)
        tau = np.min(s, axis=-1)
        f = _rhs(rig, friction, vs[event], None if ds is None else ds[event],
                 None if held is None else held[event])
        xe = integrator(f, xs, dt * tau[:, None])
        first = crossing & (s <= tau[:, None])
        xe[:, :3] = np.where(first, bound, np.clip(xe[:, :3], stops.lower, stops.upper))
        runs = runs[event]
        x[runs] = xe
        remaining[runs] *= 1.0 - tau
    # event budget spent (a joint chattering on its stop): what is on a stop moving into it
    # takes its impact now; the rest of this sub-step is dropped for these runs
    x[runs, 3:] = resolve_impacts(rig, x[runs, :3], x[runs, 3:], stops)
    return x
