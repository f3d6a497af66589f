"""The candidates' test: Hansen's over-identification statistic, efficient two-step GMM.

Step 1's instruments Z (the regressor along the reference-only instrument run) determine
theta exactly; more instruments E, each independent of the disturbance, test what is left:
each actuator option's signature along the instrument run (what a wrong value of the option
would leave in the equation error) and the data's own commands once they are older than every
disturbance the equation error holds. Under the right structure every moment E^T W e has mean
zero and Hansen's Q = G^T S^-1 G is chi^2 with (moments - options fitted) degrees of freedom
(S: the moments' spread over 2 s blocks); eta minimises Q (the few options by an optimiser,
theta in closed form at every trial). A structure that misses a term leaves a moment far from
zero: the verdict names it. Candidates are compared by Andrews' (1999) GMM-BIC, Q + k ln B.
Q is scaled by (B - L) / (B - 1) (L moments, B blocks): S is estimated from the blocks whose
sum G is, and unscaled the test rejected the right structure of one 238 s bag (B = 119) at
p 0.005 and the GMM-BIC then chose a motor curve for a rig without one (issue 32).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import minimize
from scipy.stats import chi2

from heli_core.identify import smoothing
from heli_core.identify.structure import (
    BOUNDS,
    START,
    Problem,
    Structure,
    actuator_of,
    kf_columns,
)
from heli_core.params import ACTUATOR_FIELDS, RigActuator

Array = NDArray[np.float64]

AXIS_NAMES = ("theta", "phi", "psi")


@dataclass(frozen=True)
class Moment:
    """What one test instrument looks for: an option's signature on one axis, in one band."""

    option: str  # a RigActuator field, or "lagged: <signal>"
    axis: int

    def describe(self) -> str:
        """In words."""
        what = {"lag_time_constant_s": "the thrust's rate of change (a lag)",
                "dead_band_volts": "a thrust offset at small commands (a dead band)",
                "thrust_curvature_per_v": "the thrust's growth with the command (a curve)"}
        what.update({"lagged: " + s: f"the {s} 0.5 s before" for s in LAGGED_SIGNALS})
        return f"{AXIS_NAMES[self.axis]} row: {what[self.option]}"


# The data's own commands are instruments too once they are older than every disturbance the
# equation error at k contains: the error is the disturbance through the smoother twice (the
# angles' and the columns'; the columns' G, 2 samples shorter, keeps it inside), samples
# k - 2w .. k + 2w; a command is a function of the
# disturbances before it, so commands from k - 2w - 1 and earlier are independent of it
# (a white disturbance; a coloured one fails the over-identification test instead).
LAGGED_SIGNALS = ("sum command", "sum command's rate", "difference command",
                  "difference command's rate")

MOMENTS = tuple([Moment(o, a) for o in ACTUATOR_FIELDS for a in range(3)]
                + [Moment("lagged: " + sig, a) for a in range(3) for sig in LAGGED_SIGNALS])


def lagged_instruments(problem: Problem) -> Array:
    """L (N, 3, 12): the data's held commands and their rates, 2w + 1 samples old, per row."""
    dt = problem.sample_time_s
    shift = 2 * smoothing.window_samples(dt) + 1
    out = []
    for s in problem.segments:
        v = problem.volts[s.bag]
        lo = max(s.a - shift, 0)
        past = v[lo:s.b - shift] if s.b - shift > lo else np.zeros((0, 2))
        sig = np.zeros((s.b - s.a, 4))
        if len(past):
            vs, vd = past[:, 0] + past[:, 1], past[:, 0] - past[:, 1]
            cols = np.stack([vs, np.gradient(vs, dt) if len(vs) > 1 else vs * 0, vd,
                             np.gradient(vd, dt) if len(vd) > 1 else vd * 0], axis=1)
            sig[s.b - s.a - len(cols):] = cols
        e = np.zeros((s.b - s.a, 3, 12))
        for a in range(3):
            e[:, a, 4 * a:4 * a + 4] = sig
        out.append(e)
    e = np.concatenate(out)
    rms = np.sqrt(np.mean(e**2, axis=0).sum(axis=0))
    return np.asarray(e / np.where(rms > 0, rms, 1.0))


def test_instruments(problem: Problem) -> Array:
    """E (N, 3, m): each option's signature along the instrument run (MOMENTS' order).

    The derivative of the instrument's thrust column by each option at START, by central
    differences: what a wrong value of that option would leave in the equation error. A
    function of the reference alone (the instrument run), so uncorrelated with the
    disturbance: E^T W e has mean zero under the right structure.
    """
    base = dict(START)
    cols = {}
    for option in ACTUATOR_FIELDS:
        h = 1e-3 * (BOUNDS[option][1] - BOUNDS[option][0])
        up, down = dict(base), dict(base)
        up[option] += h
        down[option] -= h
        cols[option] = (kf_columns(problem, RigActuator(**up))[1]
                        - kf_columns(problem, RigActuator(**down))[1]) / (2 * h)
    n = cols["lag_time_constant_s"].shape[0]
    e = np.zeros((n, 3, len(MOMENTS)))
    e[:, :, -12:] = lagged_instruments(problem)
    for j, m in enumerate(MOMENTS):
        if m.option in cols:
            col = cols[m.option][:, m.axis]
            e[:, m.axis, j] = col / max(float(np.sqrt(np.mean(col**2))), 1e-300)
    return e


