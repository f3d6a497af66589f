"""Fixed-step integration; knows nothing about helicopters."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]


def rk4_step(f: Callable[[Array], Array], x: Array, dt_s: float) -> Array:
    """One classical Runge-Kutta step of x' = f(x) (time-invariant over the step: ZOH input)."""
    k1 = f(x)
    k2 = f(x + 0.5 * dt_s * k1)
    k3 = f(x + 0.5 * dt_s * k2)
    k4 = f(x + dt_s * k3)
    return np.asarray(x + dt_s / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4))
