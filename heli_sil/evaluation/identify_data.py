"""Bags to identification data: valid samples, what was dropped and why, the regression.

A bag is read through the analyser (``heli_sil.evaluation.analysis``), so ours and any bag
with the same topics and types (a real rig's driver) read alike. Samples kept: those with a
command on /voltages, inside one gap-free run of states, answered by one controller (a swap's
hand-over drops ``HANDOVER_S`` either side), before any fault, not the last ``CUT_MARGIN_S``
of a cut-off bag, and off the mechanical stops (a joint on a stop is held by a contact torque
eq. (1) does not contain) by a smoother's window.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from heli_core.design import design
from heli_core.identify import smoothing
from heli_core.identify.output_error import Windows
from heli_core.identify.regressor import PhysicalMap, regressor
from heli_core.law import Controller, Reference, make_law
from heli_core.plant import Plant, saturate
from heli_core.scenario import LoadedScenario
from heli_core.seeding import rng_streams
from heli_sil.contract.rosbag import BagError
from heli_sil.evaluation.analysis import analyze_bag, read_trajectory

Array = NDArray[np.float64]

HANDOVER_S = 1.0
CUT_MARGIN_S = 0.5
STOP_MARGIN_RAD = float(np.deg2rad(0.5))
MIN_SEGMENT_S = 1.0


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


def _runs(mask: NDArray[np.bool_]) -> list[tuple[int, int]]:
    """[start, stop) of each run of True."""
    edges = np.diff(np.concatenate([[0], mask.astype(int), [0]]))
    return list(zip(np.flatnonzero(edges == 1), np.flatnonzero(edges == -1), strict=True))


def read_bag(bag: str | Path, nominal: LoadedScenario) -> BagData:
    """The bag's samples, with the invalid ones marked and said (BagError if none usable)."""
    report = analyze_bag(bag)
    if report.error is not None:
        raise BagError(report.error)
    if any(w == "lacks /voltages" for w in report.warnings):
        raise BagError(f"{bag}: lacks /voltages: identification needs the commands the rig "
                       "was driven with, not only its angles")
    traj = read_trajectory(bag)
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
    for c in change:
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
    return BagData(str(bag), np.arange(n) * dt, angles, volts, ref, valid, dropped)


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
    q, dq, ddq = smoothing.derivatives(angles, dt)
    return smoothing.lowpass(regressor(q, dq, ddq, smoothing.held_volts(volts), vs), dt)


def regression(bags: list[BagData], nominal: LoadedScenario, pmap: PhysicalMap,
               block_s: float) -> Regression:
    """The stacked IV regression of every bag's valid samples (segment by segment)."""
    dt = nominal.scenario.sample_time_s
    vs = nominal.scenario.friction.coulomb_velocity_scale_rad_s
    xs, ys, zs, blocks, which = [], [], [], [], []
    next_block = 0
    for i, data in enumerate(bags):
        sim_angles, sim_volts = instrument_run(data, nominal)
        for a, b in _runs(data.valid):
            y_cols = _columns(data.angles[a:b], data.volts[a:b], dt, vs)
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


def windows(data: BagData, dt: float, window_s: float) -> Windows:
    """Output-error windows over the bag's valid segments (start states from the smoother)."""
    length = int(round(window_s / dt))
    x0, volts, angles = [], [], []
    for a, b in _runs(data.valid):
        q, dq, _ = smoothing.derivatives(data.angles[a:b], dt)
        for s in range(0, b - a - length, length):
            x0.append(np.concatenate([data.angles[a + s], dq[s]]))
            volts.append(data.volts[a + s:a + s + length])
            angles.append(data.angles[a + s:a + s + length + 1])
    if not x0:
        return Windows(np.zeros((0, 6)), np.zeros((0, length, 2)), np.zeros((0, length + 1, 3)))
    return Windows(np.array(x0), np.array(volts), np.array(angles))


def concatenate(regs: list[Regression]) -> Regression:
    """Several bags' regressions as one (blocks renumbered apart)."""
    offset, blocks = 0, []
    for r in regs:
        blocks.append(r.block + offset)
        offset += int(r.block.max()) + 1 if len(r.block) else 0
    return Regression(np.concatenate([r.x for r in regs]), np.concatenate([r.y for r in regs]),
                      np.concatenate([r.z for r in regs]), np.concatenate(blocks),
                      np.concatenate([r.bag + i for i, r in enumerate(regs)]))
