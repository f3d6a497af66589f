"""From a scenario to the controllers' gains: the LQR design and the LQR -> NNPD mapping.

The NNPD's PD gains are read off the same K in sum/difference voltage coordinates
(V_s = V_f + V_r, V_d = V_f - V_r), with K_s = K_front + K_rear and K_d = K_front - K_rear,
indices in the internal state order [theta, phi, psi, theta', phi', psi', int theta, int psi].
With e = x_ref - x the LQR reads
    V_s = 2 u0 + K_s[0] e_theta + K_s[3] e_theta' (+ integral)
    V_d = -K_d[1] phi - K_d[4] phi' + K_d[5] (e_psi' + (K_d[2]/K_d[5]) e_psi)
so, matching eqs. (5), (9), (10), (12) and (14):
    Lambda_theta = K_s[0]/K_s[3]          Kd_theta = Kf La K_s[3]   (V_s = T_bar^+ tau)
    Lambda_psi   = K_d[2]/K_d[5]
    Kp_phi = K_d[1]    Kd_phi = K_d[4]    Kd_psi (eq. 14) = -K_d[5]/K_d[1]
The minus sign in Kd_psi is eq. (12)'s -phi_r. Kd_psi in the torque matrix Kd of eq. (9) is the
travel torque the LQR's roll loop makes per unit r_psi: the roll settles at -phi_r, and
d(tau_psi)/d(phi) = -2 Kf La u0 at the trim, so Kd_psi,torque = -2 Kf La u0 K_d[5]/K_d[1].
The NNPD has no integrator and no trim: the NN has to learn gravity (paper §3.3).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from heli_core.config import ConfigError
from heli_core.filters import DerivativeFilter
from heli_core.lqr import LqrDesign, design_lqr
from heli_core.model import NO_FRICTION, Rig
from heli_core.nnpd import NnpdGains
from heli_core.pid import PidGains
from heli_core.scenario import LoadedScenario


@dataclass(frozen=True)
class Design:
    """Everything the controllers need, computed once from a scenario."""

    lqr: LqrDesign
    pid: PidGains
    nnpd: NnpdGains


def design(loaded: LoadedScenario) -> Design:
    """Design the LQR on the nominal model (no disturbance mass) and derive both controllers."""
    s, p = loaded.scenario, loaded.parameters.params
    rig = Rig.from_params(p)
    friction = s.friction if s.lqr.design_with_friction else NO_FRICTION
    lqr = design_lqr(rig, friction, s.lqr.q_weights, s.lqr.q_state_order, s.lqr.r_weights)
    pid = PidGains(
        k=lqr.k, trim_volts=lqr.trim_volts,
        derivative=DerivativeFilter(s.pid.derivative_cutoff_rad_s, s.sample_time_s),
        saturation_volts=s.saturation_volts, feed_reference_rates=s.pid.feed_reference_rates)
    return Design(lqr=lqr, pid=pid, nnpd=nnpd_gains_from_lqr(loaded, lqr))


def nnpd_gains_from_lqr(loaded: LoadedScenario, lqr: LqrDesign) -> NnpdGains:
    """The mapping in this module's docstring."""
    s, p = loaded.scenario, loaded.parameters.params
    ks = lqr.k[0] + lqr.k[1]
    kd = lqr.k[0] - lqr.k[1]
    kf_la = p.thrust_per_volt_n_per_v * p.arm_body_m
    u0 = float(lqr.trim_volts[0])
    kd_psi_torque = -2.0 * kf_la * u0 * kd[5] / kd[1]
    lam = np.array([ks[0] / ks[3], kd[2] / kd[5]])
    kd_torque = np.array([kf_la * ks[3], kd_psi_torque])
    if not (np.all(lam > 0) and np.all(kd_torque > 0) and kd[1] > 0 and kd[4] > 0):
        raise ConfigError(
            "the LQR gains do not map onto a stable NNPD PD part: "
            f"Lambda={lam.tolist()}, Kd={kd_torque.tolist()}, Kp_phi={kd[1]}, Kd_phi={kd[4]}")
    n = s.nnpd
    return NnpdGains(
        lambda_per_s=lam, kd_n_m_s_per_rad=kd_torque,
        kp_roll_volts_per_rad=float(kd[1]), kd_roll_volts_s_per_rad=float(kd[4]),
        roll_ref_rad_per_rad_s=float(-kd[5] / kd[1]), n_hidden=n.n_hidden,
        f_gain=n.f_gain, g_gain=n.g_gain, e_modification=n.e_modification,
        robust_gain=n.robust_gain, weight_bound=n.weight_bound,
        derivative=DerivativeFilter(n.derivative_cutoff_rad_s, s.sample_time_s),
        saturation_volts=s.saturation_volts, thrust_per_volt_n_per_v=p.thrust_per_volt_n_per_v,
        arm_body_m=p.arm_body_m)
