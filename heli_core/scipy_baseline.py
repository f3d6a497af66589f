"""The closed loop the plain way: scipy's solve_ivp over each sample, the physics baseline.

The same model (eq. 1), impacts, resting contact and laws as the plant's; only the 4 compiled
RK4 sub-steps per sample are replaced by scipy's adaptive RK45 (rtol 1e-8) with its own event
location at the stops. The plant's integrator is checked against it
(``tests/test_closed_loop.py``) and the benchmarks time against it (``heli-sil bench
montecarlo``).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray
from scipy.integrate import solve_ivp

from heli_core import kernels
from heli_core.design import design
from heli_core.law import Controller, Reference, make_law
from heli_core.plant import draw_disturbance, saturate
from heli_core.scenario import LoadedScenario
from heli_core.seeding import rng_streams

Array = NDArray[np.float64]


def solve_ivp_sample(c: Array, lo: Array, hi: Array, x: Array, volts: Array, tau_d: Array,
                     span_s: float, lag: tuple[float, Array] | None = None) -> Array:
    """One sample the plain way: scipy's RK45 (rtol 1e-8), its own event location.

    The physics (eq. 1, impacts, resting contact) is the kernels'. With ``lag`` = (tau,
    static thrust volts), x carries each motor's thrust volts as states 6-7 and the lag
    tau a' = u* - a is integrated with the body (not solved in closed form, as the plant's
    step does): ``volts`` are then ignored, the body sees a.
    """
    x, t = np.array(x, dtype=float), 0.0
    n = len(x)
    for _ in range(kernels.MAX_EVENTS_PER_SUBSTEP):
        kernels.resolve_impacts(c, lo, hi, x[:6])
        thrust = x[6:] if lag is not None else volts
        held = kernels.held_joints(c, lo, hi, x[:6], np.array(thrust), tau_d)

        def f(_t: float, y: Array, held: tuple[bool, bool] = held) -> Array:
            u = y[6:] if lag is not None else volts
            a = kernels.accel(c, y[0], y[1], y[3], y[4], y[5], u[0], u[1], tau_d[0],
                              tau_d[1], tau_d[2], held[0], held[1])
            out = [0.0 if held[0] else y[3], 0.0 if held[1] else y[4], y[5], a[0], a[1], a[2]]
            if lag is not None:
                out += list((lag[1] - y[6:]) / lag[0])
            return np.array(out[:n])
        events = []
        for j in (0, 1):
            if not held[j]:
                for bound, direction in ((lo[j], -1.0), (hi[j], 1.0)):
                    def hit(_t: float, y: Array, j: int = j, bound: float = bound) -> float:
                        return float(y[j] - bound)
                    hit.terminal, hit.direction = True, direction  # type: ignore[attr-defined]
                    events.append(hit)
        sol = solve_ivp(f, (t, span_s), x, rtol=1e-8, atol=1e-10, events=events)
        x, t = sol.y[:, -1].copy(), float(sol.t[-1])
        if sol.status != 1:  # reached the end of the sample
            break
        for j in (0, 1):  # the joint that reached its stop: exactly on it
            x[j] = min(max(x[j], lo[j]), hi[j])
    kernels.resolve_impacts(c, lo, hi, x[:6])
    return x


def solve_ivp_run(loaded: LoadedScenario, kind: str, seed: int) -> tuple[float, float]:
    """(theta, psi) MAE in degrees of one closed-loop run, scipy's solve_ivp per sample."""
    s = loaded.scenario
    cfg = loaded.plant_config()
    consts = [kernels.constants(rig, cfg.friction) for rig in loaded.rigs()]
    plant_rng, controller_rng = rng_streams(seed)
    act = cfg.actuator
    lagged = act.lag_time_constant_s > 0.0
    x = np.concatenate([np.deg2rad(s.initial_posture_deg), np.zeros(5 if lagged else 3)])
    controller = Controller(make_law(kind, design(loaded), s), x[:3], controller_rng)
    n = s.n_samples
    times = np.arange(n, dtype=np.float64) * s.sample_time_s
    ref_pos, ref_vel, ref_acc = loaded.reference().sample(times)
    stops = cfg.stops
    err = np.zeros(2)
    for k in range(n):
        err += np.abs(ref_pos[k] - x[[0, 2]])
        volts = saturate(controller.step(x[:3], Reference(ref_pos[k], ref_vel[k], ref_acc[k]),
                                         s.sample_time_s), cfg.saturation_volts)
        tau_d = draw_disturbance(cfg, plant_rng)
        c = consts[1] if cfg.mass_step_active(times[k]) else consts[0]
        thrust = np.array([act.thrust_volts(v) for v in volts])  # the motors' static curve
        x = solve_ivp_sample(c, stops.lower, stops.upper, x, thrust, tau_d, s.sample_time_s,
                             (act.lag_time_constant_s, thrust) if lagged else None)
    mae = np.rad2deg(err / n)
    return float(mae[0]), float(mae[1])
