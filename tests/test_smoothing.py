"""The offline smoother (heli_core.identify.smoothing): every term of eq. (1) sees one filter.

The fit compares the accelerations with the thrust that causes them; a filter that passes
less of one than of the other at the experiment's frequencies reads as physics (issue 32: the
cubic's q'' against the volts' smoothing made a 40 ms motor lag 42-44 ms long).
"""

import numpy as np
import pytest
from scipy.signal import savgol_coeffs, savgol_filter

from heli_core.identify import smoothing

DT = 0.01


def test_the_cubics_acceleration_kernel_is_the_second_difference_of_g():
    g = smoothing._common_kernel(DT)
    c2 = savgol_coeffs(smoothing.window_samples(DT), smoothing.POLYORDER, deriv=2, delta=DT,
                       use="conv")
    d2 = np.array([1.0, -2.0, 1.0]) / DT**2
    np.testing.assert_allclose(np.convolve(d2, g), c2, atol=1e-9 * np.abs(c2).max())
    assert g.sum() == pytest.approx(1.0)  # a smoother: constants pass
    np.testing.assert_allclose(g, g[::-1], atol=1e-12)  # centred: no phase


@pytest.mark.parametrize("hz", (0.5, 1.0, 2.0, 3.0))
def test_the_acceleration_is_the_true_one_through_g_as_every_other_term(hz):
    """q'' of a sine is G applied to the true q'', up to the second difference's (w T)^2/12."""
    t = np.arange(2000) * DT
    w = 2 * np.pi * hz
    _, dq, ddq = smoothing.derivatives(np.sin(w * t)[:, None], DT)
    true_acc_through_g = smoothing.smooth(-w**2 * np.sin(w * t)[:, None], DT)
    inner = slice(100, -100)
    gain = np.abs(true_acc_through_g[inner]).max()
    np.testing.assert_allclose(ddq[inner], true_acc_through_g[inner],
                               atol=(w * DT) ** 2 / 10 * gain)
    # the rate the nonlinear terms are computed from is the motion itself to 1.2 % at 2 Hz
    np.testing.assert_allclose(dq[inner, 0], w * np.cos(w * t[inner]),
                               atol=(0.006 if hz < 1.5 else 0.012 if hz < 2.5 else 0.06) * w)


def test_the_smoother_continues_a_segment_by_the_cubic_at_its_ends():
    """At a segment's end G sees the cubic fitted there: a cubic is smoothed as in mid-record."""
    t = np.arange(-100, 300) * DT
    x = (0.3 * t**3 - t**2 + 2.0 * t)[:, None]
    whole = smoothing.smooth(x, DT)
    head = smoothing.smooth(x[100:], DT)  # the record from t = 0 on: its start is an end
    np.testing.assert_allclose(head[:, 0], whole[100:, 0], atol=1e-9)
    tail = smoothing.smooth(x[:-100], DT)  # the record up to t = 2 s: its end is an end
    np.testing.assert_allclose(tail[:, 0], whole[:-100, 0], atol=1e-9)
    # a regression's columns (N, 3, 11) are smoothed along their first axis alike
    cols = np.broadcast_to(x[:, :, None], (len(x), 3, 11)) * np.arange(1, 12)
    np.testing.assert_allclose(smoothing.smooth(cols, DT)[:, 2, 4], 5 * whole[:, 0],
                               atol=1e-9)


def test_the_old_reading_would_not_have_passed():
    """The cubic's q'' against its own smoothing of the volts: 0.85 at 2 Hz (the bias)."""
    t = np.arange(2000) * DT
    w = 2 * np.pi * 2.0
    angle = np.sin(w * t)
    ddq = savgol_filter(angle, 25, 3, deriv=2, delta=DT, mode="interp")
    q = savgol_filter(angle, 25, 3, mode="interp")
    ratio = np.max(np.abs(ddq[100:-100])) / (w**2 * np.max(np.abs(q[100:-100])))
    assert ratio == pytest.approx(0.853, abs=0.005)


@pytest.mark.parametrize("shape", [(400, 3), (25,), (30, 3, 2)])
def test_the_cached_cubic_is_scipys_savgol_filter_in_mode_interp(shape):
    """The regression's filters with their weights computed once are scipy's, ends included
    (the shortest segment: one window)."""
    rng = np.random.default_rng(7)
    x = rng.normal(size=shape)
    w = smoothing.window_samples(DT)
    for deriv in (0, 1, 2):
        want = savgol_filter(x, w, 3, deriv=deriv, delta=DT, axis=0, mode="interp")
        np.testing.assert_allclose(smoothing.derivatives(x, DT)[deriv], want,
                                   rtol=0, atol=1e-9 * np.abs(want).max())
    np.testing.assert_allclose(smoothing.lowpass(x, DT), savgol_filter(
        x, w, 3, axis=0, mode="interp"), rtol=0, atol=1e-9)
    with pytest.raises(ValueError):  # shorter than a window: scipy's own refusal
        smoothing.lowpass(x[:w - 1], DT)
