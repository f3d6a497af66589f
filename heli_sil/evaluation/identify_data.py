"""Bags to identification data: valid samples, what was dropped and why, the regression.

A bag is read through the analyser (``heli_sil.evaluation.analysis``), so ours and any bag
with the same topics and types (a real rig's driver) read alike. Samples kept: those with a
command on /voltages, inside one gap-free run of states, answered by one controller (a swap's
hand-over drops ``HANDOVER_S`` either side), before any fault, not the last ``CUT_MARGIN_S``
of a cut-off bag, and off the mechanical stops (a joint on a stop is held by a contact torque
eq. (1) does not contain) by a smoother's window.

What of the excitation experiment (heli_core/excitation.py) a bag holds is read from its
recorded reference over the fitted samples (``coverage``): a bag of another experiment (a
paper run: a circle and a mass step) is fitted too, and ``identify`` says what it lacks.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.signal import butter, sosfiltfilt

from heli_core.actuator import thrust_history
from heli_core.design import design
from heli_core.identify import smoothing
from heli_core.identify.output_error import PREDICT_WINDOW_S, Windows
from heli_core.identify.regressor import PhysicalMap, regressor
from heli_core.law import Controller, Reference, make_law
from heli_core.params import IDEAL_ACTUATOR, RigActuator
from heli_core.plant import Plant, saturate
from heli_core.scenario import LoadedScenario
from heli_core.seeding import rng_streams
from heli_sil.contract.rosbag import BagError
from heli_sil.evaluation.analysis import read_analysed

Array = NDArray[np.float64]

HANDOVER_S = 1.0
CUT_MARGIN_S = 0.5
STOP_MARGIN_RAD = float(np.deg2rad(0.5))
MIN_SEGMENT_S = 1.0

# What the excitation experiment puts in a bag, recognised in the recorded reference over the
# fitted samples after the lead-in from the table (the bag's run info's reference.lead_in_s,
# else LEAD_IN_S: the excitation's and the paper's; the climb from the table excites nothing).
LEAD_IN_S = 5.0
# the multi-sine: elevation content in 0.08-0.4 Hz. Band-passed a fifth beyond its outer
# lines (0.065-0.5 Hz, 4th-order Butterworth, zero phase; the paper circle's 0.05 Hz below),
# its 5 s moving RMS above 2 deg for 20 s or more in all. Measured on the experiment's
# reference after its lead-in (seeds 0-5): 32-48 s above 2 deg with the multi-sine; without it
# (the sweeps, the fast elevation drop, the steps) at most 13 s; the paper's circle 0.06 s
MULTISINE_BAND_HZ = (0.065, 0.5)
MULTISINE_RMS_WINDOW_S = 5.0
MULTISINE_MIN_RMS_RAD = float(np.deg2rad(2.0))
MULTISINE_MIN_S = 20.0
# the slow travel sweeps: travel rates beyond 0.2 rad/s both ways, the friction's range of
# rates (the experiment's turns reach 0.30-0.37 rad/s; the paper's circle 0.14, the multi-sine
# at most 0.14)
SWEEP_RATE_RAD_S = 0.2
# the elevation sweep: an elevation range of 20 deg or more (the sweep spans -15 to +20 deg;
# the multi-sine alone 16 deg), gravity's cos(theta) over the range
ELEVATION_RANGE_RAD = float(np.deg2rad(20.0))
# the pulses: elevation moves of 1-20 deg (the experiment's: 15 deg down and back in 5 s
# each) done within 5.5 s, between holds of 0.8 s or more (rate below 0.1 deg/s), at least
# one up and one down; a circle never holds, the elevation drop and climb move 35 deg
STEP_RANGE_RAD = (float(np.deg2rad(1.0)), float(np.deg2rad(20.0)))
STEP_MAX_S = 5.5
HOLD_MIN_S = 0.8
HOLD_RATE_RAD_S = float(np.deg2rad(0.1))


@dataclass
class BagData:
    """One bag's samples on a uniform grid and which are valid."""

    path: str
    time_s: Array
    angles: Array  # (N, 3)
    volts: Array  # (N, 2) as applied (saturated); NaN where no command
    reference: Array  # (N, 2)
    valid: NDArray[np.bool_]
    dropped: list[str] = field(default_factory=list)
    run_info: dict[str, Any] | None = None  # what the bag says of its run (run_params.run_info)


