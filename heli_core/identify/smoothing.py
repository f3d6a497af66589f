"""Rates and accelerations of recorded angles, offline: a Savitzky-Golay smoother.

Why Savitzky-Golay (``scipy.signal.savgol_coeffs``): the encoders give angles on a uniform
100 Hz grid, and offline nothing forces causality, so a local least-squares polynomial over a
centred window gives q'' at each sample with no phase lag (a causal filter's delay would look
like extra inertia). A cubic over ``WINDOW_S`` = 0.25 s averages the encoder's quantisation
(2 pi / 4096 rad, white to first order) and the per-sample disturbance over 25 samples.

Every term of eq. (1) must see the same filter, or the fit reads the filters' difference as
physics. The cubic's q'' is not its q differentiated twice: per unit of the true q'' it passes
0.96 at 1 Hz and 0.84 at 2 Hz, where its q and q' pass 0.999 and 0.98-0.99. Left so (as it
was until issue 32's 1-2 Hz lag content), the thrust column saw more of the motors' fast
content than the accelerations it causes, and the motor lag came out 2-4 ms long. The q''
kernel is the second difference of a smoothing kernel G (``_common_kernel``: the q'' kernel
summed twice, exactly), so the cubic's q'' is the true q'' smoothed by G. Every other term
of eq. (1) is computed from the cubic's q and q' (nearly unfiltered below 2 Hz: the
nonlinear ones, gravity's sines and the Coulomb friction's tanh(q'/v_s), must see the motion
itself, not a smoothed one) and then smoothed by G (``smooth``), the volts included. A
segment's ends are continued by the cubic fitted to their last window, as
``savgol_filter``'s mode "interp" does. The regression's columns are smoothed again by the
cubic (``lowpass``): all alike, so the zero-order hold's steps in the volts line up with the
accelerations they cause.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np
from numpy.typing import NDArray
from scipy.ndimage import correlate1d
from scipy.signal import savgol_coeffs, savgol_filter

Array = NDArray[np.float64]

WINDOW_S = 0.25
POLYORDER = 3


def window_samples(sample_time_s: float) -> int:
    """The smoother's window in samples (odd)."""
    n = int(round(WINDOW_S / sample_time_s))
    return n + 1 - n % 2


def _common_kernel(sample_time_s: float) -> Array:
    """G (odd length, centred): the cubic's q'' kernel is its second difference, exactly.

    The q'' kernel c annihilates constants and ramps, so its double cumulative sum ends at
    zero and d2 * G = c with d2 = [1, -2, 1] / T^2.
    """
    c = savgol_coeffs(window_samples(sample_time_s), POLYORDER, deriv=2, delta=sample_time_s,
                      use="conv")
    g = np.cumsum(np.cumsum(c)) * sample_time_s**2
    return np.asarray(g[:-2])  # its last two entries are the zero sums


@lru_cache(maxsize=32)
def _continuation(window: int, n: int) -> tuple[Array, Array]:
    """(before (n, window), after (n, window)): the cubic fitted to an end's window, continued.

    A linear map of the window's samples (the least-squares fit is one), so it is computed
    once per size and applied to every column by one product.
    """
    k = np.arange(window, dtype=float)
    fit = np.linalg.pinv(np.vander(k, POLYORDER + 1))  # (4, window), highest power first
    before = np.vander(np.arange(-n, 0, dtype=float), POLYORDER + 1) @ fit
    after = np.vander(np.arange(window, window + n, dtype=float), POLYORDER + 1) @ fit
    return before, after


def _extended(x: Array, n: int, window: int) -> Array:
    """``x`` with ``n`` samples added at each end along axis 0.

    The cubic fitted to the ``window`` samples at each end, continued (what
    ``savgol_filter``'s mode "interp" assumes).
    """
    window = min(window, len(x))
    flat = x.reshape(len(x), -1)
    before, after = _continuation(window, n)
    ext = [before @ flat[:window], flat, after @ flat[-window:]]
    return np.concatenate(ext).reshape((len(x) + 2 * n,) + x.shape[1:])


