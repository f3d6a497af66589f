"""Step 1: weighted instrumental-variable least squares on eq. (1), with seeded bootstrap.

The regression ``X theta = y`` stacks the three rows of eq. (1) at every valid sample
(``regressor.PhysicalMap``: X = Y J, y = -Y beta_0), each row divided by its axis's residual
standard deviation (the weights; from a first, unweighted pass).

Why instruments. The bags are closed loop: the PID answers the disturbance tau_d, so the
volts and the measured accelerations are correlated with the equation error (which *is*
-tau_d). Plain least squares then leans on that correlation: on the excitation bags of the
tests it put Kf 14-19 % low. An instrument Z that is correlated with X and not with tau_d
removes the bias: theta = (Z^T W X)^-1 Z^T W y. Ours is the same regressor evaluated on a
noise-free simulation of the closed loop that the bag's reference drives (the nominal rig and
its PID, the caller's): a function of the reference alone, which the disturbance never
touches.

Intervals. The samples are blocks of ``BLOCK_S`` seconds (longer than the smoother's memory);
the bootstrap draws blocks with replacement (``n_boot`` times, ``SeedSequence(seed)``) and
solves again; the 2.5 and 97.5 percentiles are the 95 % interval. A block's Z^T W X and
Z^T W y are summed once, so a resample costs one 8x8 solve.

Identifiability. The condition number is that of Z^T W X with unit-norm columns. A parameter
whose interval is wider than ``MAX_RELATIVE_WIDTH`` of its value, or whose column carries no
signal, is not identifiable from these bags and is named, not reported. Every parameter is
physical and positive (masses, Kf, friction): one whose interval lies wholly below zero is
named apart, for what it says: the data ask for the wrong sign, the model's term does not fit
them (a too-wide interval is too little excitation; this is not).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from heli_core.errors import HeliSilError

Array = NDArray[np.float64]

BLOCK_S = 2.0
MAX_RELATIVE_WIDTH = 0.5  # 95 % interval wider than half the value: not identifiable
NO_SIGNAL = 1e-9  # a column this small (relative to the largest) carries nothing


class NotIdentifiable(HeliSilError):
    """The bags do not determine the parameters: says which and why."""


@dataclass(frozen=True)
class Blocks:
    """Per block of samples: the weighted normal-equation parts of the IV estimate."""

    zx: Array  # (B, p, p) Z_b^T W X_b
    zy: Array  # (B, p)    Z_b^T W y_b
    xx: Array  # (B, p, p) X_b^T W X_b (column norms, the condition number's scaling)
    rows: NDArray[np.int64]  # (B,) samples in each block

    @property
    def n_samples(self) -> int:
        """Samples in all blocks."""
        return int(self.rows.sum())


def make_blocks(x: Array, y: Array, z: Array, block_id: NDArray[np.int64], weights: Array
                ) -> Blocks:
    """Blocks from X, Z (N, 3, p), y (N, 3), each sample's block and the per-axis weights (3,).

    ``weights`` are 1/sigma of each axis's equation error.
    """
    w2 = (weights**2)[None, :, None]
    ids = np.unique(block_id)
    p = x.shape[-1]
    zx, zy, xx = np.empty((len(ids), p, p)), np.empty((len(ids), p)), np.empty((len(ids), p, p))
    rows = np.empty(len(ids), dtype=np.int64)
    for i, b in enumerate(ids):
        sel = block_id == b
        xb, zb, yb = x[sel], z[sel], y[sel]
        zx[i] = np.einsum("nap,naq->pq", zb * w2, xb)
        zy[i] = np.einsum("nap,na->p", zb * w2, yb)
        xx[i] = np.einsum("nap,naq->pq", xb * w2, xb)
        rows[i] = int(sel.sum())
    return Blocks(zx, zy, xx, rows)


def solve(zx: Array, zy: Array) -> Array:
    """The IV normal equations."""
    return np.asarray(np.linalg.solve(zx, zy))


def condition_number(blocks: Blocks) -> float:
    """Condition of Z^T W X with its columns scaled to unit norm (X's)."""
    zx, xx = blocks.zx.sum(axis=0), blocks.xx.sum(axis=0)
    scale = np.sqrt(np.maximum(np.diag(xx), np.finfo(float).tiny))
    return float(np.linalg.cond(zx / np.outer(scale, scale)))


@dataclass(frozen=True)
class Estimate:
    """Step 1's result."""

    names: tuple[str, ...]
    value: Array  # (p,)
    low: Array  # (p,) 2.5 % bootstrap percentile
    high: Array  # (p,) 97.5 %
    correlation: Array  # (p, p) of the bootstrap draws
    condition: float
    identifiable: NDArray[np.bool_]  # (p,)
    why_not: dict[str, str]  # for each parameter that is not identifiable
    n_samples: int
    n_blocks: int


def estimate(blocks: Blocks, names: tuple[str, ...], n_boot: int, seed: int) -> Estimate:
    """IV estimate, bootstrap interval, correlation and identifiability (module docstring)."""
    if len(blocks.rows) < 2:
        raise NotIdentifiable(f"{blocks.n_samples} valid samples in {len(blocks.rows)} "
                              f"block(s) of {BLOCK_S:g} s: too few to estimate anything")
    xx = blocks.xx.sum(axis=0)
    signal = np.sqrt(np.diag(xx))
    dead = signal <= NO_SIGNAL * signal.max()
    if dead.any():
        raise NotIdentifiable("not identifiable: the bags do not excite "
                              + ", ".join(n for n, d in zip(names, dead, strict=True) if d)
                              + " (their columns of eq. (1) are zero: nothing moved)")
    zx, zy = blocks.zx.sum(axis=0), blocks.zy.sum(axis=0)
    cond = condition_number(blocks)
    if not np.isfinite(cond) or cond > 1e12:
        raise NotIdentifiable(f"not identifiable: the regression is singular (condition "
                              f"number {cond:.3g}); the bags do not separate the parameters")
    value = solve(zx, zy)
    rng = np.random.default_rng(np.random.SeedSequence(seed))
    draws = np.empty((n_boot, len(names)))
    n = len(blocks.rows)
    for i in range(n_boot):
        pick = rng.integers(0, n, n)
        try:
            draws[i] = solve(blocks.zx[pick].sum(axis=0), blocks.zy[pick].sum(axis=0))
        except np.linalg.LinAlgError:
            draws[i] = np.nan
    draws = draws[np.all(np.isfinite(draws), axis=1)]
    low, high = np.percentile(draws, [2.5, 97.5], axis=0)
    corr = np.atleast_2d(np.asarray(np.corrcoef(draws, rowvar=False), dtype=float))
    why: dict[str, str] = {}
    for k, name in enumerate(names):
        width = high[k] - low[k]
        if high[k] < 0.0:  # tight or not, the data ask for the wrong sign: not a noise issue
            why[name] = (f"95 % interval [{low[k]:.4g}, {high[k]:.4g}] excludes the physical "
                         "sign (< 0): the model's term does not fit the data")
        elif not width <= MAX_RELATIVE_WIDTH * abs(value[k]):
            why[name] = (f"95 % interval [{low[k]:.4g}, {high[k]:.4g}] is wider than "
                         f"{MAX_RELATIVE_WIDTH:.0%} of the estimate {value[k]:.4g}: too "
                         "little excitation of its term for the noise")
        elif value[k] < 0.0:
            why[name] = f"estimate {value[k]:.4g} < 0 is not physical"
    ok = np.array([n not in why for n in names])
    return Estimate(names, value, low, high, corr, cond, ok, why, blocks.n_samples, n)


def residual_autocorrelation(residual: Array, block: NDArray[np.int64], lags: Array
                             ) -> Array:
    """Normalised autocorrelation (len(lags), 3) of the equation error within blocks.

    What a right model leaves is the disturbance through the smoother: correlated over the
    smoother's window only. A missing term would leave a correlation at longer lags, which
    ``identify`` reports against the white-noise band 2 / sqrt(N).
    """
    out = np.zeros((len(lags), residual.shape[1]))
    counts = np.zeros(len(lags))
    centred = residual - residual.mean(axis=0)
    var = np.mean(centred**2, axis=0)
    for b in np.unique(block):
        r = centred[block == b]
        for i, lag in enumerate(lags):
            if lag < len(r):
                out[i] += np.sum(r[lag:] * r[:-lag or None], axis=0)
                counts[i] += len(r) - lag
    return np.asarray(out / np.maximum(counts, 1)[:, None] / var[None, :])