def _runs(mask: NDArray[np.bool_]) -> list[tuple[int, int]]:
    """[start, stop) of each run of True."""
    edges = np.diff(np.concatenate([[0], mask.astype(int), [0]]))
    return list(zip(np.flatnonzero(edges == 1), np.flatnonzero(edges == -1), strict=True))


def read_bag(bag: str | Path, nominal: LoadedScenario) -> BagData:
    """The bag's samples, with the invalid ones marked and said (BagError if none usable)."""
    report, traj = read_analysed(bag)
    if report.error is not None or traj is None:
        raise BagError(str(report.error))
    if any(w == "lacks /voltages" for w in report.warnings):
        raise BagError(f"{bag}: lacks /voltages: identification needs the commands the rig "
                       "was driven with, not only its angles")
    s = nominal.scenario
    dt = s.sample_time_s
    k = np.round(traj.stamp_ns * 1e-9 / dt).astype(np.int64)
    n = int(k.max()) + 1
    angles, volts = np.full((n, 3), np.nan), np.full((n, 2), np.nan)
    ref = np.full((n, 2), np.nan)
    angles[k], volts[k], ref[k] = traj.angles_rad, traj.volts, traj.reference_rad
    volts = saturate(volts, s.saturation_volts)
    valid = np.all(np.isfinite(angles), axis=1) & np.all(np.isfinite(volts), axis=1)
    dropped: list[str] = []
    gaps = _runs(~np.all(np.isfinite(angles), axis=1))
    for a, b in gaps:
        dropped.append(f"gap: no state from t = {a * dt:.2f} to {b * dt:.2f} s")
    missing = int((np.all(np.isfinite(angles), axis=1) & ~np.isfinite(volts[:, 0])).sum())
    if missing:
        dropped.append(f"{missing} samples without a command on /voltages")
    sources = np.full(n, "", dtype=object)
    sources[k] = traj.source
    change = np.flatnonzero((sources[1:] != sources[:-1]) & (sources[1:] != "")
                            & (sources[:-1] != ""))
    for c in change.tolist():
        lo, hi = max(0, c - int(HANDOVER_S / dt)), c + int(HANDOVER_S / dt)
        valid[lo:hi] = False
        dropped.append(f"swap hand-over {sources[c]} -> {sources[c + 1]} at "
                       f"t = {(c + 1) * dt:.2f} s: {lo * dt:.2f} to {hi * dt:.2f} s")
    for f in report.faults:
        first = int(f["time_s"] / dt)
        valid[max(0, first - int(HANDOVER_S / dt)):] = False
        dropped.append(f"fault of {f['node']} at t = {f['time_s']:.2f} s ({f['message']}): "
                       "everything after it")
    if any(w.startswith("cut off") or w.startswith("no metadata") for w in report.warnings):
        cut = int(CUT_MARGIN_S / dt)
        valid[-cut:] = False
        dropped.append(f"cut-off bag: its last {CUT_MARGIN_S:g} s (ends at "
                       f"t = {(n - 1) * dt:.2f} s)")
    lower, upper = (np.asarray(v) for v in nominal.parameters.params.stops_rad)
    at_stop = np.any((angles < lower + STOP_MARGIN_RAD) | (angles > upper - STOP_MARGIN_RAD),
                     axis=1)
    w = smoothing.window_samples(dt)
    near = np.convolve(at_stop.astype(float), np.ones(2 * w + 1), "same") > 0
    if near.any():
        valid &= ~near
        dropped.append(f"{int(near.sum())} samples on or near a stop (held by a contact "
                       "torque eq. (1) has not)")
    for a, b in _runs(valid):
        if (b - a) * dt < MIN_SEGMENT_S:
            valid[a:b] = False
    return BagData(str(bag), np.arange(n, dtype=np.float64) * dt, angles, volts, ref, valid,
                   dropped, report.run_info)


