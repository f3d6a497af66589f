"""The plant's per-sample arithmetic, compiled (Numba): eq. (1), RK4, the stops.

One implementation, scalar per run, looped over a batch inside the compiled code, so a node
(one run) and the Monte Carlo (hundreds) step the same instructions. The readable model (M,
C, G, T as matrices) stays in heli_core.model; the physics tests check these kernels against
it (dense solve of eq. 1, impacts by hand, energy). Compiled once per environment and cached
(``make env`` warms the cache: ``python -m heli_core.kernels``).

Constants ``c`` (float64[13]), from ``constants(rig, friction)``:
    0 P = m Lh^2, 1 A = m_w Lw^2 + (2m + m_d) La^2, 2 g((2m + m_d) La - m_w Lw), 3 Kf, 4 La,
    5 Lh, 6-8 viscous (theta, phi, psi), 9-11 Coulomb, 12 Coulomb smoothing velocity.
State x = [theta, phi, psi, theta', phi', psi']; stops lo, hi (3,), infinite for travel.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit
from numpy.typing import NDArray

Array = NDArray[np.float64]

AT_STOP_RAD = 1e-12  # a joint this close to its limit is on it (events put it exactly there)
AT_REST_RAD_S = 1e-6  # ... and at rest on it below this rate (a hop of < 1e-12 rad)
MAX_EVENTS_PER_SUBSTEP = 6
BISECTIONS = 24  # 6e-8 of a sub-step


@njit(cache=True)
def mass_entries(c: Array, th: float, ph: float) -> tuple[float, float, float, float, float]:
    """(M11, M22, M33, M13, M23) of M(q); M12 = 0 (MODEL_NOTES §2)."""
    p, a = c[0], c[1]
    s_th, c_th, s_ph, c_ph = math.sin(th), math.cos(th), math.sin(ph), math.cos(ph)
    s_ph2, c_th2 = s_ph * s_ph, c_th * c_th
    return (a + 2.0 * p * s_ph2, 2.0 * p, a * c_th2 + 2.0 * p * (1.0 - c_th2 * s_ph2),
            2.0 * p * s_ph * c_ph * c_th, 2.0 * p * s_th)


@njit(cache=True)
def coriolis(c: Array, th: float, ph: float, dth: float, dph: float, dps: float
             ) -> tuple[float, float, float]:
    """H = C(q, q') q' in the closed form of MODEL_NOTES §2 (tests: = the Christoffel C)."""
    p, a = c[0], c[1]
    s_th, c_th, s_ph, c_ph = math.sin(th), math.cos(th), math.sin(ph), math.cos(ph)
    s2ph, s2th = 2.0 * s_ph * c_ph, 2.0 * s_th * c_th
    s_ph2, c_ph2, c_th2 = s_ph * s_ph, c_ph * c_ph, c_th * c_th
    h1 = (2.0 * p * s2ph * dth * dph - 4.0 * p * s_ph2 * c_th * dph * dps
          + 0.5 * s2th * (a - 2.0 * p * s_ph2) * dps * dps)
    h2 = -p * s2ph * dth * dth + 4.0 * p * s_ph2 * c_th * dth * dps + p * s2ph * c_th2 * dps * dps
    h3 = (-p * s_th * s2ph * dth * dth + (2.0 * p * s_ph2 - a) * s2th * dth * dps
          + 4.0 * p * c_th * c_ph2 * dth * dph - 2.0 * p * s2ph * c_th2 * dph * dps)
    return h1, h2, h3


@njit(cache=True)
def forces(c: Array, th: float, ph: float, dth: float, dph: float, dps: float, vf: float,
           vr: float, d1: float, d2: float, d3: float) -> tuple[float, ...]:
    """(R1, R2, R3, M11, M22, M33, M13, M23): eq. (1) reads M q'' = R (M12 = 0).

    R = T(q) Kf V - C q' - G - F - tau_d.
    """
    gm, kf, la, lh = c[2], c[3], c[4], c[5]
    s_th, c_th, s_ph, c_ph = math.sin(th), math.cos(th), math.sin(ph), math.cos(ph)
    h1, h2, h3 = coriolis(c, th, ph, dth, dph, dps)
    vs = c[12]
    v_sum, v_diff = vf + vr, vf - vr
    r1 = (kf * la * c_ph * v_sum - h1 - gm * c_th - c[6] * dth - c[9] * math.tanh(dth / vs)
          - d1)
    r2 = kf * lh * v_diff - h2 - c[7] * dph - c[10] * math.tanh(dph / vs) - d2
    r3 = (kf * (-la * s_ph * c_th * v_sum + lh * s_th * v_diff) - h3 - c[8] * dps
          - c[11] * math.tanh(dps / vs) - d3)
    m11, m22, m33, m13, m23 = mass_entries(c, th, ph)
    return r1, r2, r3, m11, m22, m33, m13, m23


@njit(cache=True)
def accel(c: Array, th: float, ph: float, dth: float, dph: float, dps: float, vf: float,
          vr: float, d1: float, d2: float, d3: float, lock_th: bool, lock_ph: bool
          ) -> tuple[float, float, float, float, float]:
    """(theta'', phi'', psi'', lambda_theta, lambda_phi) with the locked joints held.

    Held joint i: q_i'' = 0, the free rows of M solved by Schur complement, and its contact
    torque lambda_i = (M q'')_i - R_i (positive pushes q_i up).
    """
    r1, r2, r3, m11, m22, m33, m13, m23 = forces(c, th, ph, dth, dph, dps, vf, vr, d1, d2, d3)
    k1 = 0.0 if lock_th else m13 * m13 / m11
    k2 = 0.0 if lock_ph else m23 * m23 / m22
    f1 = 0.0 if lock_th else m13 * r1 / m11
    f2 = 0.0 if lock_ph else m23 * r2 / m22
    a3 = (r3 - f1 - f2) / (m33 - k1 - k2)
    a1 = 0.0 if lock_th else (r1 - m13 * a3) / m11
    a2 = 0.0 if lock_ph else (r2 - m23 * a3) / m22
    lam1 = m11 * a1 + m13 * a3 - r1 if lock_th else 0.0
    lam2 = m22 * a2 + m23 * a3 - r2 if lock_ph else 0.0
    return a1, a2, a3, lam1, lam2


@njit(cache=True)
def _deriv(c: Array, x: Array, u: Array, d: Array, lock_th: bool, lock_ph: bool,
           out: Array) -> None:
    a1, a2, a3, _, _ = accel(c, x[0], x[1], x[3], x[4], x[5], u[0], u[1], d[0], d[1], d[2],
                             lock_th, lock_ph)
    out[0] = 0.0 if lock_th else x[3]
    out[1] = 0.0 if lock_ph else x[4]
    out[2] = x[5]
    out[3], out[4], out[5] = a1, a2, a3


@njit(cache=True)
def rk4(c: Array, x: Array, u: Array, d: Array, lock_th: bool, lock_ph: bool, h: float,
        out: Array) -> None:
    """One classical RK4 step of x' = f(x) with held inputs (ZOH) and held joints."""
    k1, k2, k3, k4, y = (np.empty(6), np.empty(6), np.empty(6), np.empty(6), np.empty(6))
    _deriv(c, x, u, d, lock_th, lock_ph, k1)
    for i in range(6):
        y[i] = x[i] + 0.5 * h * k1[i]
    _deriv(c, y, u, d, lock_th, lock_ph, k2)
    for i in range(6):
        y[i] = x[i] + 0.5 * h * k2[i]
    _deriv(c, y, u, d, lock_th, lock_ph, k3)
    for i in range(6):
        y[i] = x[i] + h * k3[i]
    _deriv(c, y, u, d, lock_th, lock_ph, k4)
    for i in range(6):
        out[i] = x[i] + h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])


