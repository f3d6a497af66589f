"""Which motors the data support: the candidate actuators and the regression's thrust column.

Eq. (1) is linear in the rig's parameters once the thrust is known, and the thrust is a known
function of the recorded commands once the actuator's few parameters eta are fixed (the lag is
a linear filter of a held input: heli_core.actuator.thrust_history). So only the thrust
columns of the regression (the Kf column: Kf La V_s cos(phi), Kf Lh V_d, and their travel
row) depend on eta: ``Problem`` holds everything else once, ``kf_columns`` the thrust columns
of a trial eta. The candidates (``Structure``): the paper's (thrust Kf V at once), a lag, a
dead band, a lag and a dead band, a lag and a thrust curve, all three; each is fitted and
tested in ``heli_core.identify.gmm``.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.signal import lfilter

from heli_core.identify import smoothing
from heli_core.params import ACTUATOR_FIELDS, RigActuator

Array = NDArray[np.float64]


class Structure(enum.Enum):
    """A candidate actuator: which RigActuator options the fit may move."""

    PAPER = "paper"
    LAG = "lag"
    DEAD_BAND = "dead_band"
    LAG_DEAD_BAND = "lag+dead_band"
    LAG_CURVE = "lag+curve"
    LAG_DEAD_BAND_CURVE = "lag+dead_band+curve"

    @property
    def free(self) -> tuple[str, ...]:
        """The RigActuator fields this structure estimates."""
        return {Structure.PAPER: (), Structure.LAG: ("lag_time_constant_s",),
                Structure.DEAD_BAND: ("dead_band_volts",),
                Structure.LAG_DEAD_BAND: ("lag_time_constant_s", "dead_band_volts"),
                Structure.LAG_CURVE: ("lag_time_constant_s", "thrust_curvature_per_v"),
                Structure.LAG_DEAD_BAND_CURVE: ACTUATOR_FIELDS}[self]


# Search bounds of eta (a motor lag beyond 0.3 s, a dead band beyond 1.5 V or a curve that
# adds more than 30 % of slope per volt is no model of a rig that hovers at 2-4 V)
BOUNDS = {"lag_time_constant_s": (0.0, 0.3), "dead_band_volts": (0.0, 1.5),
          "thrust_curvature_per_v": (0.0, 0.3)}
START = {"lag_time_constant_s": 0.03, "dead_band_volts": 0.1, "thrust_curvature_per_v": 0.03}


def actuator_of(structure: Structure, eta: Array) -> RigActuator:
    """The RigActuator of a structure's parameters (the others zero)."""
    return RigActuator(**dict(zip(structure.free, (float(v) for v in eta), strict=True)))


def thrust_means(act: RigActuator, volts: Array, sample_time_s: float) -> Array:
    """Mean thrust volts over each sample of a held command history (N, 2), fast.

    heli_core.actuator.thrust_history's recursion as a linear filter (scipy's lfilter),
    started at the first command's static value.
    """
    v = np.maximum(np.abs(volts) - act.dead_band_volts, 0.0)
    target = np.sign(volts) * (v + act.thrust_curvature_per_v * v * v)
    tau = act.lag_time_constant_s
    if tau == 0.0:
        return np.asarray(target)
    decay = math.exp(-sample_time_s / tau)
    mean_left = tau / sample_time_s * (1.0 - decay)
    # a_{k+1} = decay a_k + (1 - decay) u_k, a_0 = u_0; begin_k = a_k
    zi = (decay * target[0])[None, :]
    after = lfilter([1.0 - decay], [1.0, -decay], target, axis=0, zi=zi)[0]
    begin = np.vstack([target[:1], after[:-1]])
    return np.asarray(target + (begin - target) * mean_left)


@dataclass(frozen=True)
class Segment:
    """One gap-free run of valid samples [a, b) of bag ``bag``, what does not depend on eta."""

    bag: int
    a: int
    b: int
    x: Array  # (n, 3, 8) the data's regression (its Kf column to be filled)
    z: Array  # (n, 3, 8) the instrument's
    y: Array  # (n, 3)
    trig: Array  # (n, 3) cos(phi), sin(phi) cos(theta), sin(theta) of the smoothed data
    trig_z: Array  # (n, 3) the same along the instrument's run
    block: NDArray[np.int64]  # (n,)


@dataclass(frozen=True)
class Problem:
    """Everything the candidates are fitted to: the segments and every bag's commands."""

    segments: tuple[Segment, ...]
    volts: tuple[Array, ...]  # per bag (N, 2): the held commands, gaps held at the last one
    sim_volts: tuple[Array, ...]  # per bag: the instrument run's commands
    sample_time_s: float
    arm_body_m: float
    arm_motor_m: float
    weights: Array  # (3,) 1 / sigma of each axis's equation error (the paper's structure)

    @property
    def n_samples(self) -> int:
        """Valid samples in all segments."""
        return sum(s.b - s.a for s in self.segments)


def kf_column(trig: Array, held: Array, la: float, lh: float, dt: float) -> Array:
    """D(eq. 1)/dKf (n, 3) for held thrust volts (n, 2), smoothed as every column is.

    Rows theta, phi, psi of -T(q) V / Kf (heli_core.identify.regressor, columns 3 and 4
    through the physical map: La Y[..., 3] + Lh Y[..., 4]).
    """
    v_sum, v_diff = held[:, 0] + held[:, 1], held[:, 0] - held[:, 1]
    col = np.stack([-la * trig[:, 0] * v_sum, -lh * v_diff,
                    la * trig[:, 1] * v_sum - lh * trig[:, 2] * v_diff], axis=1)
    # G: the filter the true q'' sees in the cubic's (heli_core.identify.smoothing)
    return smoothing.lowpass(smoothing.smooth(col, dt), dt)


def kf_columns(problem: Problem, act: RigActuator) -> tuple[Array, Array]:
    """The thrust columns (N, 3) of the data's and the instrument's regressions with ``act``."""
    dt, la, lh = problem.sample_time_s, problem.arm_body_m, problem.arm_motor_m
    held = [smoothing.held_volts(thrust_means(act, v, dt)) for v in problem.volts]
    held_z = [smoothing.held_volts(thrust_means(act, v, dt)) for v in problem.sim_volts]
    xs = [kf_column(s.trig, held[s.bag][s.a:s.b], la, lh, dt) for s in problem.segments]
    zs = [kf_column(s.trig_z, held_z[s.bag][s.a:s.b], la, lh, dt) for s in problem.segments]
    return np.concatenate(xs), np.concatenate(zs)


def regression(problem: Problem, act: RigActuator
               ) -> tuple[Array, Array, Array, NDArray[np.int64]]:
    """(X, Z, y, block) of every segment with the thrust of ``act``."""
    x = np.concatenate([s.x for s in problem.segments])
    z = np.concatenate([s.z for s in problem.segments])
    x[:, :, 1], z[:, :, 1] = kf_columns(problem, act)
    return (x, z, np.concatenate([s.y for s in problem.segments]),
            np.concatenate([s.block for s in problem.segments]))