def read_holdout(bag: str | Path, nominal: LoadedScenario) -> BagData:
    """The held-out bag, read and checked before anything is fitted.

    BagError, the bag named as the held-out one, when it is missing, unreadable, lacks
    /voltages or has no valid window of ``PREDICT_WINDOW_S``.
    """
    try:
        data = read_bag(bag, nominal)
    except BagError as err:
        raise BagError(f"--holdout {bag}: {err}") from err
    w = windows(data, nominal.scenario.sample_time_s, PREDICT_WINDOW_S)
    if not len(w.x0):
        raise BagError(f"--holdout {bag}: no valid {PREDICT_WINDOW_S:g} s window to predict "
                       f"({int(data.valid.sum())} valid samples; "
                       + ("; ".join(data.dropped) or "none dropped") + ")")
    return data


def instrument_run(data: BagData, nominal: LoadedScenario) -> tuple[Array, Array]:
    """(angles, volts) of the noise-free nominal closed loop the bag's reference drives.

    The nominal rig and its PID, the reference of the bag (rates by central differences),
    from the bag's first state: a function of the reference alone (heli_core.identify.
    estimate says why it is the instrument).
    """
    s = nominal.scenario
    dt = s.sample_time_s
    ref = np.array(data.reference)
    good = np.all(np.isfinite(ref), axis=1)
    idx = np.arange(len(ref))
    for j in range(2):
        ref[:, j] = np.interp(idx, idx[good], ref[good, j])
    vel = np.gradient(ref, dt, axis=0)
    acc = np.gradient(vel, dt, axis=0)
    cfg = replace(nominal.plant_config(), disturbance_std_n_m=0.0, disturbance_bound_n_m=0.0,
                  mass_step_added_kg=0.0)
    first = np.flatnonzero(np.all(np.isfinite(data.angles), axis=1))[0]
    q0 = np.clip(data.angles[first], *(np.asarray(v) for v in cfg.params.stops_rad))
    plant_rng, controller_rng = rng_streams(0)
    plant = Plant(cfg, q0, plant_rng)
    controller = Controller(make_law("pid", design(nominal), s), plant.angles_rad,
                            controller_rng)
    angles, volts = np.empty((len(ref), 3)), np.empty((len(ref), 2))
    for k in range(len(ref)):
        angles[k] = plant.angles_rad
        volts[k] = plant.step(controller.step(angles[k], Reference(ref[k], vel[k], acc[k]), dt))
    return angles, volts


@dataclass(frozen=True)
class Regression:
    """X, Z (N, 3, p), y (N, 3) and each sample's block and bag."""

    x: Array
    y: Array
    z: Array
    block: NDArray[np.int64]
    bag: NDArray[np.int64]


def _columns(angles: Array, volts: Array, dt: float, vs: float) -> Array:
    """The regression's columns of one segment: each term of eq. (1) through one filter.

    The cubic's q'' is the true q'' through G (heli_core.identify.smoothing); Y is linear in
    q'', so its q'' part is taken as it is and every other term is G-smoothed (alike up to
    M(q)'s change within the 0.25 s window, and the cubic's q' passing 0.99 at 2 Hz).
    """
    q, dq, ddq = smoothing.derivatives(angles, dt)
    held, still, off = smoothing.held_volts(volts), np.zeros_like(ddq), np.zeros_like(volts)
    inertia = regressor(q, dq, ddq, off, vs) - regressor(q, dq, still, off, vs)
    rest = smoothing.smooth(regressor(q, dq, still, held, vs), dt)
    return smoothing.lowpass(inertia + rest, dt)


def held_commands(volts: Array) -> Array:
    """The commands with each gap holding the last one (0 V before the first)."""
    out = np.array(volts, dtype=float)
    for k in np.flatnonzero(~np.all(np.isfinite(out), axis=1)):
        out[k] = out[k - 1] if k else 0.0
    return out


def thrust(volts: Array, actuator: RigActuator, dt: float) -> Array:
    """The mean thrust volts over each sample of a bag's commands (heli_core.actuator)."""
    if actuator.ideal:
        return volts
    return thrust_history(actuator, held_commands(volts), dt)[0]