@njit(cache=True)
def mass_inverse(c: Array, th: float, ph: float) -> Array:
    """M(q)^-1 (3, 3), M = [[m11, 0, m13], [0, m22, m23], [m13, m23, m33]]."""
    m11, m22, m33, m13, m23 = mass_entries(c, th, ph)
    det = m11 * (m22 * m33 - m23 * m23) - m13 * m13 * m22
    inv = np.empty((3, 3))
    inv[0, 0] = (m22 * m33 - m23 * m23) / det
    inv[1, 1] = (m11 * m33 - m13 * m13) / det
    inv[2, 2] = m11 * m22 / det
    inv[0, 1] = inv[1, 0] = m13 * m23 / det
    inv[0, 2] = inv[2, 0] = -m13 * m22 / det
    inv[1, 2] = inv[2, 1] = -m11 * m23 / det
    return inv


@njit(cache=True)
def impact(c: Array, x: Array, stop_th: bool, stop_ph: bool, out_dq: Array,
           impulse: Array) -> None:
    """Q'+ (into ``out_dq``) and the impulses of an inelastic impact stopping the joints.

    q'+ = q'- - M^-1 J^T (J M^-1 J^T)^-1 J q'-, J the rows e_i of the stopped joints
    (heli_core.stops has the derivation).
    """
    inv = mass_inverse(c, x[0], x[1])
    for i in range(3):
        out_dq[i] = x[3 + i]
    impulse[0] = impulse[1] = 0.0
    if stop_th and stop_ph:
        b00, b01, b11 = inv[0, 0], inv[0, 1], inv[1, 1]
        det = b00 * b11 - b01 * b01
        lam0 = -(b11 * x[3] - b01 * x[4]) / det
        lam1 = -(-b01 * x[3] + b00 * x[4]) / det
    elif stop_th:
        lam0, lam1 = -x[3] / inv[0, 0], 0.0
    elif stop_ph:
        lam0, lam1 = 0.0, -x[4] / inv[1, 1]
    else:
        return
    for i in range(3):
        out_dq[i] += inv[i, 0] * lam0 + inv[i, 1] * lam1
    if stop_th:
        out_dq[0] = 0.0  # exactly at rest on the stop, not 1e-17 beside it
    if stop_ph:
        out_dq[1] = 0.0
    impulse[0], impulse[1] = lam0, lam1


