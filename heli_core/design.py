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

That is the ``sum_difference`` reading (``GainMapping``). The paper says only that the PD
design "is based on a LQR controller"; the alternatives a reader of it and of Quanser's
procedure could take are each a named pure function of (K, u0, Kf La) in ``MAPPINGS``:
- ``without_trim``: Kd_psi = -Kf La K_d[5]/K_d[1], the roll-reference gain in torque units
  without the trim's factor 2 u0 (the travel torque per radian of roll at hover);
- ``per_motor``: K read per motor, not per sum/difference voltage: every gain off one row
  of K (K_front); for Quanser's mirror-symmetric K, Kd_theta, Kp_phi and Kd_phi are half of
  the above, Lambda and the ratios (Kd_psi, the roll reference) unchanged;
- ``closed_loop_poles``: Lambda from the LQR's closed loop: the slowest pole (smallest
  |Re|) of its elevation block [theta, theta', int theta] and of its lateral block [phi,
  psi, phi', psi', int psi] (r = e' + Lambda e slides at -Lambda); the rest as sum_difference.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from heli_core.config import ConfigError
from heli_core.controller_settings import GainMapping
from heli_core.filters import DerivativeFilter
from heli_core.lqr import LqrDesign
from heli_core.nnpd import NnpdGains
from heli_core.pid import PidGains
from heli_core.scenario import LoadedScenario

Array = NDArray[np.float64]


@dataclass(frozen=True)
class Design:
    """Everything the controllers need, computed once from a scenario."""

    lqr: LqrDesign
    pid: PidGains
    nnpd: NnpdGains


def design(loaded: LoadedScenario) -> Design:
    """Design the LQR on the nominal model (no disturbance mass) and derive both controllers."""
    lqr = loaded.lqr_design()
    return Design(lqr=lqr, pid=loaded.pid_gains(lqr), nnpd=nnpd_gains_from_lqr(loaded, lqr))


def checked_design(loaded: LoadedScenario) -> Design:
    """``design``, its failure a ConfigError that names it.

    What the CLI checks before a run and a controller node before it takes new parameters
    (one rule for both). The LQR's own failure is named by ``LoadedScenario.lqr_design``;
    what is left here is the mapping of its gains onto the two controllers.
    """
    try:
        return design(loaded)
    except ConfigError:
        raise
    except (np.linalg.LinAlgError, ValueError) as err:
        raise ConfigError(f"the controllers' design from the LQR fails: {err}") from err


@dataclass(frozen=True)
class PdGains:
    """The NNPD's PD part read off K: Lambda, Kd (torque), Kp_phi, Kd_phi, Kd_psi of eq. 14."""

    lambda_per_s: Array  # (2,)
    kd_n_m_s_per_rad: Array  # (2,)
    kp_roll_volts_per_rad: float
    kd_roll_volts_s_per_rad: float
    roll_ref_rad_per_rad_s: float


def sum_difference(lqr: LqrDesign, kf_la: float) -> PdGains:
    """The mapping of this module's docstring (K in sum/difference voltage coordinates)."""
    return _from_rows(lqr.k[0] + lqr.k[1], lqr.k[0] - lqr.k[1], float(lqr.trim_volts[0]),
                      kf_la)


def without_trim(lqr: LqrDesign, kf_la: float) -> PdGains:
    """sum_difference with Kd_psi = -Kf La K_d[5]/K_d[1] (no factor 2 u0)."""
    g = sum_difference(lqr, kf_la)
    kd = lqr.k[0] - lqr.k[1]
    return PdGains(g.lambda_per_s, np.array([g.kd_n_m_s_per_rad[0], -kf_la * kd[5] / kd[1]]),
                   g.kp_roll_volts_per_rad, g.kd_roll_volts_s_per_rad, g.roll_ref_rad_per_rad_s)


def per_motor(lqr: LqrDesign, kf_la: float) -> PdGains:
    """Every gain off the front motor's row of K (V_s and V_d each read as one motor's)."""
    return _from_rows(lqr.k[0], lqr.k[0], float(lqr.trim_volts[0]), kf_la)


def closed_loop_poles(lqr: LqrDesign, kf_la: float) -> PdGains:
    """sum_difference with Lambda = the slowest closed-loop pole of each block of A - B K."""
    g = sum_difference(lqr, kf_la)
    a_cl = lqr.a - lqr.b @ lqr.k
    lam = np.array([float(np.min(np.abs(np.linalg.eigvals(a_cl[np.ix_(block, block)]).real)))
                    for block in ([0, 3, 6], [1, 2, 4, 5, 7])])
    return PdGains(lam, g.kd_n_m_s_per_rad, g.kp_roll_volts_per_rad, g.kd_roll_volts_s_per_rad,
                   g.roll_ref_rad_per_rad_s)


def _from_rows(ks: Array, kd: Array, u0: float, kf_la: float) -> PdGains:
    """The sum_difference formulas applied to a sum row ``ks`` and a difference row ``kd``."""
    return PdGains(np.array([ks[0] / ks[3], kd[2] / kd[5]]),
                   np.array([kf_la * ks[3], -2.0 * kf_la * u0 * kd[5] / kd[1]]),
                   float(kd[1]), float(kd[4]), float(-kd[5] / kd[1]))


MAPPINGS: dict[GainMapping, Callable[[LqrDesign, float], PdGains]] = {
    GainMapping.SUM_DIFFERENCE: sum_difference, GainMapping.WITHOUT_TRIM: without_trim,
    GainMapping.PER_MOTOR: per_motor, GainMapping.CLOSED_LOOP_POLES: closed_loop_poles}


def nnpd_gains_from_lqr(loaded: LoadedScenario, lqr: LqrDesign) -> NnpdGains:
    """The NNPD's gains: its PD part by the scenario's mapping, its NN settings as given."""
    s, p = loaded.scenario, loaded.parameters.params
    n = s.nnpd
    kf_la = p.thrust_per_volt_n_per_v * p.arm_body_m
    pd = MAPPINGS[n.gain_mapping](lqr, kf_la)
    lam, kd_torque = pd.lambda_per_s, pd.kd_n_m_s_per_rad
    if not (np.all(lam > 0) and np.all(kd_torque > 0) and pd.kp_roll_volts_per_rad > 0
            and pd.kd_roll_volts_s_per_rad > 0):
        raise ConfigError(
            f"the LQR gains do not map ({n.gain_mapping.value}) onto a stable NNPD PD part: "
            f"Lambda={lam.tolist()}, Kd={kd_torque.tolist()}, Kp_phi="
            f"{pd.kp_roll_volts_per_rad}, Kd_phi={pd.kd_roll_volts_s_per_rad}")
    return NnpdGains(
        lambda_per_s=lam, kd_n_m_s_per_rad=kd_torque,
        kp_roll_volts_per_rad=pd.kp_roll_volts_per_rad,
        kd_roll_volts_s_per_rad=pd.kd_roll_volts_s_per_rad,
        roll_ref_rad_per_rad_s=pd.roll_ref_rad_per_rad_s, n_hidden=n.n_hidden,
        f_gain=n.f_gain, g_gain=n.g_gain, e_modification=n.e_modification,
        robust_gain=n.robust_gain, weight_bound=n.weight_bound,
        derivative=DerivativeFilter(n.derivative_cutoff_rad_s, s.sample_time_s,
                                    n.rate_estimate, n.derivative_damping),
        saturation_volts=s.saturation_volts, thrust_per_volt_n_per_v=p.thrust_per_volt_n_per_v,
        arm_body_m=p.arm_body_m, nn_input=n.nn_input, input_units=n.input_units,
        integration=n.integration, robust_term=n.robust_term)