def regression(bags: list[BagData], nominal: LoadedScenario, pmap: PhysicalMap,
               block_s: float, actuator: RigActuator = IDEAL_ACTUATOR,
               instruments: list[tuple[Array, Array]] | None = None) -> Regression:
    """The stacked IV regression of every bag's valid samples (segment by segment).

    With ``actuator``, the thrust volts along the commands replace them (the instrument
    run's commands through the same actuator); ``instruments``: the bags' instrument runs
    when made already.
    """
    dt = nominal.scenario.sample_time_s
    vs = nominal.scenario.friction.coulomb_velocity_scale_rad_s
    xs, ys, zs, blocks, which = [], [], [], [], []
    next_block = 0
    for i, data in enumerate(bags):
        sim_angles, sim_volts = (instrument_run(data, nominal) if instruments is None
                                 else instruments[i])
        volts, sim_volts = thrust(data.volts, actuator, dt), thrust(sim_volts, actuator, dt)
        for a, b in _runs(data.valid):
            y_cols = _columns(data.angles[a:b], volts[a:b], dt, vs)
            z_cols = _columns(sim_angles[a:b], sim_volts[a:b], dt, vs)
            xs.append(y_cols @ pmap.jacobian)
            ys.append(-(y_cols @ pmap.offset))
            zs.append(z_cols @ pmap.jacobian)
            ids = np.arange(b - a) // max(1, int(block_s / dt))
            blocks.append(next_block + ids)
            next_block += int(ids.max()) + 1
            which.append(np.full(b - a, i))
    if not xs:
        return Regression(np.zeros((0, 3, 8)), np.zeros((0, 3)), np.zeros((0, 3, 8)),
                          np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64))
    return Regression(np.concatenate(xs), np.concatenate(ys), np.concatenate(zs),
                      np.concatenate(blocks), np.concatenate(which))


def windows(data: BagData, dt: float, window_s: float,
            actuator: RigActuator = IDEAL_ACTUATOR) -> Windows:
    """Output-error windows over the bag's valid segments (start states from the smoother).

    Each window's motors start at the thrust the bag's commands before it left them in
    (``actuator``'s lag along the whole bag).
    """
    length = int(round(window_s / dt))
    begin = thrust_history(actuator, held_commands(data.volts), dt)[1]
    x0, volts, angles, thrust0 = [], [], [], []
    for a, b in _runs(data.valid):
        q, dq, _ = smoothing.derivatives(data.angles[a:b], dt)
        for s in range(0, b - a - length, length):
            x0.append(np.concatenate([data.angles[a + s], dq[s]]))
            volts.append(data.volts[a + s:a + s + length])
            angles.append(data.angles[a + s:a + s + length + 1])
            thrust0.append(begin[a + s])
    if not x0:
        return Windows(np.zeros((0, 6)), np.zeros((0, length, 2)), np.zeros((0, length + 1, 3)),
                       np.zeros((0, 2)))
    return Windows(np.array(x0), np.array(volts), np.array(angles), np.array(thrust0))


def concatenate(regs: list[Regression]) -> Regression:
    """Several bags' regressions as one (blocks renumbered apart)."""
    offset, blocks = 0, []
    for r in regs:
        blocks.append(r.block + offset)
        offset += int(r.block.max()) + 1 if len(r.block) else 0
    return Regression(np.concatenate([r.x for r in regs]), np.concatenate([r.y for r in regs]),
                      np.concatenate([r.z for r in regs]), np.concatenate(blocks),
                      np.concatenate([r.bag + i for i, r in enumerate(regs)]))


@dataclass(frozen=True)
class Coverage:
    """What of the excitation experiment one bag's fitted samples hold (module constants)."""

    path: str
    missing: tuple[str, ...]  # the experiment's parts not found in the recorded reference
    mass_step_s: float | None  # a mass step inside the fitted samples (the bag's run info)
    mass_step: str = ""  # the step as the run info states it


def _filled(x: Array) -> Array:
    """``x`` with its NaNs interpolated (the reference across a gap)."""
    idx, good = np.arange(len(x)), np.isfinite(x)
    return np.interp(idx, idx[good], x[good])