@njit(cache=True)
def _sides(lo: Array, hi: Array, x: Array) -> tuple[bool, bool, float, float]:
    """(theta on a stop, phi on a stop, outward direction of each: +1 lower, -1 upper)."""
    out0 = 1.0 if abs(x[0] - lo[0]) <= AT_STOP_RAD else (
        -1.0 if abs(x[0] - hi[0]) <= AT_STOP_RAD else 0.0)
    out1 = 1.0 if abs(x[1] - lo[1]) <= AT_STOP_RAD else (
        -1.0 if abs(x[1] - hi[1]) <= AT_STOP_RAD else 0.0)
    return out0 != 0.0, out1 != 0.0, out0, out1


@njit(cache=True)
def resolve_impacts(c: Array, lo: Array, hi: Array, x: Array) -> None:
    """Apply every impact due at x (in place): joints on a stop moving into it.

    The subset of joints that take an impulse is, of {}, {theta}, {phi}, {both} in that
    order, the first whose impulses all push out of their stops and that leaves no other
    joint on a stop moving into it (the two-joint complementarity problem).
    """
    on0, on1, out0, out1 = _sides(lo, hi, x)
    if not ((on0 and out0 * x[3] < -AT_REST_RAD_S) or (on1 and out1 * x[4] < -AT_REST_RAD_S)):
        return
    new, imp = np.empty(3), np.empty(2)
    for s in range(1, 4):
        st, sp = (s & 1) != 0, (s & 2) != 0
        if (st and not on0) or (sp and not on1):
            continue
        impact(c, x, st, sp, new, imp)
        pushes = (not st or out0 * imp[0] >= 0.0) and (not sp or out1 * imp[1] >= 0.0)
        inward = ((not st and on0 and out0 * new[0] < -AT_REST_RAD_S)
                  or (not sp and on1 and out1 * new[1] < -AT_REST_RAD_S))
        if pushes and not inward:
            x[3], x[4], x[5] = new[0], new[1], new[2]
            return


