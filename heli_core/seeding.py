"""One seed drives every random draw: the streams of a run and the seeds of a Monte Carlo.

``SeedSequence(seed).spawn`` gives independent streams (numpy's recommended way), so run i of
a Monte Carlo can be repeated alone, in-process or through the graph, from its own seed.
"""

from __future__ import annotations

import numpy as np


def rng_streams(seed: int) -> tuple[np.random.Generator, np.random.Generator]:
    """(plant disturbance, controller initialisation) generators of one run's seed."""
    plant_seq, controller_seq = np.random.SeedSequence(seed).spawn(2)
    return np.random.default_rng(plant_seq), np.random.default_rng(controller_seq)


def run_seeds(seed: int, n_runs: int) -> list[int]:
    """One integer seed per Monte Carlo run, spawned from ``seed`` (SeedSequence.spawn).

    Run i of a Monte Carlo is the single run of seed ``run_seeds(S, N)[i]``.
    """
    children = np.random.SeedSequence(seed).spawn(n_runs)
    return [int(child.generate_state(1)[0]) for child in children]
