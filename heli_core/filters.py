"""Rate estimation from angles alone: a filtered derivative w s / (s + w).

Quanser's controllers differentiate the encoder angles through 50/(s+50) s (MODEL_NOTES §6);
here it is discretised with the bilinear (Tustin) transform at the sample time, which keeps
the filter stable for any cutoff and sample time.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from heli_core.config import require

Array = NDArray[np.float64]


@dataclass(frozen=True)
class DerivativeFilter:
    """Coefficients of y_k = a y_{k-1} + b (u_k - u_{k-1})."""

    cutoff_rad_s: float
    sample_time_s: float

    def __post_init__(self) -> None:
        require(self.cutoff_rad_s > 0.0, f"derivative cutoff must be > 0, got {self.cutoff_rad_s}")
        require(self.sample_time_s > 0.0, "sample_time_s must be > 0")

    @property
    def a(self) -> float:
        """Pole of the discrete filter."""
        wt = self.cutoff_rad_s * self.sample_time_s
        return (2.0 - wt) / (2.0 + wt)

    @property
    def b(self) -> float:
        """Gain on the input difference."""
        return 2.0 * self.cutoff_rad_s / (2.0 + self.cutoff_rad_s * self.sample_time_s)


@dataclass(frozen=True)
class DerivativeState:
    """Previous input and output; starts at rest on the first measurement (no kick)."""

    previous_input: Array
    previous_rate: Array

    @classmethod
    def at_rest(cls, first_input: Array) -> DerivativeState:
        """Filter state before the first sample, at rest on ``first_input``."""
        u = np.asarray(first_input, dtype=float)
        return cls(u.copy(), np.zeros_like(u))


def derivative_step(f: DerivativeFilter, s: DerivativeState, u: Array
                    ) -> tuple[DerivativeState, Array]:
    """Feed one sample; returns the new state and the rate estimate."""
    rate = f.a * s.previous_rate + f.b * (u - s.previous_input)
    return DerivativeState(np.asarray(u, dtype=float).copy(), rate), rate