@njit(cache=True)
def held_joints(c: Array, lo: Array, hi: Array, x: Array, u: Array, d: Array
                ) -> tuple[bool, bool]:
    """The joints at rest on a stop that the stop has to hold (resting contact).

    Of {}, {theta}, {phi}, {both}: the first subset whose contact torques all push out and
    whose other resting joints accelerate away from their stops.
    """
    on0, on1, out0, out1 = _sides(lo, hi, x)
    rest0 = on0 and abs(x[3]) <= AT_REST_RAD_S
    rest1 = on1 and abs(x[4]) <= AT_REST_RAD_S
    if not (rest0 or rest1):
        return False, False
    for s in range(4):
        lt, lp = (s & 1) != 0, (s & 2) != 0
        if (lt and not rest0) or (lp and not rest1):
            continue
        a1, a2, _, lam1, lam2 = accel(c, x[0], x[1], x[3], x[4], x[5], u[0], u[1], d[0], d[1],
                                      d[2], lt, lp)
        pushes = (not lt or out0 * lam1 >= 0.0) and (not lp or out1 * lam2 >= 0.0)
        leaves = (lt or not rest0 or out0 * a1 >= 0.0) and (lp or not rest1 or out1 * a2 >= 0.0)
        if pushes and leaves:
            return lt, lp
    return rest0, rest1


@njit(cache=True)
def hermite_crossing(q0: float, v0: float, q1: float, v1: float, span: float,
                     bound: float) -> float:
    """First s in (0, 1] where the cubic Hermite interpolant of a step reaches ``bound``."""
    sign = 1.0 if q1 > bound else -1.0
    lo, hi = 0.0, 1.0
    for _ in range(BISECTIONS):
        s = 0.5 * (lo + hi)
        s2, s3 = s * s, s * s * s
        p = ((2 * s3 - 3 * s2 + 1) * q0 + (s3 - 2 * s2 + s) * span * v0
             + (-2 * s3 + 3 * s2) * q1 + (s3 - s2) * span * v1)
        if sign * (p - bound) > 0.0:
            hi = s
        else:
            lo = s
    return hi


@njit(cache=True)
def substep(c: Array, lo: Array, hi: Array, x: Array, u: Array, d: Array, h: float) -> None:
    """Advance x (6,) by h with held inputs, in place, stopping at each contact (an event)."""
    x1, xe = np.empty(6), np.empty(6)
    remaining = h
    for _ in range(MAX_EVENTS_PER_SUBSTEP):
        lt = lp = False
        on0, on1, _, _ = _sides(lo, hi, x)
        if on0 or on1:
            resolve_impacts(c, lo, hi, x)
            lt, lp = held_joints(c, lo, hi, x, u, d)
            if lt:
                x[3] = 0.0  # held: at rest exactly
            if lp:
                x[4] = 0.0
        rk4(c, x, u, d, lt, lp, remaining, x1)
        tau, first = 1.0, -1
        for j in range(2):
            if (j == 0 and lt) or (j == 1 and lp):
                continue
            bound = lo[j] if x1[j] < lo[j] else (hi[j] if x1[j] > hi[j] else math.nan)
            if not math.isnan(bound):
                s = hermite_crossing(x[j], x[3 + j], x1[j], x1[3 + j], remaining, bound)
                if s < tau or first < 0:
                    tau, first = s, j
        if first < 0:
            for i in range(6):
                x[i] = x1[i]
            return
        # the first contact: integrate to it, put the joint exactly on its stop
        rk4(c, x, u, d, lt, lp, remaining * tau, xe)
        for i in range(6):
            x[i] = xe[i]
        x[first] = lo[first] if x1[first] < lo[first] else hi[first]
        for j in range(2):
            x[j] = min(max(x[j], lo[j]), hi[j])
        remaining *= 1.0 - tau
        if remaining <= 0.0:
            break
    # event budget spent (a joint chattering on its stop) or the sub-step ends on a contact:
    # what is on a stop moving into it takes its impact now
    resolve_impacts(c, lo, hi, x)


