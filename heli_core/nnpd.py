"""The NNPD controller: two-layer NN + PD + robust term (paper §3, Lewis 1999).

Per sample, with q_bar = [theta, psi] and rates from the filtered derivative of the angles:
    e = q_bar_r - q_bar                                    (4)
    r = e' + Lambda e                                      (5)
    x = [1, e, e', q_bar_r, q_bar_r', q_bar_r''] c         (NN input with bias, §3.2)
    f_hat = W^T sigma_aug(V^T x), sigma_aug = [1, sigma]   (15)-(19), sigmoid (16)
    tau_bar = f_hat + Kd r - tau_r,
    tau_r = -kz (alpha ||Z_hat||_F + beta Z_M) r           (9), (33)
    V_s = T_bar(q)^+ tau_bar                               (10)
    phi_r = Kd_psi r_psi                                   (14)
    V_d = Kp_phi (-phi_r - phi) - Kd_phi phi'              (12)
    W' = F (sigma - sigma' V^T x) r^T - k ||r|| F W        (34)
    V' = G x (sigma'^T W r)^T - k ||r|| G V                (35)
The paper leaves four things open here; each is a setting (``NnpdGains``, scenario ``nnpd.``):
- ``NnInput``: Lewis's full input, or the tracking errors alone (the reference entries 0);
- ``NnInputUnits``: the scale c of the inputs: radians (1), degrees (180/pi), or normalised
  so that 90 deg (or deg/s, deg/s^2) is 1 (2/pi);
- ``WeightIntegration``: how (34)-(35) are integrated over the sample, after the output is
  computed with the current weights: forward Euler, or exact for their linear part (the
  e-modification -k ||r|| F W is linear in W with r held over the sample);
- ``RobustTerm``: ||Z_tilde||_F in (33) is unknown. ``estimate_norm`` (alpha, beta) = (1, 1)
  uses ||Z_hat||_F as Lewis's implementations do; ``bound_only`` (0, 1) keeps Z_M alone;
  ``error_bound`` (1, 2) bounds ||Z_tilde|| <= ||Z_hat|| + Z_M.
With W(0) = 0 the NN is out of the loop and the output equals the PD part (the paper relies
on this). The network and its weight laws (15)-(19), (34)-(35) are heli_core.neural_net.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numba import njit
from numpy.typing import NDArray

from heli_core.config import require
from heli_core.filters import DerivativeFilter, DerivativeState, derivative_step, filter_sample
from heli_core.neural_net import (
    N_INPUTS,
    forward_into,
    integrate_into,
    nn_forward,
    rates_into,
)
from heli_core.signals import LawOutput, Reference

Array = NDArray[np.float64]

N_OUTPUTS = 2  # [theta, psi]


class NnInput(enum.Enum):
    """Which signals the NN sees (this module's docstring)."""

    FULL = "full"  # [1, e, e', q_r, q_r', q_r''] (Lewis 1999, paper §3.2)
    ERRORS = "errors"  # [1, e, e'], the reference entries held at 0


class NnInputUnits(enum.Enum):
    """The scale of the NN's inputs (the bias stays 1)."""

    RADIANS = "radians"
    DEGREES = "degrees"
    NORMALISED = "normalised"  # 90 deg -> 1

    @property
    def scale(self) -> float:
        """c: the factor on every input but the bias."""
        return {"radians": 1.0, "degrees": 180.0 / math.pi, "normalised": 2.0 / math.pi}[
            self.value]


class WeightIntegration(enum.Enum):
    """How the weight laws (34)-(35) are integrated over one sample."""

    EULER = "euler"
    EXACT_LINEAR = "exact_linear"


class RobustTerm(enum.Enum):
    """The reading of ||Z_tilde||_F in (33): kz (alpha ||Z_hat|| + beta Z_M), (alpha, beta)."""

    ESTIMATE_NORM = "estimate_norm"
    BOUND_ONLY = "bound_only"
    ERROR_BOUND = "error_bound"

    @property
    def weights(self) -> tuple[float, float]:
        """(alpha, beta)."""
        return {"estimate_norm": (1.0, 1.0), "bound_only": (0.0, 1.0),
                "error_bound": (1.0, 2.0)}[self.value]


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
    nn_input: NnInput = NnInput.FULL
    input_units: NnInputUnits = NnInputUnits.RADIANS
    integration: WeightIntegration = WeightIntegration.EULER
    robust_term: RobustTerm = RobustTerm.ESTIMATE_NORM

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
        object.__setattr__(self, "kernel_parameters", np.array([
            *self.lambda_per_s, *self.kd_n_m_s_per_rad, self.kp_roll_volts_per_rad,
            self.kd_roll_volts_s_per_rad, self.roll_ref_rad_per_rad_s, self.f_gain, self.g_gain,
            self.e_modification, self.robust_gain, self.weight_bound, *self.robust_term.weights,
            self.saturation_volts, self.thrust_per_volt_n_per_v * self.arm_body_m,
            self.input_units.scale, 1.0 if self.nn_input is NnInput.FULL else 0.0,
            1.0 if self.integration is WeightIntegration.EXACT_LINEAR else 0.0], dtype=float))

    kernel_parameters: Array = field(init=False, repr=False, compare=False)  # for _step


@dataclass(frozen=True)
class NnpdState:
    """Rate filter and NN weights; weights are controller state (they adapt on line)."""

    rates: DerivativeState
    w: Array  # (..., N_h + 1, 2): hidden (with bias unit) to outputs
    v: Array  # (..., 11, N_h): inputs (with bias) to hidden

    @classmethod
    def initial(cls, g: NnpdGains, first_angles_rad: Array, v_init: Array | None = None,
                w_init: Array | None = None) -> NnpdState:
        """W(0) = 0 and V(0) = 0 unless given (paper §3.3: zero weights, PD alone at first)."""
        angles = np.asarray(first_angles_rad, dtype=float)
        batch = angles.shape[:-1]
        v = np.zeros(batch + (N_INPUTS, g.n_hidden)) if v_init is None else np.array(v_init)
        w = np.zeros(batch + (g.n_hidden + 1, 2)) if w_init is None else np.array(w_init)
        require(v.shape == batch + (N_INPUTS, g.n_hidden), f"V(0) must have shape "
                f"{batch + (N_INPUTS, g.n_hidden)}, got {v.shape}")
        require(w.shape == batch + (g.n_hidden + 1, 2), f"W(0) must have shape "
                f"{batch + (g.n_hidden + 1, 2)}, got {w.shape}")
        return cls(DerivativeState.at_rest(angles), w, v)


@dataclass(frozen=True)
class NnpdOutput:
    """Command and the parts it is made of, for recording and figures."""

    volts: Array  # (..., 2) [V_front, V_rear], saturated
    nn_torque_n_m: Array  # (..., 2) f_hat
    nn_volts: Array  # (...,) NN's contribution to V_s: T_bar^+ f_hat
    filtered_error: Array  # (..., 2) r


@njit(cache=True)
def _step(prm: Array, fc: Array, angles: Array, rp: Array, rv: Array, ra: Array,
          memory: Array, w: Array, v: Array, dt: float, volts: Array, nn_volts: Array,
          f_out: Array, r_out: Array) -> None:
    """One sample of B runs, state (memory, w, v) updated in place.

    prm: Lambda (2), Kd (2), Kp_phi, Kd_phi, Kd_psi (roll reference), F, G, k, k_z, Z_M,
    robust alpha, beta, saturation, Kf La, input scale c, reference inputs (1/0), exact
    integration (1/0); fc: the rate estimate's coefficients, memory (B, 4, 3) its state. The
    equations are this module's docstring.
    """
    n_b, n_in, n_h = v.shape[0], v.shape[1], v.shape[2]
    x, z, sig_aug, f_hat = np.empty(n_in), np.empty(n_h), np.empty(n_h + 1), np.empty(2)
    dw, dv = np.empty((n_h + 1, 2)), np.empty((n_in, n_h))
    rates = np.empty(3)
    c_in, c_ref = prm[16], prm[16] * prm[17]
    for b in range(n_b):
        for i in range(3):
            rates[i] = filter_sample(fc, memory[b], angles[b, i], i)
        theta, phi = angles[b, 0], angles[b, 1]
        e0, e1 = rp[b, 0] - angles[b, 0], rp[b, 1] - angles[b, 2]  # (4)
        de0, de1 = rv[b, 0] - rates[0], rv[b, 1] - rates[2]
        r0, r1 = de0 + prm[0] * e0, de1 + prm[1] * e1  # (5)
        x[0], x[1], x[2], x[3], x[4] = 1.0, c_in * e0, c_in * e1, c_in * de0, c_in * de1
        x[5], x[6], x[7], x[8] = c_ref * rp[b, 0], c_ref * rp[b, 1], c_ref * rv[b, 0], \
            c_ref * rv[b, 1]
        x[9], x[10] = c_ref * ra[b, 0], c_ref * ra[b, 1]
        forward_into(w[b], v[b], x, z, sig_aug, f_hat)
        z_norm = math.sqrt(np.sum(w[b] ** 2) + np.sum(v[b] ** 2))
        robust = prm[10] * (prm[12] * z_norm + prm[13] * prm[11])  # -tau_r / r, eq. (33)
        tau0 = f_hat[0] + prm[2] * r0 + robust * r0  # eq. (9)
        tau1 = f_hat[1] + prm[3] * r1 + robust * r1
        c0, c1 = prm[15] * math.cos(phi), -prm[15] * math.sin(phi) * math.cos(theta)  # T_bar
        norm2 = c0 * c0 + c1 * c1
        v_sum = (c0 * tau0 + c1 * tau1) / norm2  # eq. (10), pseudo-inverse of a column
        nn_volts[b] = (c0 * f_hat[0] + c1 * f_hat[1]) / norm2
        roll_ref = prm[6] * r1  # eq. (14)
        v_diff = prm[4] * (-roll_ref - phi) - prm[5] * rates[1]  # eq. (12)
        sat = prm[14]
        volts[b, 0] = min(max(0.5 * (v_sum + v_diff), -sat), sat)
        volts[b, 1] = min(max(0.5 * (v_sum - v_diff), -sat), sat)
        f_out[b, 0], f_out[b, 1], r_out[b, 0], r_out[b, 1] = f_hat[0], f_hat[1], r0, r1
        rates_into(prm[7], prm[8], prm[9], w[b], v[b], x, r0, r1, z, sig_aug, dw, dv)
        integrate_into(prm[7], prm[8], prm[9], prm[18] > 0.5, w[b], v[b],
                   math.sqrt(r0 * r0 + r1 * r1), dw, dv, dt)  # after the output


def weight_rates(g: NnpdGains, w: Array, v: Array, x: Array, r: Array) -> tuple[Array, Array]:
    """(W', V') of eqs. (34)-(35) for one run, with F = f_gain I, G = g_gain I."""
    w, v, x = (np.asarray(a, dtype=float) for a in (w, v, x))
    _, sig_aug, z = nn_forward(w, v, x)
    dw, dv = np.empty_like(w), np.empty_like(v)
    rates_into(g.f_gain, g.g_gain, g.e_modification, w, v, x, float(r[0]), float(r[1]), z,
           sig_aug, dw, dv)
    return dw, dv


def integrate_weights(g: NnpdGains, w: Array, v: Array, x: Array, r: Array, dt_s: float
                      ) -> tuple[Array, Array]:
    """(W, V) one sample later under (34)-(35), integrated as ``g.integration`` says."""
    w, v = np.array(w, dtype=float), np.array(v, dtype=float)
    dw, dv = weight_rates(g, w, v, x, r)
    integrate_into(g.f_gain, g.g_gain, g.e_modification,
               g.integration is WeightIntegration.EXACT_LINEAR, w, v,
               float(np.hypot(r[0], r[1])), dw, dv, dt_s)
    return w, v


def t_bar(g: NnpdGains, theta: Array, phi: Array) -> Array:
    """T_bar(q) (..., 2): the theta and psi rows of T(q) Kf acting on V_s (MODEL_NOTES §2).

    V_s = T_bar^+ tau_bar (eq. 10) is the pseudo-inverse of this column.
    """
    kf_la = g.thrust_per_volt_n_per_v * g.arm_body_m
    return np.stack([kf_la * np.cos(phi), -kf_la * np.sin(phi) * np.cos(theta)], axis=-1)


def _batch(a: Array, width: tuple[int, ...]) -> Array:
    """A writable contiguous float64 copy shaped (B, *width)."""
    return np.array(a, dtype=float).reshape((-1, *width))


def nnpd_step(g: NnpdGains, s: NnpdState, angles_rad: Array, ref_pos: Array, ref_vel: Array,
              ref_acc: Array, dt_s: float) -> tuple[NnpdState, NnpdOutput]:
    """One sample: measured [theta, phi, psi], reference [theta, psi] with two derivatives.

    Shapes (..., 3) and (..., 2); the compiled _step does the arithmetic, one run at a time.
    """
    batch = np.shape(angles_rad)[:-1]
    angles = _batch(angles_rad, (3,))
    n = len(angles)
    rp, rv, ra = (_batch(a, (2,)) if np.size(a) == 2 * n else
                  np.array(np.broadcast_to(np.reshape(a, (-1, 2)), (n, 2)), dtype=float)
                  for a in (ref_pos, ref_vel, ref_acc))
    memory = s.rates.stacked(3)
    w, v = _batch(s.w, np.shape(s.w)[-2:]), _batch(s.v, np.shape(s.v)[-2:])
    volts, nn_volts, f_hat, r = np.empty((n, 2)), np.empty(n), np.empty((n, 2)), np.empty((n, 2))
    _step(g.kernel_parameters, g.derivative.coefficients, angles, rp, rv, ra, memory, w, v,
          dt_s, volts, nn_volts, f_hat, r)
    state = NnpdState(DerivativeState.from_stacked(memory, batch),
                      w.reshape(batch + w.shape[1:]), v.reshape(batch + v.shape[1:]))
    return state, NnpdOutput(volts.reshape(batch + (2,)), f_hat.reshape(batch + (2,)),
                             nn_volts.reshape(batch), r.reshape(batch + (2,)))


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
    initial_output_weight_scale: float = 0.0  # W(0) ~ U(-s, s); 0: W(0) = 0 (paper §3.3)

    def initial(self, first_angles_rad: Array, rng: Any) -> NnpdState:
        """W(0), V(0): 0 or uniform from ``rng`` (one generator per run for a batch).

        V(0) is drawn first, then W(0), from the same generator.
        """
        def draw(scale: float, shape: tuple[int, int]) -> Array | None:
            if scale <= 0.0:
                return None
            return (np.stack([r.uniform(-scale, scale, shape) for r in rng])
                    if isinstance(rng, list) else rng.uniform(-scale, scale, shape))
        n_h = self.gains.n_hidden
        v0 = draw(self.initial_input_weight_scale, (N_INPUTS, n_h))
        w0 = draw(self.initial_output_weight_scale, (n_h + 1, 2))
        return NnpdState.initial(self.gains, first_angles_rad, v0, w0)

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
