"""The NNPD controller: two-layer NN + PD + robust term (paper §3, Lewis 1999).

Per sample, with q_bar = [theta, psi] and rates from the filtered derivative of the angles:
    e = q_bar_r - q_bar                                    (4)
    r = e' + Lambda e                                      (5)
    x = [1, e, e', q_bar_r, q_bar_r', q_bar_r'']           (NN input with bias, §3.2)
    f_hat = W^T sigma_aug(V^T x), sigma_aug = [1, sigma]   (15)-(19), sigmoid (16)
    tau_bar = f_hat + Kd r - tau_r,
    tau_r = -kz (||Z||_F + Z_M) r                          (9), (33)
    V_s = T_bar(q)^+ tau_bar                               (10)
    phi_r = Kd_psi r_psi                                   (14)
    V_d = Kp_phi (-phi_r - phi) - Kd_phi phi'              (12)
    W' = F (sigma - sigma' V^T x) r^T - k ||r|| F W        (34)
    V' = G x (sigma'^T W r)^T - k ||r|| G V                (35)
The weight laws are integrated with forward Euler over the sample, after the output is
computed with the current weights. ||Z_tilde||_F in (33) is unknown; as in Lewis's
implementations the estimate ||Z_hat||_F is used. With W(0) = 0 the NN is out of the loop
and the output equals the PD part (the paper relies on this).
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

N_OUTPUTS = 2  # [theta, psi]
N_INPUTS = 11  # 1 + e(2) + e'(2) + q_r(2) + q_r'(2) + q_r''(2)


@dataclass(frozen=True)
class NnpdGains:
    """Gains of the NNPD; the PD part is read off the LQR (see heli_core.design)."""

    lambda_per_s: Array  # (2,) Lambda = diag(Lambda_theta, Lambda_psi), eq. (5)
    kd_n_m_s_per_rad: Array  # (2,) Kd = diag(Kd_theta, Kd_psi), eq. (9)
    kp_roll_volts_per_rad: float  # Kp_phi, eq. (12)
    kd_roll_volts_s_per_rad: float  # Kd_phi, eq. (12)
    roll_ref_rad_per_rad_s: float  # Kd_psi of eq. (14): roll reference per unit r_psi
    n_hidden: int  # N_h
    f_gain: float  # F = f_gain I
    g_gain: float  # G = g_gain I
    e_modification: float  # k
    robust_gain: float  # k_z
    weight_bound: float  # Z_M
    derivative: DerivativeFilter
    saturation_volts: float
    thrust_per_volt_n_per_v: float
    arm_body_m: float

    def __post_init__(self) -> None:
        require(np.shape(self.lambda_per_s) == (2,) and bool(np.all(self.lambda_per_s > 0)),
                f"Lambda must be 2 values > 0, got {self.lambda_per_s!r}")
        require(np.shape(self.kd_n_m_s_per_rad) == (2,)
                and bool(np.all(self.kd_n_m_s_per_rad > 0)),
                f"Kd must be 2 values > 0, got {self.kd_n_m_s_per_rad!r}")
        require(self.kp_roll_volts_per_rad > 0 and self.kd_roll_volts_s_per_rad > 0,
                "Kp_phi and Kd_phi must be > 0 (eq. 13 is stable only then)")
        require(self.n_hidden >= 1, f"n_hidden must be >= 1, got {self.n_hidden}")
        for name in ("f_gain", "g_gain"):
            require(getattr(self, name) > 0, f"{name} must be > 0 (F, G positive definite)")
        for name in ("e_modification", "robust_gain", "weight_bound"):
            require(getattr(self, name) >= 0, f"{name} must be >= 0")
        require(self.saturation_volts > 0, "saturation_volts must be > 0")


@dataclass(frozen=True)
class NnpdState:
    """Rate filter and NN weights; weights are controller state (they adapt on line)."""

    rates: DerivativeState
    w: Array  # (..., N_h + 1, 2): hidden (with bias unit) to outputs
    v: Array  # (..., 11, N_h): inputs (with bias) to hidden

    @classmethod
    def initial(cls, g: NnpdGains, first_angles_rad: Array,
                v_init: Array | None = None) -> NnpdState:
        """W(0) = 0; V(0) = 0 unless given (paper §3.3: zero weights, PD alone at first)."""
        angles = np.asarray(first_angles_rad, dtype=float)
        batch = angles.shape[:-1]
        v = np.zeros(batch + (N_INPUTS, g.n_hidden)) if v_init is None else np.array(v_init)
        require(v.shape == batch + (N_INPUTS, g.n_hidden), f"V(0) must have shape "
                f"{batch + (N_INPUTS, g.n_hidden)}, got {v.shape}")
        return cls(DerivativeState.at_rest(angles), np.zeros(batch + (g.n_hidden + 1, 2)), v)


@dataclass(frozen=True)
class NnpdOutput:
    """Command and the parts it is made of, for recording and figures."""

    volts: Array  # (..., 2) [V_front, V_rear], saturated
    nn_torque_n_m: Array  # (..., 2) f_hat
    nn_volts: Array  # (...,) NN's contribution to V_s: T_bar^+ f_hat
    filtered_error: Array  # (..., 2) r


def sigmoid(z: Array) -> Array:
    """Eq. (16)."""
    return np.asarray(1.0 / (1.0 + np.exp(-z)))


def nn_forward(w: Array, v: Array, x: Array) -> tuple[Array, Array, Array]:
    """(f_hat, sigma_aug, z) for input x (..., 11): f_hat = W^T [1, sigma(V^T x)]."""
    z = np.einsum("...nh,...n->...h", v, x)
    sig = sigmoid(z)
    sig_aug = np.concatenate([np.ones(sig.shape[:-1] + (1,)), sig], axis=-1)
    return np.einsum("...hm,...h->...m", w, sig_aug), sig_aug, z


def weight_rates(g: NnpdGains, w: Array, v: Array, x: Array, r: Array) -> tuple[Array, Array]:
    """(W', V') of eqs. (34)-(35) with F = f_gain I, G = g_gain I."""
    _, sig_aug, z = nn_forward(w, v, x)
    sig = sig_aug[..., 1:]
    dsig = sig * (1.0 - sig)  # diagonal of sigma' (eq. 23)
    # sigma_hat - sigma_hat' V^T x; the bias unit has zero slope.
    corrected = sig_aug - np.concatenate([np.zeros(z.shape[:-1] + (1,)), dsig * z], axis=-1)
    r_norm = np.linalg.norm(r, axis=-1)[..., None, None]
    dw = g.f_gain * (np.einsum("...h,...m->...hm", corrected, r)
                     - g.e_modification * r_norm * w)
    back = dsig * np.einsum("...hm,...m->...h", w, r)[..., 1:]  # sigma'^T W r
    dv = g.g_gain * (np.einsum("...n,...h->...nh", x, back) - g.e_modification * r_norm * v)
    return dw, dv


def nn_input(e: Array, de: Array, ref_pos: Array, ref_vel: Array, ref_acc: Array) -> Array:
    """X = [1, e, e', q_r, q_r', q_r''] (..., 11)."""
    return np.concatenate([np.ones(e.shape[:-1] + (1,)), e, de, ref_pos, ref_vel, ref_acc],
                          axis=-1)


def t_bar(g: NnpdGains, theta: Array, phi: Array) -> Array:
    """T_bar(q) (..., 2): the theta and psi rows of T(q) Kf acting on V_s (MODEL_NOTES §2).

    V_s = T_bar^+ tau_bar (eq. 10) is the pseudo-inverse of this column.
    """
    kf_la = g.thrust_per_volt_n_per_v * g.arm_body_m
    return np.stack([kf_la * np.cos(phi), -kf_la * np.sin(phi) * np.cos(theta)], axis=-1)


def nnpd_step(g: NnpdGains, s: NnpdState, angles_rad: Array, ref_pos: Array, ref_vel: Array,
              ref_acc: Array, dt_s: float) -> tuple[NnpdState, NnpdOutput]:
    """One sample: measured [theta, phi, psi], reference [theta, psi] with two derivatives."""
    rates_state, rates = derivative_step(g.derivative, s.rates, angles_rad)
    theta, phi = angles_rad[..., 0], angles_rad[..., 1]
    q_bar = np.stack([angles_rad[..., 0], angles_rad[..., 2]], axis=-1)
    dq_bar = np.stack([rates[..., 0], rates[..., 2]], axis=-1)
    e = ref_pos - q_bar
    de = ref_vel - dq_bar
    r = de + g.lambda_per_s * e
    x = nn_input(e, de, ref_pos, ref_vel, ref_acc)
    f_hat, _, _ = nn_forward(s.w, s.v, x)
    z_norm = np.sqrt(np.sum(s.w**2, axis=(-2, -1)) + np.sum(s.v**2, axis=(-2, -1)))
    tau_robust = -g.robust_gain * (z_norm + g.weight_bound)[..., None] * r
    tau_bar = f_hat + g.kd_n_m_s_per_rad * r - tau_robust
    column = t_bar(g, theta, phi)
    t_norm2 = np.sum(column**2, axis=-1)
    v_sum = np.sum(column * tau_bar, axis=-1) / t_norm2  # pseudo-inverse of a column
    nn_volts = np.sum(column * f_hat, axis=-1) / t_norm2
    roll_ref = g.roll_ref_rad_per_rad_s * r[..., 1]
    v_diff = (g.kp_roll_volts_per_rad * (-roll_ref - phi)
              - g.kd_roll_volts_s_per_rad * rates[..., 1])
    volts = np.stack([(v_sum + v_diff) / 2.0, (v_sum - v_diff) / 2.0], axis=-1)
    volts = np.clip(volts, -g.saturation_volts, g.saturation_volts)
    dw, dv = weight_rates(g, s.w, s.v, x, r)
    new_state = NnpdState(rates_state, s.w + dt_s * dw, s.v + dt_s * dv)
    return new_state, NnpdOutput(volts, f_hat, nn_volts, r)


def nnpd_bumpless_state(g: NnpdGains, s: NnpdState, angles_rad: Array, ref_pos: Array,
                        ref_vel: Array, ref_acc: Array, volts_now: Array) -> NnpdState:
    """State from which the next nnpd_step continues the sum voltage of ``volts_now``.

    The NN's output bias weights (the row of W on the bias unit) play the integrator's part:
    they are set so that V_s = T_bar^+ tau_bar equals V_front + V_rear of ``volts_now``
    (adding T_bar * dV to f_hat moves V_s by dV). V_d comes from the roll PD and follows its
    own law. Iterating absorbs the small change of ||Z||_F in the robust term.
    """
    target_sum = float(np.sum(volts_now))
    column = t_bar(g, np.asarray(angles_rad[0]), np.asarray(angles_rad[1]))
    w = s.w.copy()
    for _ in range(20):  # a contraction: ||Z||_F moves little with the bias row
        now = _sum_voltage(g, NnpdState(s.rates, w, s.v), angles_rad, ref_pos, ref_vel, ref_acc)
        if abs(target_sum - now) < 1e-12:
            break
        w[0] = w[0] + column * (target_sum - now)
    return NnpdState(s.rates, w, s.v)


def _sum_voltage(g: NnpdGains, s: NnpdState, angles_rad: Array, ref_pos: Array, ref_vel: Array,
                 ref_acc: Array) -> float:
    """V_s of eq. (10) before saturation, for the measurement the next step will see."""
    from dataclasses import replace
    _, out = nnpd_step(replace(g, saturation_volts=1e9), s, angles_rad, ref_pos, ref_vel,
                       ref_acc, 0.0)
    return float(np.sum(out.volts))


@dataclass(frozen=True)
class NnpdLaw:
    """The NNPD as a ControlLaw (heli_core.law)."""

    gains: NnpdGains
    initial_input_weight_scale: float = 0.0  # V(0) ~ U(-s, s); 0: V(0) = 0 (paper §3.3)

    def initial(self, first_angles_rad: Array, rng: Any) -> NnpdState:
        """W(0) = 0; V(0) = 0 or uniform from ``rng`` (one generator per run for a batch)."""
        v0 = None
        if self.initial_input_weight_scale > 0.0:
            scale, shape = self.initial_input_weight_scale, (N_INPUTS, self.gains.n_hidden)
            v0 = (np.stack([r.uniform(-scale, scale, shape) for r in rng])
                  if isinstance(rng, list) else rng.uniform(-scale, scale, shape))
        return NnpdState.initial(self.gains, first_angles_rad, v0)

    def observe(self, state: NnpdState, angles_rad: Array) -> NnpdState:
        """Keep the rate filter warm; the weights wait."""
        rates, _ = derivative_step(self.gains.derivative, state.rates, angles_rad)
        return NnpdState(rates, state.w, state.v)

    def take_over(self, state: NnpdState, angles_rad: Array, ref: Reference,
                  volts_now: Array) -> NnpdState:
        """The NN's output bias back-calculated so V_s continues ``volts_now``."""
        return nnpd_bumpless_state(self.gains, state, angles_rad, ref.pos, ref.vel, ref.acc,
                                   volts_now)

    def step(self, state: NnpdState, angles_rad: Array, ref: Reference, dt_s: float
             ) -> tuple[NnpdState, LawOutput]:
        """nnpd_step as a law."""
        new, out = nnpd_step(self.gains, state, angles_rad, ref.pos, ref.vel, ref.acc, dt_s)
        return new, LawOutput(out.volts, out.nn_volts)

    def diagnostics(self, state: NnpdState) -> dict[str, str]:
        """The weight norms (bounded by the e-modification, Theorem 1)."""
        w_norm, v_norm = float(np.linalg.norm(state.w)), float(np.linalg.norm(state.v))
        return {"nn_w_norm": f"{w_norm:.4f}", "nn_v_norm": f"{v_norm:.4f}",
                "nn_z_norm": f"{np.hypot(w_norm, v_norm):.4f}"}