@njit(cache=True)
def step(c: Array, lo: Array, hi: Array, x: Array, u: Array, d: Array, h: float,
         substeps: int) -> None:
    """One sample of runs x (B, 6), in place: ``substeps`` sub-steps of h.

    Inputs u (B, 2) and disturbances d (B, 3) are held over the sample.
    """
    for b in range(x.shape[0]):
        for _ in range(substeps):
            substep(c, lo, hi, x[b], u[b], d[b], h)


@njit(cache=True)
def first_bad(x: Array, lo: Array, hi: Array, tolerance: float) -> tuple[int, int]:
    """(run, 1 non-finite | 2 beyond a stop) of the first bad state of x (B, 6); (-1, 0)."""
    for b in range(x.shape[0]):
        for i in range(6):
            if not math.isfinite(x[b, i]):
                return b, 1
        for i in range(3):
            if x[b, i] < lo[i] - tolerance or x[b, i] > hi[i] + tolerance:
                return b, 2
    return -1, 0


@njit(cache=True)
def mass_matrices(c: Array, q: Array, out: Array) -> None:
    """M(q) of each row of ``q`` (n, 3) into ``out`` (n, 3, 3): mass_entries in a loop."""
    for i in range(q.shape[0]):
        m11, m22, m33, m13, m23 = mass_entries(c, q[i, 0], q[i, 1])
        out[i, 0, 0], out[i, 1, 1], out[i, 2, 2] = m11, m22, m33
        out[i, 0, 2] = out[i, 2, 0] = m13
        out[i, 1, 2] = out[i, 2, 1] = m23
        out[i, 0, 1] = out[i, 1, 0] = 0.0


@njit(cache=True)
def coriolis_vectors(c: Array, q: Array, dq: Array, out: Array) -> None:
    """H = C(q, q') q' of each row of ``q``, ``dq`` (n, 3) into ``out`` (n, 3)."""
    for i in range(q.shape[0]):
        out[i, 0], out[i, 1], out[i, 2] = coriolis(c, q[i, 0], q[i, 1], dq[i, 0], dq[i, 1],
                                                   dq[i, 2])


def constants(rig: object, friction: object) -> Array:
    """The constant vector ``c`` of a Rig and a Friction (heli_core.model)."""
    fv = friction.viscous_n_m_s_per_rad  # type: ignore[attr-defined]
    fc = friction.coulomb_n_m  # type: ignore[attr-defined]
    return np.array([rig.motor_inertia_kg_m2, rig.arm_inertia_kg_m2,  # type: ignore[attr-defined]
                     rig.gravity_moment_n_m, rig.thrust_per_volt_n_per_v,  # type: ignore[attr-defined]
                     rig.arm_body_m, rig.arm_motor_m, fv[0], fv[1], fv[2],  # type: ignore[attr-defined]
                     fc[0], fc[1], fc[2], friction.coulomb_velocity_scale_rad_s],  # type: ignore[attr-defined]
                    dtype=np.float64)


def warm() -> None:
    """Compile every kernel now (``make env``), so no node compiles on its first sample."""
    c = np.array([0.02, 1.07, 0.37, 0.1188, 0.66, 0.18, 0.02, 0.007, 0.02, 0.01, 0.002, 0.01,
                  0.01])
    lo, hi = np.array([-0.48, -0.56, -np.inf]), np.array([0.63, 0.56, np.inf])
    x = np.array([[-0.4, 0.0, 0.0, -1.0, 0.5, 0.2]])
    step(c, lo, hi, x, np.zeros((1, 2)), np.zeros((1, 3)), 0.0025, 4)
    impact(c, x[0], True, False, np.empty(3), np.empty(2))
    first_bad(x, lo, hi, 1e-9)
    mass_matrices(c, x[:, :3].copy(), np.empty((1, 3, 3)))
    coriolis_vectors(c, x[:, :3].copy(), x[:, 3:].copy(), np.empty((1, 3)))


if __name__ == "__main__":
    warm()
