"""Step 2: output error. The recorded volts through the project's plant step, angle error.

The bag's valid samples are cut into windows of ``WINDOW_S``; each starts from the smoothed
state (q, q') at its first sample and is stepped with the recorded (saturated) volts by
``heli_core.plant.step_state``, the plant's own step with its stops, without disturbance.
``scipy.optimize.least_squares`` moves the identifiable parameters from step 1's estimate to
minimise the angle error over all windows. Short windows because the rig is driven by an
unknown per-sample disturbance: a long open-loop simulation drifts away from any model (its
error grows like t^1.5 in travel), which would hide the parameters' effect in that drift.

An estimate that output error leaves at an edge of its box (step 1's 95 % interval, within
``EDGE_FRACTION`` of its width) keeps step 1's value, and the fit says so (``at_edge``,
``reached``). Why not the edge value: it is not a minimum the data chose but where the box
stopped a fit that is biased on closed-loop data with this much process noise (left free,
m_h and Kf ran to their edges while step 1 had them within 0.2 %); step 1's instrumental
variables are not biased by the loop, and where output error reached an edge in the tests'
bags step 1 was the closer (coulomb_psi: step 1 -1.3 %, the edge +7.6 %). The angle RMS after
the fit is that of the values kept.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import least_squares

from heli_core.model import Friction, Rig
from heli_core.params import HeliParams
from heli_core.plant import PlantConfig, saturate, step_actuated_state, step_state

Array = NDArray[np.float64]

WINDOW_S = 0.3  # the fit's windows
PREDICT_WINDOW_S = 1.0  # the held-out check's
AXES = (0, 2)  # theta and psi: the tracked angles (roll open loop is the disturbance's)
EDGE_FRACTION = 0.01  # an estimate within 1 % of its interval's width of a bound is at its edge


@dataclass(frozen=True)
class Windows:
    """Windows of recorded data: start states (W, 6), volts (W, L, 2), angles (W, L + 1, 3).

    ``thrust0`` (W, 2): each motor's thrust volts at the window's start (a rig's actuator
    lags: the commands before the window left it there).
    """

    x0: Array
    volts: Array
    angles: Array
    thrust0: Array | None = None


def simulate_windows(cfg: PlantConfig, params: HeliParams, friction: Friction, w: Windows
                     ) -> Array:
    """Angles (W, L + 1, 3) of every window stepped with its volts from its start state."""
    cfg = replace(cfg, params=params, friction=friction, disturbance_std_n_m=0.0,
                  disturbance_bound_n_m=0.0, mass_step_added_kg=0.0)
    rig, stops = Rig.from_params(params), cfg.stops
    x = np.array(w.x0)
    x[:, :3] = np.clip(x[:, :3], stops.lower, stops.upper)
    out = np.empty(w.angles.shape)
    out[:, 0] = x[:, :3]
    zero = np.zeros((len(x), 3))
    if cfg.actuator.ideal:
        for k in range(w.volts.shape[1]):
            x = step_state(cfg, rig, x, saturate(w.volts[:, k], cfg.saturation_volts), zero,
                           stops)
            out[:, k + 1] = x[:, :3]
        return out
    a = (np.array([[cfg.actuator.thrust_volts(v) for v in row] for row in w.volts[:, 0]])
         if w.thrust0 is None else np.array(w.thrust0))
    for k in range(w.volts.shape[1]):
        x, a = step_actuated_state(cfg, rig, x, a, saturate(w.volts[:, k],
                                                           cfg.saturation_volts), zero, stops)
        out[:, k + 1] = x[:, :3]
    return out


def rms_error_deg(cfg: PlantConfig, params: HeliParams, friction: Friction, w: Windows
                  ) -> Array:
    """RMS angle error (3,) in degrees of the windows' simulation against the recording."""
    err = simulate_windows(cfg, params, friction, w) - w.angles
    return np.asarray(np.rad2deg(np.sqrt(np.mean(err[:, 1:] ** 2, axis=(0, 1)))))


@dataclass(frozen=True)
class OutputErrorFit:
    """Step 2's result: theta, the parameters it moved, the angle RMS before and after.

    ``theta`` is the result: where output error reached an edge of its box (``at_edge``), step
    1's value, with what output error reached in ``reached`` (module docstring).
    """

    theta: Array
    free: NDArray[np.bool_]
    rms_before_deg: Array
    rms_after_deg: Array
    nfev: int
    at_edge: NDArray[np.bool_]
    reached: Array  # output error's own theta, edges included


def fit(cfg: PlantConfig, w: Windows, theta0: Array, free: NDArray[np.bool_],
        to_model: Callable[[Array], tuple[HeliParams, Friction]], low: Array, high: Array
        ) -> OutputErrorFit:
    """Least squares on the free entries of theta inside [low, high] (step 1's intervals).

    Only theta and psi count (``AXES``): over a window the roll's open-loop error is the
    disturbance's (0.1 N m on 0.045 kg m^2), not the model's.
    """
    scale = np.where(np.abs(theta0) > 0, np.abs(theta0), 1.0)

    def theta_of(u: Array) -> Array:
        theta = np.array(theta0)
        theta[free] = theta0[free] + u * scale[free]
        return theta

    def residual(u: Array) -> Array:
        params, friction = to_model(np.maximum(theta_of(u), 0.0))
        err = simulate_windows(cfg, params, friction, w) - w.angles
        return np.asarray(err[:, 1:, AXES].ravel())

    before = rms_error_deg(cfg, *to_model(theta0), w)
    lo = (np.minimum(low, theta0) - theta0)[free] / scale[free]
    hi = (np.maximum(high, theta0) - theta0)[free] / scale[free]
    sol = least_squares(residual, np.zeros(int(free.sum())), bounds=(lo - 1e-12, hi + 1e-12),
                        diff_step=1e-3, max_nfev=30, xtol=1e-6, ftol=1e-8)
    reached = np.maximum(theta_of(sol.x), 0.0)
    margin = EDGE_FRACTION * (high - low)
    at_edge = free & ((reached <= low + margin) | (reached >= high - margin))
    theta = np.where(at_edge, theta0, reached)
    return OutputErrorFit(theta, free, before, rms_error_deg(cfg, *to_model(theta), w),
                          int(sol.nfev), at_edge, reached)
