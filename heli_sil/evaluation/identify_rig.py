"""What else the bags say about the rig: the model's verdict, its disturbance, its encoders.

- **Verdict** (``verdict_of``): the written structure's over-identification test
  (heli_core.identify.gmm): it explains the data when Hansen's test does not reject it at
  ``P_MIN``; otherwise the sentence names the moments left unexplained (which axis, which
  signature: a lag, a dead band, a curve, the commands of half a second before) and, when the
  paper's structure is the one rejected, the option that explains them.
- **Disturbance** (``disturbance_levels``): step 1's equation error is the disturbance
  through the regression's filters (gain ``smoothing.disturbance_gain``) plus the encoders'
  quantisation through the acceleration estimate (``smoothing.quantisation_gain`` times the
  axis's inertia); the level per axis is what is left of the error's variance once the
  quantisation's is taken off.
- **Encoders** (``encoder_counts``): angles in whole counts lie on a lattice; its step is the
  smallest change between samples, and the resolution 2 pi / step when every angle lies on it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from heli_core.identify import smoothing
from heli_core.identify.gmm import Fit
from heli_core.identify.structure import Structure
from heli_core.params import HeliParams
from heli_sil.evaluation.identify_data import BagData
from heli_sil.evaluation.identify_structures import Comparison

Array = NDArray[np.float64]

# A right model is rejected by Hansen's test once in a thousand bags; the paper's structure on
# an actuated rig (a 60 ms lag) scored p < 1e-7 on two excitation bags (tests/test_structure.py)
P_MIN = 1e-3
# a lattice holds the angles when each is within this share of a step of it: angles of whole
# counts in floating point (n 2 pi / N) are, to 1e-11 of a step for a million counts
ON_LATTICE = 1e-6
MIN_COUNTS, MAX_COUNTS = 16, 10**8  # RigEncoders' range


@dataclass(frozen=True)
class Verdict:
    """Whether the written structure explains the data, and the evidence."""

    explains: bool
    fit: Fit  # the written structure's
    rejected_paper: Fit | None  # the paper's structure, when another is written and it fails

    def sentence(self) -> str:
        """The verdict in one sentence."""
        f = self.fit
        test = (f"Hansen's test of its {f.dof} moments p = {f.p_value:.2g} "
                f"({'at least' if self.explains else 'below'} {P_MIN:g})")
        worst = "; ".join(f"{what} ({z:+.1f} sigma)" for what, z in f.worst[:3])
        if f.weak_test:  # Hansen's Q with its finite-sample factor, but S from few blocks
            test += (f" (from only {f.blocks} blocks for its {f.moments} moments: a weak test; "
                     "fit two bags or more)")
        if self.explains:
            text = (f"the model explains the data: structure '{f.structure.value}', {test}; "
                    f"largest moments left: {worst}")
            if self.rejected_paper is not None:
                p = self.rejected_paper
                text += (f". The paper's structure does not (p = {p.p_value:.2g}; "
                         f"{p.worst[0][0]}, {p.worst[0][1]:+.1f} sigma)")
            return text
        return (f"the model does not explain the data: structure '{f.structure.value}', "
                f"{test}; evidence: {worst}")


def verdict_of(comparison: Comparison) -> Verdict:
    """The verdict on the chosen (written) structure of a comparison."""
    chosen = comparison.chosen
    paper = next((f for f in comparison.fits if f.structure is Structure.PAPER), None)
    rejected = (paper if paper is not None and paper is not chosen
                and paper.p_value < P_MIN else None)
    return Verdict(chosen.p_value >= P_MIN, chosen, rejected)


def encoder_counts(bags: list[BagData]) -> tuple[float, float, float]:
    """Counts per revolution of each joint's encoder read off the bags (0: not quantised)."""
    out = []
    for axis in range(3):
        q = np.concatenate([b.angles[np.isfinite(b.angles[:, axis]), axis] for b in bags])
        steps = np.abs(np.diff(q))
        steps = steps[steps > 1e-12]
        counts = 0.0
        if len(steps):
            step = float(steps.min())
            rev = 2 * math.pi / step  # a whole number of counts per revolution
            r = q / step
            if abs(rev - round(rev)) < 1e-3 and np.all(np.abs(r - np.round(r)) < ON_LATTICE):
                counts = float(round(rev))
        out.append(counts if MIN_COUNTS <= counts <= MAX_COUNTS else 0.0)
    return out[0], out[1], out[2]


def disturbance_levels(residual: Array, params: HeliParams,
                       counts_per_rev: tuple[float, float, float], sample_time_s: float
                       ) -> Array:
    """The disturbance's std per axis (3,) in N m per sample from step 1's equation error.

    ``counts_per_rev``: the encoders' (``encoder_counts`` of the bags; 0 where exact).
    """
    counts = np.array(counts_per_rev)
    step = np.where(counts > 0, 2 * math.pi / np.where(counts > 0, counts, 1.0), 0.0)
    inertia = np.array(params.inertias_kg_m2)
    quantised = inertia * smoothing.quantisation_gain(sample_time_s) * step / math.sqrt(12.0)
    var = np.var(residual, axis=0) - quantised**2
    return np.asarray(np.sqrt(np.maximum(var, 0.0)) / smoothing.disturbance_gain(sample_time_s))