@dataclass(frozen=True)
class Moments:
    """Per block: the weighted moment parts of every instrument, [Z, E]^T W X and [Z, E]^T W y."""

    zx: Array  # (B, 8 + m, 8)
    zy: Array  # (B, 8 + m)


@dataclass(frozen=True)
class Prepared:
    """What does not change with eta: the fixed columns' block sums, the blocks' bounds."""

    problem: Problem
    x: Array  # (N, 3, 8) the data's regression, its thrust column zero
    zt: Array  # (N, 3, 8 + m) the instruments [Z, E] (Z's thrust column zero), each scaled
    y: Array  # (N, 3)
    starts: NDArray[np.int64]  # each block's first row (blocks are contiguous)
    fixed_zx: Array  # (B, 8 + m, 8)
    fixed_zy: Array  # (B, 8 + m)
    kf_scale: float  # of Z's thrust column


def prepare(problem: Problem, extra: Array) -> Prepared:
    """Sum the eta-independent parts of the moments once."""
    x = np.concatenate([s.x for s in problem.segments])
    z = np.concatenate([s.z for s in problem.segments])
    y = np.concatenate([s.y for s in problem.segments])
    block = np.concatenate([s.block for s in problem.segments])
    z[:, :, 1] = kf_columns(problem, RigActuator(**START))[1]
    scale = np.sqrt(np.mean(z**2, axis=(0, 1)))
    scale = np.where(scale > 0, scale, 1.0)
    z[:, :, 1] = 0.0
    zt = np.concatenate([z / scale, extra], axis=2)
    w2 = (problem.weights**2)[None, :, None]
    starts = np.flatnonzero(np.diff(np.concatenate([[-1], block])) != 0)
    fixed_zx = np.add.reduceat(np.einsum("nap,naq->npq", zt * w2, x), starts, axis=0)
    fixed_zy = np.add.reduceat(np.einsum("nap,na->np", zt * w2, y), starts, axis=0)
    return Prepared(problem, x, zt, y, starts, fixed_zx, fixed_zy, float(scale[1]))


def moments(prep: Prepared, act: RigActuator) -> tuple[Moments, Array]:
    """The blocks' moment parts with ``act``'s thrust, and theta of the plain IV (on Z)."""
    xk, zk = kf_columns(prep.problem, act)
    zk = zk / prep.kf_scale
    w2 = prep.problem.weights**2
    zx, zy = prep.fixed_zx.copy(), prep.fixed_zy.copy()
    red = np.add.reduceat
    zx[:, :, 1] += red(np.einsum("nap,na->np", prep.zt * w2[None, :, None], xk), prep.starts,
                       axis=0)
    zx[:, 1, :] += red(np.einsum("na,naq->nq", zk * w2, prep.x), prep.starts, axis=0)
    zx[:, 1, 1] += red(np.sum(zk * w2 * xk, axis=1), prep.starts)
    zy[:, 1] += red(np.sum(zk * w2 * prep.y, axis=1), prep.starts)
    p = prep.x.shape[2]
    a, c = zx.sum(axis=0), zy.sum(axis=0)
    theta_iv = np.linalg.solve(a[:p], c[:p])
    return Moments(zx, zy), theta_iv


def block_spread(mom: Moments, theta: Array) -> Array:
    """S: the sum over blocks of each block's moment vector's outer product (centred)."""
    g = mom.zy - mom.zx @ theta
    g = g - g.mean(axis=0)
    return np.asarray(g.T @ g)


def gmm(mom: Moments, spread_inv: Array) -> tuple[Array, float, Array]:
    """(theta, Hansen's Q, the moment vector G) of the efficient GMM with weight S^-1."""
    a, c = mom.zx.sum(axis=0), mom.zy.sum(axis=0)
    lhs = a.T @ spread_inv @ a
    theta = np.linalg.solve(lhs, a.T @ spread_inv @ c)
    g = c - a @ theta
    return theta, float(g @ spread_inv @ g), g


