"""The motors between command and thrust (issue 32), compiled: the actuated plant step.

The options and their physical reasons are ``heli_core.params.RigActuator``'s; with every
option zero the plant takes ``heli_core.kernels.step`` itself (the paper's model, bit for bit).
The lag is linear in its input and the command is held over a sample (zero-order hold), so
the thrust along a recorded command history is known exactly without the body
(``thrust_history``): what the identification regresses on.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit
from numpy.typing import NDArray

from heli_core.kernels import substep
from heli_core.params import RigActuator

Array = NDArray[np.float64]


@njit(cache=True)
def static_thrust_volts(act: Array, volts: float) -> float:
    """The static thrust volts of a held command; ``act`` = [tau, dead band d, curvature c].

    v = sign(V) max(|V| - d, 0), u = v + c v |v| (RigActuator.thrust_volts).
    """
    v = abs(volts) - float(act[1])
    if v <= 0.0:
        return 0.0
    u: float = v + float(act[2]) * v * v
    return u if volts > 0.0 else -u


@njit(cache=True)
def step_actuated(c: Array, act: Array, lo: Array, hi: Array, x: Array, a: Array, u: Array,
                  d: Array, h: float, substeps: int) -> None:
    """``kernels.step`` with each motor's thrust lagging; x (B, 6), a (B, 2) in place.

    ``a`` is each motor's thrust in volts (thrust / Kf). Over a sub-step the static target
    u* is held, so the first-order lag tau a' = u* - a is solved exactly: a ends at
    u* + (a - u*) e^(-h/tau), and the rigid body gets the sub-step's mean thrust,
    u* + (a - u*) (tau/h)(1 - e^(-h/tau)): the exact impulse of the lagged thrust (eq. (1)'s
    RK4 holds its input over a sub-step). tau = 0 is no lag (a = u* at once).
    """
    tau = act[0]
    decay = math.exp(-h / tau) if tau > 0.0 else 0.0
    mean_left = tau / h * (1.0 - decay) if tau > 0.0 else 0.0
    eff = np.empty(2)
    for b in range(x.shape[0]):
        t0, t1 = static_thrust_volts(act, u[b, 0]), static_thrust_volts(act, u[b, 1])
        for _ in range(substeps):
            eff[0] = t0 + (a[b, 0] - t0) * mean_left
            eff[1] = t1 + (a[b, 1] - t1) * mean_left
            substep(c, lo, hi, x[b], eff, d[b], h)
            a[b, 0] = t0 + (a[b, 0] - t0) * decay
            a[b, 1] = t1 + (a[b, 1] - t1) * decay


def static_curve(act: RigActuator, volts: Array) -> Array:
    """RigActuator.thrust_volts of an array of commands (any shape)."""
    v = np.maximum(np.abs(volts) - act.dead_band_volts, 0.0)
    return np.asarray(np.sign(volts) * (v + act.thrust_curvature_per_v * v * v))


def command_curve(act: RigActuator, thrust_volts: Array) -> Array:
    """RigActuator.command_volts of an array: the held commands giving these thrust volts."""
    u, c = np.abs(np.asarray(thrust_volts, dtype=float)), act.thrust_curvature_per_v
    v = u if c == 0.0 else (np.sqrt(1.0 + 4.0 * c * u) - 1.0) / (2.0 * c)
    return np.asarray(np.where(u > 0.0, np.sign(thrust_volts) * (v + act.dead_band_volts), 0.0))


def thrust_history(act: RigActuator, volts: Array, sample_time_s: float,
                   start: Array | None = None) -> tuple[Array, Array]:
    """(mean thrust volts over each sample, thrust volts at each sample's start), (N, 2) each.

    ``volts`` (N, 2) the held commands; ``start`` the thrust volts at the first sample (the
    static value of the first command by default: a rig that has been at it for a while).
    Exact for the zero-order hold: a_{k+1} = u*_k + (a_k - u*_k) e^(-T/tau), the mean over
    sample k u*_k + (a_k - u*_k) (tau/T)(1 - e^(-T/tau)) (the plant's sub-steps compose to it).
    """
    target = static_curve(act, np.asarray(volts, dtype=float))
    tau = act.lag_time_constant_s
    if tau == 0.0:
        return target, target.copy()
    decay = math.exp(-sample_time_s / tau)
    mean_left = tau / sample_time_s * (1.0 - decay)
    begin = np.empty_like(target)
    a = target[0].copy() if start is None else np.array(start, dtype=float)
    for k in range(len(target)):
        begin[k] = a
        a = target[k] + (a - target[k]) * decay
    return target + (begin - target) * mean_left, begin


def warm() -> None:
    """Compile the actuated step now (``make env``)."""
    c = np.array([0.02, 1.07, 0.37, 0.1188, 0.66, 0.18, 0.02, 0.007, 0.02, 0.01, 0.002, 0.01,
                  0.01])
    lo, hi = np.array([-0.48, -0.56, -np.inf]), np.array([0.63, 0.56, np.inf])
    x = np.array([[-0.4, 0.0, 0.0, -1.0, 0.5, 0.2]])
    step_actuated(c, np.array([0.05, 0.2, 0.05]), lo, hi, x, np.zeros((1, 2)),
                  np.zeros((1, 2)), np.zeros((1, 3)), 0.0025, 4)
