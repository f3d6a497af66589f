"""The offline smoother (heli_core.identify.smoothing): every term of eq. (1) sees one filter.

The fit compares the accelerations with the thrust that causes them; a filter that passes
less of one than of the other at the experiment's frequencies reads as physics (issue 32: the
cubic's q'' against its q made a 40 ms motor lag 42-44 ms long).
"""

import numpy as np
import pytest
from scipy.signal import savgol_filter

from heli_core.identify import smoothing

DT = 0.01


@pytest.mark.parametrize("hz", (0.5, 1.0, 2.0, 3.0))
def test_the_acceleration_rate_and_volts_see_the_same_filter(hz):
    """A sine's q'' and q' are the G-smoothed sine's, differentiated.

    Up to the central differences' own error: (w T)^2 / 12 and / 6 (0.13 % and 0.26 % at 2 Hz).
    """
    t = np.arange(2000) * DT
    w = 2 * np.pi * hz
    angle = np.sin(w * t)[:, None]
    q, dq, ddq = smoothing.derivatives(angle, DT)
    volts_like = smoothing.smooth(np.sin(w * t)[:, None], DT)  # a column of volts
    inner = slice(100, -100)
    np.testing.assert_allclose(q[inner], volts_like[inner], atol=1e-12)
    gain = np.max(np.abs(volts_like[inner]))  # G's gain at this frequency
    np.testing.assert_allclose(ddq[inner], -w**2 * volts_like[inner], atol=(w * DT) ** 2 / 10 * w**2 * gain)
    expected_rate = w * smoothing.smooth(np.cos(w * t)[:, None], DT)
    np.testing.assert_allclose(dq[inner], expected_rate[inner], atol=(w * DT) ** 2 / 5 * w * gain)


def test_the_acceleration_is_the_cubics_own_inside_a_segment_and_exact_for_cubics_at_its_ends():
    t = np.arange(400) * DT
    rng = np.random.default_rng(3)
    x = np.stack([np.sin(2 * np.pi * 0.7 * t) + 0.01 * rng.standard_normal(len(t)),
                  0.3 * t**3 - t**2 + 2.0 * t], axis=1)
    _, dq, ddq = smoothing.derivatives(x, DT)
    savgol = savgol_filter(x, smoothing.window_samples(DT), smoothing.POLYORDER, deriv=2,
                           delta=DT, axis=0, mode="interp")
    half = smoothing.window_samples(DT) // 2
    np.testing.assert_allclose(ddq[half:-half], savgol[half:-half], atol=1e-7)
    np.testing.assert_allclose(ddq[:, 1], 1.8 * t - 2.0, atol=1e-8)  # a cubic, ends included
    # q' is G's (not exact for a cubic: G's second moment shifts its quadratic by 0.1 %)
    np.testing.assert_allclose(dq[:, 1], 0.9 * t**2 - 2.0 * t + 2.0, atol=3e-3)


def test_the_old_reading_would_not_have_passed():
    """The former q'' against the cubic's own smoothing: 0.84 at 2 Hz (the bias's cause)."""
    t = np.arange(2000) * DT
    w = 2 * np.pi * 2.0
    angle = np.sin(w * t)
    ddq = savgol_filter(angle, 25, 3, deriv=2, delta=DT, mode="interp")
    q = savgol_filter(angle, 25, 3, mode="interp")
    ratio = np.max(np.abs(ddq[100:-100])) / (w**2 * np.max(np.abs(q[100:-100])))
    assert ratio == pytest.approx(0.853, abs=0.005)
