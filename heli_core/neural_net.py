"""The two-layer neural network of the NNPD and its weight laws (paper §3; Lewis 1999).

    f_hat = W^T sigma_aug(V^T x), sigma_aug = [1, sigma]   (15)-(19), sigmoid (16)
    W' = F (sigma - sigma' V^T x) r^T - k ||r|| F W        (34)
    V' = G x (sigma'^T W r)^T - k ||r|| G V                (35)
    sigma' = diag(sigma)(I - diag(sigma))                  (23)

The compiled kernels work in place on one run's arrays (the NNPD's compiled step calls them
per run); the numpy functions below are the same arithmetic for one input, for tests and
for readers. The controller around the network (errors, PD, robust term, the voltages) is
heli_core.nnpd.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit
from numpy.typing import NDArray

Array = NDArray[np.float64]

N_INPUTS = 11  # 1 + e(2) + e'(2) + q_r(2) + q_r'(2) + q_r''(2)


@njit(cache=True)
def forward_into(w: Array, v: Array, x: Array, z: Array, sig_aug: Array, f_hat: Array) -> None:
    """Eqs. (15)-(19): f_hat = W^T [1, sigma(V^T x)] into z, sig_aug (with the bias), f_hat."""
    n_in, n_h = v.shape
    sig_aug[0] = 1.0
    for h in range(n_h):
        acc = 0.0
        for n in range(n_in):
            acc += v[n, h] * x[n]
        z[h] = acc
        sig_aug[h + 1] = 1.0 / (1.0 + math.exp(-acc))  # eq. (16)
    for m in range(2):
        acc = 0.0
        for h in range(n_h + 1):
            acc += w[h, m] * sig_aug[h]
        f_hat[m] = acc


@njit(cache=True)
def rates_into(f_gain: float, g_gain: float, k_e: float, w: Array, v: Array, x: Array, r0: float,
           r1: float, z: Array, sig_aug: Array, dw: Array, dv: Array) -> None:
    """(W', V') of eqs. (34)-(35) into dw, dv, with F = f_gain I, G = g_gain I, k = k_e.

    W' = F (sigma - sigma' V^T x) r^T - k ||r|| F W;  V' = G x (sigma'^T W r)^T - k ||r|| G V,
    sigma' = diag(sigma)(I - diag(sigma)) (eq. 23); the bias unit has zero slope.
    """
    n_in, n_h = v.shape
    r_norm = math.sqrt(r0 * r0 + r1 * r1)
    for h in range(n_h + 1):
        corrected = sig_aug[h]
        if h > 0:
            sg = sig_aug[h]
            corrected -= sg * (1.0 - sg) * z[h - 1]
        dw[h, 0] = f_gain * (corrected * r0 - k_e * r_norm * w[h, 0])
        dw[h, 1] = f_gain * (corrected * r1 - k_e * r_norm * w[h, 1])
    for h in range(n_h):
        sg = sig_aug[h + 1]
        back = sg * (1.0 - sg) * (w[h + 1, 0] * r0 + w[h + 1, 1] * r1)  # (sigma'^T W r)_h
        for n in range(n_in):
            dv[n, h] = g_gain * (x[n] * back - k_e * r_norm * v[n, h])


@njit(cache=True)
def integrate_into(f_gain: float, g_gain: float, k_e: float, exact: bool, w: Array, v: Array,
               r_norm: float, dw: Array, dv: Array, dt: float) -> None:
    """W, V over one sample from their rates (dw, dv), in place.

    Euler: W += T W'. Exact for the linear part: W' = A - c W with c = k ||r|| f and
    A = W' + c W held over the sample gives W(T) = e^{-cT} W + (1 - e^{-cT}) / c A.
    """
    if not exact:
        for idx in np.ndindex(w.shape):
            w[idx] += dt * dw[idx]
        for idx in np.ndindex(v.shape):
            v[idx] += dt * dv[idx]
        return
    exact_into(w, dw, k_e * r_norm * f_gain, dt)
    exact_into(v, dv, k_e * r_norm * g_gain, dt)


@njit(cache=True)
def exact_into(a: Array, rate: Array, c: float, dt: float) -> None:
    """a(T) = e^{-cT} a + (1 - e^{-cT}) / c (a' + c a): a' = A - c a with A held."""
    decay = math.exp(-c * dt)
    factor = (1.0 - decay) / c if c * dt > 1e-12 else dt
    for idx in np.ndindex(a.shape):
        a[idx] = decay * a[idx] + factor * (rate[idx] + c * a[idx])


def nn_forward(w: Array, v: Array, x: Array) -> tuple[Array, Array, Array]:
    """(f_hat, sigma_aug, z) for one input x (11,): f_hat = W^T [1, sigma(V^T x)]."""
    z, sig_aug, f_hat = np.empty(v.shape[-1]), np.empty(v.shape[-1] + 1), np.empty(2)
    forward_into(np.asarray(w, float), np.asarray(v, float), np.asarray(x, float), z, sig_aug,
             f_hat)
    return f_hat, sig_aug, z


def nn_input(e: Array, de: Array, ref_pos: Array, ref_vel: Array, ref_acc: Array) -> Array:
    """X = [1, e, e', q_r, q_r', q_r''] (..., 11)."""
    return np.concatenate([np.ones(e.shape[:-1] + (1,)), e, de, ref_pos, ref_vel, ref_acc],
                          axis=-1)
