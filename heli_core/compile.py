"""Compile every Numba kernel of the core now, into its cache (``make env`` and ``make test``).

A node that found no cached kernel would compile on its first sample (seconds), and several
nodes starting at once would all do it; warming the cache once keeps that out of every run.
Quick when the cache is current (it is only loaded).
"""

from __future__ import annotations

import numpy as np

from heli_core import actuator, kernels
from heli_core.scenario import load_scenario
from heli_core.simulate import simulate, simulate_batch


def warm() -> None:
    """Run each kernel once with the types the plant, the laws and the batch runner use."""
    kernels.warm()
    actuator.warm()
    loaded = load_scenario()
    for law in ("pid", "nnpd"):
        simulate(loaded, law, duration_s=0.05)
        simulate_batch(loaded, law, [1, 2], duration_s=0.05)
    np.seterr(all="warn")


if __name__ == "__main__":
    warm()
