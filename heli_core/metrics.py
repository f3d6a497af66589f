"""Tracking metrics (paper eq. 45)."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]


def mean_absolute_error_deg(reference_rad: Array, measured_rad: Array) -> Array:
    """MAE of eq. (45) on a uniform sample grid, in degrees, per column.

    (1/t_f) int_0^t_f |q_r - q| dt with the error held over each sample (as the controller
    sees it), which on a uniform grid is the mean of |q_r - q| over the samples.
    Inputs of shape (..., n_samples, n_angles); returns (..., n_angles).
    """
    err = np.abs(np.asarray(reference_rad) - np.asarray(measured_rad))
    if err.shape[-2] == 0:
        raise ValueError("no samples to compute the MAE of")
    return np.asarray(np.rad2deg(err.mean(axis=-2)))
