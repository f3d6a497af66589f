"""Euler-Lagrange model of the 3-DOF helicopter (paper eq. 1, MODEL_NOTES §2).

    M(q) q'' + C(q, q') q' + G(q) + F(q') + tau_d = T(q) Kf V

Generalised coordinates, in this order everywhere in the project:
``q = [theta, phi, psi]`` = paper pitch, roll, yaw = Quanser elevation, pitch, travel (rad).
Inputs ``V = [V_front, V_rear]`` in volts. Every function accepts arrays with any number of
leading batch dimensions (``q`` of shape ``(..., 3)``), so one implementation serves a single
run and a vectorised Monte Carlo.

Point masses: the counterweight m_w at Lw behind the pivot, two motors of m = m_h/2 at +-Lh on
the rotor bar La in front of the pivot, and an optional disturbance mass m_d at the centre of
the rotor bar (point C, the paper's "active disturbance mass"). m_d only adds to the La terms.
C is built from the Christoffel symbols of M, so M' - 2C is skew-symmetric (Property 1).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from heli_core.config import require
from heli_core.params import HeliParams

Array = NDArray[np.float64]

THETA, PHI, PSI = 0, 1, 2  # indices into q


@dataclass(frozen=True)
class Rig:
    """Model constants computed from HeliParams plus a disturbance mass at point C."""

    motor_inertia_kg_m2: float  # P = m Lh^2, one motor about the roll axis
    arm_inertia_kg_m2: float  # A = m_w Lw^2 + (2m + m_d) La^2
    gravity_moment_n_m: float  # g((2m + m_d) La - m_w Lw): G_theta at level
    thrust_per_volt_n_per_v: float
    arm_body_m: float
    arm_motor_m: float

    @classmethod
    def from_params(cls, p: HeliParams, added_mass_kg: float = 0.0) -> Rig:
        """Constants of ``p`` with ``added_mass_kg`` (>= 0) at point C."""
        require(np.isfinite(added_mass_kg) and added_mass_kg >= 0.0,
                f"added_mass_kg must be finite and >= 0, got {added_mass_kg!r}")
        body = p.body_mass_kg + added_mass_kg
        return cls(
            motor_inertia_kg_m2=p.motor_mass_kg * p.arm_motor_m**2,
            arm_inertia_kg_m2=p.counterweight_mass_kg * p.arm_counterweight_m**2
            + body * p.arm_body_m**2,
            gravity_moment_n_m=p.gravity_m_s2
            * (body * p.arm_body_m - p.counterweight_mass_kg * p.arm_counterweight_m),
            thrust_per_volt_n_per_v=p.thrust_per_volt_n_per_v,
            arm_body_m=p.arm_body_m,
            arm_motor_m=p.arm_motor_m,
        )

    def hover_volts(self, elevation_rad: float = 0.0) -> float:
        """Voltage per motor holding the arm at ``elevation_rad`` with zero roll.

        The elevation row of eq. (1) at rest: G_theta = g((2m + m_d) La - m_w Lw) cos(theta)
        = 2 Kf La cos(0) V.
        """
        return (self.gravity_moment_n_m * math.cos(elevation_rad)
                / (2.0 * self.thrust_per_volt_n_per_v * self.arm_body_m))


@dataclass(frozen=True)
class Friction:
    """Viscous + Coulomb friction F = Fv q' + Fc tanh(q'/v_s) (Lewis 1999 form, smoothed).

    The sign function is smoothed by tanh over ``coulomb_velocity_scale_rad_s`` so that the
    fixed-step integrator sees a Lipschitz right-hand side.
    """

    viscous_n_m_s_per_rad: tuple[float, float, float] = (0.0, 0.0, 0.0)
    coulomb_n_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    coulomb_velocity_scale_rad_s: float = 0.01

    def __post_init__(self) -> None:
        for name in ("viscous_n_m_s_per_rad", "coulomb_n_m"):
            values = getattr(self, name)
            require(len(values) == 3 and all(np.isfinite(v) and v >= 0.0 for v in values),
                    f"friction {name} must be 3 finite values >= 0, got {values!r}")
        require(np.isfinite(self.coulomb_velocity_scale_rad_s)
                and self.coulomb_velocity_scale_rad_s > 0.0,
                "friction coulomb_velocity_scale_rad_s must be > 0, "
                f"got {self.coulomb_velocity_scale_rad_s!r}")

    def torque(self, dq: Array) -> Array:
        """Friction torques (N m), shape of ``dq``."""
        fv = np.asarray(self.viscous_n_m_s_per_rad)
        fc = np.asarray(self.coulomb_n_m)
        return np.asarray(fv * dq + fc * np.tanh(dq / self.coulomb_velocity_scale_rad_s))


NO_FRICTION = Friction()


def _mass_entries(xp: Any, rig: Rig, s_th: Any, c_th: Any, s_ph: Any, c_ph: Any
                  ) -> tuple[Any, Any, Any, Any, Any]:
    """(M11, M22, M33, M13, M23); M12 = 0. Works on floats (xp = math) and arrays (numpy)."""
    p, a = rig.motor_inertia_kg_m2, rig.arm_inertia_kg_m2
    s_ph2, c_th2 = s_ph * s_ph, c_th * c_th
    return (a + 2 * p * s_ph2, 2 * p + 0 * s_ph, a * c_th2 + 2 * p * (1.0 - c_th2 * s_ph2),
            2 * p * s_ph * c_ph * c_th, 2 * p * s_th)


def mass_matrix(rig: Rig, q: Array) -> Array:
    """Inertia matrix M(q), shape (..., 3, 3)."""
    th, ph = q[..., THETA], q[..., PHI]
    m11, m22, m33, m13, m23 = _mass_entries(np, rig, np.sin(th), np.cos(th), np.sin(ph),
                                            np.cos(ph))
    m = np.zeros(q.shape[:-1] + (3, 3))
    m[..., 0, 0], m[..., 1, 1], m[..., 2, 2] = m11, m22, m33
    m[..., 0, 2] = m[..., 2, 0] = m13
    m[..., 1, 2] = m[..., 2, 1] = m23
    return m


def mass_matrix_partials(rig: Rig, q: Array) -> Array:
    """dM/dq_i stacked on axis -3: out[..., i, a, b] = dM_ab / dq_i (M does not depend on psi)."""
    th, ph = q[..., THETA], q[..., PHI]
    p, a = rig.motor_inertia_kg_m2, rig.arm_inertia_kg_m2
    d = np.zeros(q.shape[:-1] + (3, 3, 3))
    # d/dtheta
    d[..., 0, 2, 2] = -np.sin(2 * th) * (a - 2 * p * np.sin(ph) ** 2)
    d[..., 0, 0, 2] = d[..., 0, 2, 0] = -p * np.sin(2 * ph) * np.sin(th)
    d[..., 0, 1, 2] = d[..., 0, 2, 1] = 2 * p * np.cos(th)
    # d/dphi
    d[..., 1, 0, 0] = 2 * p * np.sin(2 * ph)
    d[..., 1, 2, 2] = -2 * p * np.cos(th) ** 2 * np.sin(2 * ph)
    d[..., 1, 0, 2] = d[..., 1, 2, 0] = 2 * p * np.cos(2 * ph) * np.cos(th)
    return d


def coriolis_matrix(rig: Rig, q: Array, dq: Array) -> Array:
    """C(q, q') from the Christoffel symbols of M (Property 1 holds by construction).

    C_kj = 1/2 sum_i (dM_kj/dq_i + dM_ki/dq_j - dM_ij/dq_k) q'_i.
    """
    d = mass_matrix_partials(rig, q)
    t1 = np.einsum("...ikj,...i->...kj", d, dq)
    t2 = np.einsum("...jki,...i->...kj", d, dq)
    t3 = np.einsum("...kij,...i->...kj", d, dq)
    return np.asarray(0.5 * (t1 + t2 - t3))


def gravity(rig: Rig, q: Array) -> Array:
    """Gravity vector G(q) = dU/dq, U = g((2m + m_d) La - m_w Lw) sin(theta)."""
    g = np.zeros(q.shape)
    g[..., THETA] = rig.gravity_moment_n_m * np.cos(q[..., THETA])
    return g


def potential_energy(rig: Rig, q: Array) -> Array:
    """U(q) in J, zero with the arm level."""
    return np.asarray(rig.gravity_moment_n_m * np.sin(q[..., THETA]))


def input_map(rig: Rig, q: Array) -> Array:
    """T(q) Kf: generalised torque per volt (N m / V), shape (..., 3, 2).

    Derived by virtual work from each motor's thrust Kf V_i along the rotor normal
    (MODEL_NOTES §2; tests/test_model.py checks it against the kinematics):
        [[La cos(phi),                          La cos(phi)],
         [Lh,                                   -Lh],
         [-La sin(phi) cos(theta) + Lh sin(theta), -La sin(phi) cos(theta) - Lh sin(theta)]]
    A positive roll with positive total thrust turns travel negative.
    """
    th, ph = q[..., THETA], q[..., PHI]
    la, lh, kf = rig.arm_body_m, rig.arm_motor_m, rig.thrust_per_volt_n_per_v
    t = np.empty(q.shape[:-1] + (3, 2))
    t[..., 0, 0] = t[..., 0, 1] = la * np.cos(ph)
    t[..., 1, 0] = lh
    t[..., 1, 1] = -lh
    t[..., 2, 0] = -la * np.sin(ph) * np.cos(th) + lh * np.sin(th)
    t[..., 2, 1] = -la * np.sin(ph) * np.cos(th) - lh * np.sin(th)
    return kf * t


def _coriolis_entries(rig: Rig, s_th: Any, c_th: Any, s_ph: Any, c_ph: Any, dth: Any,
                      dph: Any, dps: Any) -> tuple[Any, Any, Any]:
    """H = C(q, q') q' in closed form (MODEL_NOTES §2 with A = m_w Lw^2 + (2m + m_d) La^2).

    tests/test_model.py checks it against the Christoffel-symbol matrix of coriolis_matrix.
    """
    p, a = rig.motor_inertia_kg_m2, rig.arm_inertia_kg_m2
    s2ph, s2th = 2 * s_ph * c_ph, 2 * s_th * c_th
    s_ph2, c_ph2, c_th2 = s_ph * s_ph, c_ph * c_ph, c_th * c_th
    h1 = (2 * p * s2ph * dth * dph - 4 * p * s_ph2 * c_th * dph * dps
          + 0.5 * s2th * (a - 2 * p * s_ph2) * dps * dps)
    h2 = (-p * s2ph * dth * dth + 4 * p * s_ph2 * c_th * dth * dps
          + p * s2ph * c_th2 * dps * dps)
    h3 = (-p * s_th * s2ph * dth * dth + (2 * p * s_ph2 - a) * s2th * dth * dps
          + 4 * p * c_th * c_ph2 * dth * dph - 2 * p * s2ph * c_th2 * dph * dps)
    return h1, h2, h3


def coriolis_vector(rig: Rig, q: Array, dq: Array) -> Array:
    """H = C(q, q') q' (..., 3) from the closed form used by accelerations()."""
    th, ph = q[..., THETA], q[..., PHI]
    h = _coriolis_entries(rig, np.sin(th), np.cos(th), np.sin(ph), np.cos(ph), dq[..., 0],
                          dq[..., 1], dq[..., 2])
    return np.stack(np.broadcast_arrays(*h), axis=-1)


def _forces(xp: Any, rig: Rig, friction: Friction, s_th: Any, c_th: Any, s_ph: Any, c_ph: Any,
            dth: Any, dph: Any, dps: Any, v_front: Any, v_rear: Any, d1: Any, d2: Any, d3: Any
            ) -> tuple[Any, Any, Any]:
    """R = T(q) Kf V - C q' - G - F - tau_d entry by entry: eq. (1) reads M q'' = R."""
    la, lh, kf = rig.arm_body_m, rig.arm_motor_m, rig.thrust_per_volt_n_per_v
    v_sum, v_diff = v_front + v_rear, v_front - v_rear
    h1, h2, h3 = _coriolis_entries(rig, s_th, c_th, s_ph, c_ph, dth, dph, dps)
    fv, fc, vs = (friction.viscous_n_m_s_per_rad, friction.coulomb_n_m,
                  friction.coulomb_velocity_scale_rad_s)
    r1 = (kf * la * c_ph * v_sum - h1 - rig.gravity_moment_n_m * c_th
          - fv[0] * dth - fc[0] * xp.tanh(dth / vs) - d1)
    r2 = kf * lh * v_diff - h2 - fv[1] * dph - fc[1] * xp.tanh(dph / vs) - d2
    r3 = (kf * (-la * s_ph * c_th * v_sum + lh * s_th * v_diff) - h3
          - fv[2] * dps - fc[2] * xp.tanh(dps / vs) - d3)
    return r1, r2, r3


def _accelerations(xp: Any, rig: Rig, friction: Friction, th: Any, ph: Any, dth: Any,
                   dph: Any, dps: Any, v_front: Any, v_rear: Any, d1: Any, d2: Any, d3: Any
                   ) -> tuple[Any, Any, Any]:
    """Eq. (1) solved for q'' entry by entry; xp is math (floats) or numpy (arrays)."""
    s_th, c_th, s_ph, c_ph = xp.sin(th), xp.cos(th), xp.sin(ph), xp.cos(ph)
    r1, r2, r3 = _forces(xp, rig, friction, s_th, c_th, s_ph, c_ph, dth, dph, dps, v_front,
                         v_rear, d1, d2, d3)
    # M = [[m11, 0, m13], [0, m22, m23], [m13, m23, m33]]: eliminate with the Schur complement
    m11, m22, m33, m13, m23 = _mass_entries(xp, rig, s_th, c_th, s_ph, c_ph)
    a3 = (r3 - m13 * r1 / m11 - m23 * r2 / m22) / (m33 - m13 * m13 / m11 - m23 * m23 / m22)
    return (r1 - m13 * a3) / m11, (r2 - m23 * a3) / m22, a3


def _batch_inputs(q: Array, dq: Array, volts: Array, disturbance_n_m: Array | None
                  ) -> tuple[Any, ...]:
    dist = np.zeros(3) if disturbance_n_m is None else np.asarray(disturbance_n_m)
    return (q[..., THETA], q[..., PHI], dq[..., 0], dq[..., 1], dq[..., 2], volts[..., 0],
            volts[..., 1], dist[..., 0], dist[..., 1], dist[..., 2])


def accelerations(rig: Rig, friction: Friction, q: Array, dq: Array, volts: Array,
                  disturbance_n_m: Array | None = None) -> Array:
    """Q'' from paper eq. (1). ``volts`` (..., 2) as applied (saturation is the plant's job).

    One state (shape (3,)) is evaluated with Python floats, a batch with numpy: the same
    expressions either way (numpy's per-call cost dominates 3-vectors).
    """
    if np.ndim(q) == 1 and np.ndim(dq) == 1 and np.ndim(volts) == 1:
        d = (0.0, 0.0, 0.0) if disturbance_n_m is None else tuple(
            np.asarray(disturbance_n_m, dtype=float).tolist())
        return np.array(_accelerations(math, rig, friction, *np.asarray(q, float)[:2].tolist(),
                                       *np.asarray(dq, float).tolist(),
                                       *np.asarray(volts, float).tolist(), *d))
    out = _accelerations(np, rig, friction, *_batch_inputs(q, dq, volts, disturbance_n_m))
    return np.stack(np.broadcast_arrays(*out), axis=-1)


def _locked(xp: Any, rig: Rig, friction: Friction, th: Any, ph: Any, dth: Any, dph: Any,
            dps: Any, v_front: Any, v_rear: Any, d1: Any, d2: Any, d3: Any, lock_th: Any,
            lock_ph: Any) -> tuple[Any, ...]:
    """(theta'', phi'', psi'', lambda_theta, lambda_phi) with the locked joints held.

    ``xp`` is math (floats, the locks Python bools) or numpy (arrays, the locks bool arrays).
    """
    s_th, c_th, s_ph, c_ph = xp.sin(th), xp.cos(th), xp.sin(ph), xp.cos(ph)
    r1, r2, r3 = _forces(xp, rig, friction, s_th, c_th, s_ph, c_ph, dth, dph, dps, v_front,
                         v_rear, d1, d2, d3)
    m11, m22, m33, m13, m23 = _mass_entries(xp, rig, s_th, c_th, s_ph, c_ph)
    # the rows of the free joints with q_i'' = 0 for the held ones (Schur complements)
    k1 = 0.0 if xp is math and lock_th else m13 * m13 / m11
    k2 = 0.0 if xp is math and lock_ph else m23 * m23 / m22
    if xp is not math:
        k1, k2 = np.where(lock_th, 0.0, k1), np.where(lock_ph, 0.0, k2)
    f1 = 0.0 if xp is math and lock_th else m13 * r1 / m11
    f2 = 0.0 if xp is math and lock_ph else m23 * r2 / m22
    if xp is not math:
        f1, f2 = np.where(lock_th, 0.0, f1), np.where(lock_ph, 0.0, f2)
    a3 = (r3 - f1 - f2) / (m33 - k1 - k2)
    a1 = (r1 - m13 * a3) / m11
    a2 = (r2 - m23 * a3) / m22
    if xp is math:
        a1, a2 = (0.0 if lock_th else a1), (0.0 if lock_ph else a2)
        lam1 = m11 * a1 + m13 * a3 - r1 if lock_th else 0.0
        lam2 = m22 * a2 + m23 * a3 - r2 if lock_ph else 0.0
    else:
        a1, a2 = np.where(lock_th, 0.0, a1), np.where(lock_ph, 0.0, a2)
        lam1 = np.where(lock_th, m11 * a1 + m13 * a3 - r1, 0.0)
        lam2 = np.where(lock_ph, m22 * a2 + m23 * a3 - r2, 0.0)
    return a1, a2, a3, lam1, lam2


def locked_accelerations(rig: Rig, friction: Friction, q: Array, dq: Array, volts: Array,
                         disturbance_n_m: Array | None, locked: NDArray[np.bool_]
                         ) -> tuple[Array, Array]:
    """(q'', contact torque) with the ``locked`` coordinates held by a stop.

    A joint resting on a stop is a constraint q_i'' = 0 while it lasts: M q'' = R + e_i
    lambda_i, so the free coordinates solve their rows of M with q_i'' = 0, and
    lambda_i = (M q'')_i - R_i is the torque the stop exerts (positive pushes q_i up). Only
    theta and phi have stops (``locked[..., PSI]`` is ignored). Shapes (..., 3).
    """
    if np.ndim(q) == 1 and np.ndim(dq) == 1 and np.ndim(volts) == 1:
        d = (0.0, 0.0, 0.0) if disturbance_n_m is None else tuple(
            np.asarray(disturbance_n_m, dtype=float).tolist())
        th, ph = np.asarray(q, float)[:2].tolist()
        dth, dph, dps = np.asarray(dq, float).tolist()
        vf, vr = np.asarray(volts, float).tolist()
        out = _locked(math, rig, friction, th, ph, dth, dph, dps, vf, vr, d[0], d[1], d[2],
                      bool(locked[THETA]), bool(locked[PHI]))
        return np.array(out[:3]), np.array([out[3], out[4], 0.0])
    th, ph, dth, dph, dps, vf, vr, d1, d2, d3 = _batch_inputs(
        np.asarray(q, float), np.asarray(dq, float), np.asarray(volts, float), disturbance_n_m)
    out = _locked(np, rig, friction, th, ph, dth, dph, dps, vf, vr, d1, d2, d3,
                  locked[..., THETA], locked[..., PHI])
    ddq = np.stack(np.broadcast_arrays(*out[:3]), axis=-1)
    zero = np.zeros(np.shape(ddq)[:-1])
    reaction = np.stack(np.broadcast_arrays(out[3], out[4], zero), axis=-1)
    return ddq, reaction


def energy(rig: Rig, q: Array, dq: Array) -> Array:
    """Total mechanical energy 1/2 q'^T M q' + U (J)."""
    kinetic = 0.5 * np.einsum("...i,...ij,...j->...", dq, mass_matrix(rig, q), dq)
    return np.asarray(kinetic + potential_energy(rig, q))