def _steps(theta: Array, fitted: NDArray[np.bool_], dt: float) -> tuple[int, int]:
    """(up, down): elevation moves of STEP_RANGE_RAD within STEP_MAX_S between two holds."""
    hold = np.abs(np.gradient(theta, dt)) < HOLD_RATE_RAD_S
    holds = [(a, b) for a, b in _runs(hold) if (b - a) * dt >= HOLD_MIN_S]
    up = down = 0
    for (_, start), (stop, _) in zip(holds, holds[1:], strict=False):
        change = theta[stop] - theta[start - 1]
        if ((stop - start) * dt <= STEP_MAX_S and fitted[start:stop].all()
                and STEP_RANGE_RAD[0] <= abs(change) <= STEP_RANGE_RAD[1]):
            up, down = up + int(change > 0), down + int(change < 0)
    return up, down


def _mass_step(data: BagData) -> tuple[float | None, str]:
    """The time of a mass step inside the fitted samples, per the bag's run info."""
    s = (data.run_info or {}).get("scenario", {})
    kind, value = s.get("mass_step.interpretation", "none"), s.get("mass_step.value", 0.0)
    if kind == "none" or not value > 0 or not data.valid.any():
        return None, ""
    t = float(s["mass_step.time_s"])
    fitted_s = data.time_s[data.valid]
    inside = fitted_s[0] < t <= fitted_s[-1]
    return (t if inside else None), f"{kind} {value:g} at t = {t:g} s"


def coverage(data: BagData, dt: float) -> Coverage:
    """Which parts of the excitation experiment the bag's fitted samples hold, which not."""
    lead_in = float((data.run_info or {}).get("scenario", {}).get("reference.lead_in_s",
                                                                   LEAD_IN_S))
    fitted = data.valid & (data.time_s >= lead_in)
    parts = ("the multi-sine (elevation 0.08-0.4 Hz)",
             f"the slow travel sweeps (travel rates beyond +-{SWEEP_RATE_RAD_S:g} rad/s)",
             f"the elevation sweep (a {np.rad2deg(ELEVATION_RANGE_RAD):g} deg range)",
             "the elevation pulses (1-20 deg between holds, down and up)")
    step_s, step = _mass_step(data)
    if fitted.sum() * dt < MULTISINE_RMS_WINDOW_S or not np.isfinite(data.reference).any():
        return Coverage(data.path, parts, step_s, step)
    ref = np.stack([_filled(data.reference[:, j]) for j in range(2)], axis=1)
    sos = butter(4, MULTISINE_BAND_HZ, btype="bandpass", fs=1.0 / dt, output="sos")
    n = int(round(MULTISINE_RMS_WINDOW_S / dt))
    rms = np.sqrt(np.convolve(sosfiltfilt(sos, ref[:, 0]) ** 2, np.ones(n) / n, "same"))
    rate = np.gradient(ref[:, 1], dt)[fitted]
    theta = ref[fitted, 0]
    up, down = _steps(ref[:, 0], fitted, dt)
    settings = (data.run_info or {}).get("scenario", {})
    if settings.get("reference.kind") == "excitation":  # the bag says what it ran: its window
        start = lead_in
        end = start + float(settings.get("reference.excitation.multisine_s", 0.0))
        sines = (float(settings.get("reference.excitation.elevation_accel_rad_s2", 0.0)) > 0
                 or float(settings.get("reference.excitation.travel_accel_rad_s2", 0.0)) > 0)
        window = fitted & (data.time_s >= start) & (data.time_s < end)
        multisine = sines and window.sum() * dt >= MULTISINE_MIN_S
    else:  # a bag of another kind, or a foreign one: its elevation content in the band
        multisine = (rms[fitted] >= MULTISINE_MIN_RMS_RAD).sum() * dt >= MULTISINE_MIN_S
    found = (multisine,
             rate.max() >= SWEEP_RATE_RAD_S and rate.min() <= -SWEEP_RATE_RAD_S,
             theta.max() - theta.min() >= ELEVATION_RANGE_RAD, up > 0 and down > 0)
    return Coverage(data.path, tuple(p for p, ok in zip(parts, found, strict=True) if not ok),
                    step_s, step)