@dataclass(frozen=True)
class Fit:
    """One candidate's fit: eta, its interval, theta and the over-identification test."""

    structure: Structure
    eta: Array  # (k,) in the order of structure.free
    eta_low: Array  # 95 % (the GMM's asymptotic covariance), clipped to the bounds
    eta_high: Array
    theta: Array  # (8,) the plain IV estimate at eta (step 1's)
    q: float  # Hansen's J statistic (finite-sample scaled): the test moments left unexplained
    dof: int  # its degrees of freedom: test moments less the options fitted
    p_value: float
    criterion: float  # Andrews' GMM-BIC: q + k ln(blocks), the least is chosen
    worst: tuple[tuple[str, float], ...]  # the test moments by |z|, largest first
    blocks: int = 0  # B: S is estimated from these
    moments: int = 0  # L: the moment vector's length (S is L x L)

    @property
    def weak_test(self) -> bool:
        """Fewer than 2 L blocks: S (L x L) is estimated from too few, the test says little."""
        return self.blocks < 2 * self.moments

    @property
    def actuator(self) -> RigActuator:
        """The fitted actuator."""
        return actuator_of(self.structure, self.eta)


def _pinv(s: Array) -> Array:
    d = np.sqrt(np.maximum(np.diag(s), 1e-300))
    return np.asarray(np.linalg.pinv(s / np.outer(d, d), rcond=1e-10) / np.outer(d, d))


def fit_structure(prep: Prepared, structure: Structure) -> Fit:
    """The structure's eta minimising Hansen's Q (two-step efficient GMM, bounded)."""
    names = structure.free
    lo = np.array([BOUNDS[n][0] for n in names])
    hi = np.array([BOUNDS[n][1] for n in names])
    n_blocks = len(prep.starts)

    def at(eta: Array) -> tuple[Moments, Array]:
        return moments(prep, actuator_of(structure, np.clip(eta, lo, hi)))

    eta = np.array([START[n] for n in names])
    spread_inv = np.eye(1)
    for _ in range(2):  # first step S at the start, second at the first step's estimate
        mom, theta_iv = at(eta)
        spread_inv = _pinv(block_spread(mom, theta_iv))
        if not names:
            break
        weight = spread_inv

        def q_of(u: Array, weight: Array = weight) -> float:
            return gmm(at(lo + u * (hi - lo))[0], weight)[1]

        sol = minimize(q_of, (eta - lo) / (hi - lo), method="L-BFGS-B",
                       bounds=[(0.0, 1.0)] * len(names), options={"eps": 1e-4, "maxiter": 80})
        eta = lo + np.clip(sol.x, 0.0, 1.0) * (hi - lo)
    mom, theta_iv = at(eta)
    _, q_raw, g = gmm(mom, spread_inv)
    # S is estimated from the same B blocks that make G: with L moments Q runs large by about
    # (B - 1) / (B - L) (Hotelling's finite-sample factor), which made the test oversized on
    # one bag (B about 120, L = 29: the paper's structure of a paper rig at p 0.005)
    q = q_raw * max(n_blocks - len(g), 1) / max(n_blocks - 1, 1)
    spread = block_spread(mom, theta_iv)
    m = len(MOMENTS)
    z = g[-m:] / np.sqrt(np.maximum(np.diag(spread)[-m:], 1e-300))
    order = np.argsort(-np.abs(z))
    worst = tuple((MOMENTS[i].describe(), float(z[i])) for i in order)
    low, high = _intervals(at, eta, lo, hi, spread_inv) if names else (eta, eta)
    dof = m - len(names)
    return Fit(structure, eta, low, high, theta_iv, q, dof, float(chi2.sf(q, dof)),
               q + len(names) * math.log(n_blocks), worst, n_blocks, len(g))


def _intervals(at: Callable[[Array], tuple[Moments, Array]], eta: Array, lo: Array,
               hi: Array, spread_inv: Array) -> tuple[Array, Array]:
    """95 % intervals of eta: the GMM covariance (D^T S^-1 D)^-1, D = dG/d(theta, eta)."""
    mom, _ = at(eta)
    a = mom.zx.sum(axis=0)
    theta = gmm(mom, spread_inv)[0]
    cols = [-a]
    for i in range(len(eta)):
        h = np.zeros(len(eta))
        h[i] = 1e-3 * (hi[i] - lo[i])
        g_up = at(eta + h)[0]
        g_dn = at(eta - h)[0]
        d_up = g_up.zy.sum(axis=0) - g_up.zx.sum(axis=0) @ theta
        d_dn = g_dn.zy.sum(axis=0) - g_dn.zx.sum(axis=0) @ theta
        cols.append(((d_up - d_dn) / (2 * h[i]))[:, None])
    d = np.concatenate(cols, axis=1)
    try:
        cov = np.linalg.inv(d.T @ spread_inv @ d)
        half = 1.96 * np.sqrt(np.maximum(np.diag(cov)[-len(eta):], 0.0))
    except np.linalg.LinAlgError:
        half = np.full(len(eta), np.inf)
    return np.maximum(eta - half, lo), np.minimum(eta + half, hi)
