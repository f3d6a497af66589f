"""Linearisation of the project's own model and the 8-state LQR with integrators.

The design follows Quanser's procedure (paper §4, MODEL_NOTES §4): linearise eq. (1) at a
hover trim, add integrators on elevation and travel, solve the continuous-time algebraic
Riccati equation with scipy, and use u = u_trim - K (x - x_ref).
Internal state order: x = [theta, phi, psi, theta', phi', psi', int theta, int psi].
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg
from numpy.typing import NDArray

from heli_core.config import ConfigError, require
from heli_core.model import NO_FRICTION, Friction, Rig, accelerations, input_map, mass_matrix
from heli_core.settings import LqrSettings

Array = NDArray[np.float64]

STATE_NAMES = ("theta", "phi", "psi", "dtheta", "dphi", "dpsi", "int_theta", "int_psi")


def linearize(rig: Rig, friction: Friction, elevation_rad: float = 0.0
              ) -> tuple[Array, Array, Array]:
    """(A, B, u_trim) of eq. (1) at the hover trim q = [elevation, 0, 0], q' = 0.

    At an equilibrium with q' = 0 the Coriolis term and its first derivatives vanish and the
    residual T Kf V - G is zero, so dq''/dq = M^-1 d(T Kf V - G)/dq and dq''/dV = M^-1 T Kf.
    The partials of T and G are analytic; Coulomb friction has no derivative at rest and is
    left out (viscous friction enters as -M^-1 Fv).
    """
    q0 = np.array([elevation_rad, 0.0, 0.0])
    v0 = rig.hover_volts(elevation_rad)
    u0 = np.array([v0, v0])
    residual = accelerations(rig, Friction(), q0, np.zeros(3), u0)
    if np.max(np.abs(residual)) > 1e-9:
        raise ConfigError(f"trim at elevation {elevation_rad} rad is not an equilibrium")
    th = elevation_rad
    la, lh, kf = rig.arm_body_m, rig.arm_motor_m, rig.thrust_per_volt_n_per_v
    # d(T Kf V)/dq at phi = 0: columns theta, phi, psi.
    d_tv = np.zeros((3, 3))
    d_tv[2, 0] = kf * lh * np.cos(th) * (u0[0] - u0[1])
    d_tv[2, 1] = -kf * la * np.cos(th) * (u0[0] + u0[1])
    d_g = np.zeros((3, 3))
    d_g[0, 0] = -rig.gravity_moment_n_m * np.sin(th)
    m_inv = np.linalg.inv(mass_matrix(rig, q0))
    a = np.zeros((6, 6))
    a[:3, 3:] = np.eye(3)
    a[3:, :3] = m_inv @ (d_tv - d_g)
    a[3:, 3:] = -m_inv @ np.diag(friction.viscous_n_m_s_per_rad)
    b = np.zeros((6, 2))
    b[3:, :] = m_inv @ input_map(rig, q0)
    return a, b, u0


def augment_with_integrators(a: Array, b: Array) -> tuple[Array, Array]:
    """Add int(theta - theta_r) and int(psi - psi_r) as states 7 and 8."""
    aa = np.zeros((8, 8))
    aa[:6, :6] = a
    aa[6, 0] = 1.0
    aa[7, 2] = 1.0
    bb = np.zeros((8, 2))
    bb[:6] = b
    return aa, bb


def lqr_gain(a: Array, b: Array, q: Array, r: Array) -> Array:
    """Continuous-time LQR gain K = R^-1 B^T P, P from scipy's CARE solver."""
    p = scipy.linalg.solve_continuous_are(a, b, q, r)
    return np.asarray(np.linalg.solve(r, b.T @ p))


def weights_in_internal_order(weights: tuple[float, ...], order: tuple[str, ...]) -> Array:
    """Diagonal weights given in ``order`` (names from STATE_NAMES) as the internal diagonal."""
    require(len(weights) == len(STATE_NAMES),
            f"Q needs {len(STATE_NAMES)} weights, got {len(weights)}")
    require(sorted(order) == sorted(STATE_NAMES),
            f"q_state_order must name each of {list(STATE_NAMES)} once, got {list(order)}")
    require(all(w >= 0.0 for w in weights), f"Q weights must be >= 0, got {list(weights)}")
    by_name = dict(zip(order, weights, strict=True))
    return np.diag([by_name[n] for n in STATE_NAMES])


@dataclass(frozen=True)
class LqrDesign:
    """Result of the design: linear model, gain and closed-loop poles."""

    a: Array
    b: Array
    q: Array
    r: Array
    k: Array  # (2, 8): [V_front, V_rear] per internal state
    trim_volts: Array  # (2,)

    @property
    def closed_loop_poles(self) -> Array:
        """Eigenvalues of A - B K, sorted by real part."""
        poles = np.linalg.eigvals(self.a - self.b @ self.k)
        return np.asarray(poles[np.argsort(poles.real)])


def design_lqr(rig: Rig, friction: Friction, q_weights: tuple[float, ...],
               q_state_order: tuple[str, ...], r_weights: tuple[float, float]) -> LqrDesign:
    """The 8-state LQR of paper §4 on the linearised model of ``rig``."""
    require(len(r_weights) == 2 and all(w > 0.0 for w in r_weights),
            f"R needs 2 weights > 0, got {list(r_weights)}")
    a6, b6, u0 = linearize(rig, friction)
    a, b = augment_with_integrators(a6, b6)
    q = weights_in_internal_order(q_weights, q_state_order)
    r = np.diag(r_weights)
    return LqrDesign(a=a, b=b, q=q, r=r, k=lqr_gain(a, b, q, r), trim_volts=u0)


def design_lqr_with(rig: Rig, friction: Friction, settings: LqrSettings) -> LqrDesign:
    """``design_lqr`` with a scenario's settings: friction in the model only when asked."""
    return design_lqr(rig, friction if settings.design_with_friction else NO_FRICTION,
                      settings.q_weights, settings.q_state_order, settings.r_weights)