@lru_cache(maxsize=32)
def _savgol_operator(window: int, deriv: int, delta: float) -> tuple[Array, Array, Array]:
    """The cubic's weights: (centred (window,), first half rows, last half rows).

    ``savgol_filter``'s mode "interp" as one correlation and two small matrices: its first
    and last window // 2 outputs are the cubic fitted to the end's window, evaluated there.
    """
    def weights(pos: int | None) -> Array:
        return np.asarray(savgol_coeffs(window, POLYORDER, deriv=deriv, delta=delta, pos=pos,
                                        use="dot"))
    half = window // 2
    return (weights(None), np.stack([weights(i) for i in range(half)]),
            np.stack([weights(half + 1 + i) for i in range(half)]))


def _savgol(x: Array, deriv: int, sample_time_s: float) -> Array:
    """``savgol_filter(x, window, 3, deriv, delta, axis=0, mode="interp")``, cached weights.

    The regression's columns are filtered once per trial of the structures' search (hundreds
    of times per fit): scipy's edge fit (a polyfit per call) was a third of identify's time.
    """
    window = window_samples(sample_time_s)
    x = np.asarray(x, dtype=float)
    if len(x) < window:  # savgol_filter's own error
        return np.asarray(savgol_filter(x, window, POLYORDER, deriv=deriv, delta=sample_time_s,
                                        axis=0, mode="interp"))
    centre, head, tail = _savgol_operator(window, deriv, sample_time_s)
    half = window // 2
    flat = x.reshape(len(x), -1)
    out = correlate1d(flat, centre, axis=0, mode="constant")
    out[:half] = head @ flat[:window]
    out[len(x) - half:] = tail @ flat[-window:]
    return np.asarray(out.reshape(x.shape), dtype=float)


def smooth(x: Array, sample_time_s: float) -> Array:
    """G along axis 0 (the filter every term of eq. (1) sees; module docstring)."""
    g = _common_kernel(sample_time_s)
    half = len(g) // 2
    x = np.asarray(x, dtype=float)
    padded = _extended(x, half, window_samples(sample_time_s)).reshape(len(x) + 2 * half, -1)
    out = correlate1d(padded, g[::-1], axis=0, mode="constant")[half:len(x) + half]
    return np.asarray(out.reshape(x.shape), dtype=float)


def derivatives(angles_rad: Array, sample_time_s: float) -> tuple[Array, Array, Array]:
    """(q, q', q'') (N, 3) each of the angles (N, 3) of one gap-free segment (the cubic's)."""
    out = tuple(_savgol(angles_rad, d, sample_time_s) for d in (0, 1, 2))
    return out[0], out[1], out[2]


def held_volts(volts: Array) -> Array:
    """The volts acting around each sample: the mean of the commands before and after it.

    Command k is held over [t_k, t_k + T]; a centred smoother at t_k sees half a sample of
    each. The first sample keeps its own command.
    """
    out = np.array(volts, dtype=float)
    out[1:] = 0.5 * (volts[1:] + volts[:-1])
    return out


def lowpass(x: Array, sample_time_s: float) -> Array:
    """The smoother (deriv 0) along axis 0 of any array: the regression's columns."""
    return _savgol(x, 0, sample_time_s)


def _impulse_norm(response_of: str, sample_time_s: float) -> float:
    """RMS gain of the regression's filters from a unit per-sample input to its equation error.

    ``torque``: a torque held over one sample on a unit inertia (the disturbance: positions by
    exact double integration, then the acceleration estimate and the columns' smoother);
    ``angle``: an angle error at one sample (an encoder's quantisation), the same filters.
    """
    n, mid, dt = 601, 300, sample_time_s
    q = np.zeros(n)
    if response_of == "torque":
        k = np.arange(n) - mid
        q = np.where(k > 0, dt * dt * (k - 0.5), 0.0)  # v = T after the sample, q = T^2/2 then
    else:
        q[mid] = 1.0
    acc = savgol_filter(q, window_samples(dt), POLYORDER, deriv=2, delta=dt, mode="interp")
    e = lowpass(acc, dt)
    return float(np.sqrt(np.sum(e[50:-50] ** 2)))


def disturbance_gain(sample_time_s: float) -> float:
    """Std of the equation error per unit std of a white per-sample torque (unit inertia)."""
    return _impulse_norm("torque", sample_time_s)


def quantisation_gain(sample_time_s: float) -> float:
    """Std of the acceleration estimate's error per unit std of a white angle error."""
    return _impulse_norm("angle", sample_time_s)
