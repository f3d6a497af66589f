"""How the PID's closed loop answers an elevation sine: the linear, sampled frequency response.

The scenario's rule "authority left to track" reads a reference quasi-statically: as if the
body followed it, the motors giving the torque its motion needs. That is right for content
the loop follows (the circle, the excitation's multi-sine, its moves) and wrong far above the
loop's bandwidth, where the body follows a fraction of a sine and the PID's answer, not the
motion, sets the volts (issue 32: the excitation's motor-lag sines at 1 and 2 Hz, which the
quasi-static reading counts at several times the volts they take). For such content the rule
asks this module: the per-motor command the loop puts out per radian of elevation
reference at a frequency, in steady state. (The roll is read from the followed thrust
alone: its loop is slower still, it sees the lag content's mean, which is nil.)

The loop is the one a run has, linearised: eq. (1) at the hover trim q = [elevation, 0, 0]
(``heli_core.lqr.linearize``), the motors' lag and the slope of their thrust curve at the
hover command (``heli_core.params.RigActuator``), the plant sampled with the command held
(zero-order hold, T = sample_time_s), the PID of ``heli_core.pid`` exactly as it steps: its
rate estimate's difference equation (``DerivativeFilter.response``), the reference's rate fed
when ``feed_reference_rates`` is set, the integrals updated after the sample's command
(T / (z - 1)). Saturation and the anti-windup clamp are left out: a rule uses this to check
that the answer stays inside them.
"""

from __future__ import annotations

import numpy as np
import scipy.linalg
from numpy.typing import NDArray

from heli_core.lqr import linearize
from heli_core.model import Friction, Rig
from heli_core.params import RigActuator
from heli_core.pid import PidGains

Array = NDArray[np.float64]
Complex = NDArray[np.complex128]


def _sampled_plant(rig: Rig, friction: Friction, actuator: RigActuator, elevation_rad: float,
                   sample_time_s: float) -> tuple[Array, Array]:
    """(Ad, Bd) of the plant with its motors, the command held over a sample.

    States: [q, q'] (6) and, with a lag, each motor's thrust volts (2); input: the commands'
    deviation from the hover command.
    """
    a6, b6, hover = linearize(rig, friction, elevation_rad)
    command = actuator.command_volts(float(hover[0]))  # the command that gives the hover
    slope = actuator.slope(command)
    tau = actuator.lag_time_constant_s
    if tau > 0.0:  # tau a' = slope u - a; the body sees a
        a = np.block([[a6, b6], [np.zeros((2, 6)), -np.eye(2) / tau]])
        b = np.vstack([np.zeros((6, 2)), slope * np.eye(2) / tau])
    else:
        a, b = a6, slope * b6
    n = len(a)
    block = np.zeros((n + 2, n + 2))
    block[:n, :n], block[:n, n:] = a, b
    held = scipy.linalg.expm(block * sample_time_s)
    return held[:n, :n], held[:n, n:]


def elevation_answer(rig: Rig, friction: Friction, actuator: RigActuator, gains: PidGains,
                     elevation_rad: float, sample_time_s: float,
                     frequency_rad_s: Array) -> Complex:
    """The command per motor, volts per radian of an elevation reference sine (complex).

    ``rig`` and ``friction`` are the plant's, ``gains`` the PID's (designed on whatever set
    the run designs on), ``elevation_rad`` the hover the sine rides on. Each entry is the
    phasor of the steady-state answer to theta_r = sin(w t) at w = ``frequency_rad_s``
    (its rate fed as w cos(w t) when the PID feeds reference rates): the mean of the two
    motors (they answer elevation content alike on a rig symmetric about its roll axis).
    """
    ad, bd = _sampled_plant(rig, friction, actuator, elevation_rad, sample_time_s)
    n = len(ad)
    w = np.atleast_1d(np.asarray(frequency_rad_s, dtype=float))
    z = np.exp(1j * w * sample_time_s)
    rate = gains.derivative.response(w)
    feed = 1.0 if gains.feed_reference_rates else 0.0
    k6, ki = gains.k[:, :6], gains.k[:, 6:8]
    commands = np.empty(len(w), dtype=complex)
    for i in range(len(w)):
        # x = (z I - Ad)^-1 Bd u: the state's answer to the commands u (n x 2)
        plant = np.linalg.solve(z[i] * np.eye(n) - ad, bd.astype(complex))
        angles = plant[:3]
        # x_hat - x_ref = E u - R; the integrals of the theta and psi errors: T/(z-1) (.)
        e = np.vstack([angles, rate[i] * angles])
        r = np.array([1.0, 0, 0, feed * 1j * w[i], 0, 0], dtype=complex)
        integ = sample_time_s / (z[i] - 1.0)
        e_int = integ * angles[[0, 2]]
        r_int = integ * np.array([1.0, 0.0], dtype=complex)
        # u = -K6 (E u - R) - Ki (E_int u - R_int)
        lhs = np.eye(2) + k6 @ e + ki @ e_int
        u = np.linalg.solve(lhs, k6 @ r + ki @ r_int)
        commands[i] = u.mean()
    return commands
