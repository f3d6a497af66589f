"""Rates and accelerations of recorded angles, offline: a Savitzky-Golay smoother.

Why Savitzky-Golay (``scipy.signal.savgol_filter``): the encoders give angles on a uniform
100 Hz grid, and offline nothing forces causality, so a local least-squares polynomial over a
centred window gives q, q' and q'' at each sample with no phase lag (a causal filter's delay
would look like extra inertia). A cubic over ``WINDOW_S`` = 0.25 s passes the experiment's
content (below 1 Hz, and the closed loop's few Hz) unchanged and averages the encoder's
quantisation (2 pi / 4096 rad, white to first order) and the per-sample disturbance over 25
samples. The regression's columns are smoothed again with the same window (``lowpass``), so
every term of eq. (1) sees the same filter and the zero-order hold's steps in the volts line
up with the accelerations they cause.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray
from scipy.signal import savgol_filter

Array = NDArray[np.float64]

WINDOW_S = 0.25
POLYORDER = 3


def window_samples(sample_time_s: float) -> int:
    """The smoother's window in samples (odd)."""
    n = int(round(WINDOW_S / sample_time_s))
    return n + 1 - n % 2


def derivatives(angles_rad: Array, sample_time_s: float) -> tuple[Array, Array, Array]:
    """(q, q', q'') (N, 3) each of the angles (N, 3) of one gap-free segment."""
    w = window_samples(sample_time_s)
    out = tuple(savgol_filter(angles_rad, w, POLYORDER, deriv=d, delta=sample_time_s, axis=0,
                              mode="interp") for d in (0, 1, 2))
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
    return np.asarray(savgol_filter(x, window_samples(sample_time_s), POLYORDER, axis=0,
                                    mode="interp"))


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
