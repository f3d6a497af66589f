"""What following a reference takes, read quasi-statically: the thrust its motion needs.

The rule "authority left to track" (heli_core.scenario) asks it of every reference the loop
follows. Eq. (1) along q_r = [theta_r, 0, psi_r] (the mass step from its time on) gives the
generalised torque Q the motion needs; the sum voltage supplies its elevation row through
Kf La cos(phi) and its travel row through -Kf La sin(phi) cos(theta), so per motor the thrust
(in volts, thrust / Kf) is (Q_theta, -Q_psi / cos(theta_r)) / (2 Kf La), its norm the thrust
and phi = atan2(-Q_psi / cos, Q_theta) the roll. The roll's own dynamics and V_d are left out
(slow circles: a few degrees of roll). Content the loop does not follow is not read here
(heli_core.closed_loop).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from heli_core.model import Friction, Rig, coriolis_vector, gravity, mass_matrix

Array = NDArray[np.float64]


def followed_thrust(rigs: tuple[Rig, Rig], step_time_s: float, friction: Friction,
                    times: Array, pos: Array, vel: Array, acc: Array) -> tuple[Array, Array]:
    """(upward, lateral) thrust volts per motor following q_r (..., 2) needs at ``times``.

    ``rigs``: before and after the mass step at ``step_time_s``.
    """
    zero = np.zeros_like(times)
    q = np.stack([pos[:, 0], zero, pos[:, 1]], axis=-1)
    dq = np.stack([vel[:, 0], zero, vel[:, 1]], axis=-1)
    ddq = np.stack([acc[:, 0], zero, acc[:, 1]], axis=-1)
    need = np.empty((len(times), 3))
    for rig, when in zip(rigs, (times < step_time_s, times >= step_time_s), strict=True):
        torque = (np.einsum("nij,nj->ni", mass_matrix(rig, q), ddq)
                  + coriolis_vector(rig, q, dq) + gravity(rig, q) + friction.torque(dq))
        need[when] = torque[when]
    kf_la = 2.0 * rigs[0].thrust_per_volt_n_per_v * rigs[0].arm_body_m
    return need[:, 0] / kf_la, -need[:, 2] / np.cos(pos[:, 0]) / kf_la
