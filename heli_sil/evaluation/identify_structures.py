"""Bags to the candidate actuators' fits: the problem of heli_core.identify.structure, the table.

The candidate-independent parts of the regression (everything but the thrust column) and the
instrument runs are computed once per bag; each candidate then costs its thrust columns and
an IV solve per trial of its few actuator parameters.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from heli_core.identify import estimate as est
from heli_core.identify import gmm, smoothing
from heli_core.identify import structure as st
from heli_core.identify.regressor import PhysicalMap
from heli_core.scenario import LoadedScenario
from heli_sil.evaluation.identify_data import (
    BagData,
    _columns,
    _runs,
    held_commands,
    instrument_run,
)

Array = NDArray[np.float64]


def problem_of(bags: list[BagData], nominal: LoadedScenario, pmap: PhysicalMap,
               instruments: list[tuple[Array, Array]] | None = None) -> st.Problem:
    """The structure problem of the bags' valid segments (weights from the paper's fit)."""
    s = nominal.scenario
    dt, vs = s.sample_time_s, s.friction.coulomb_velocity_scale_rad_s
    runs = instruments if instruments is not None else [instrument_run(b, nominal)
                                                        for b in bags]
    segments, next_block = [], 0
    for i, (data, (sim_angles, _)) in enumerate(zip(bags, runs, strict=True)):
        for a, b in _runs(data.valid):
            zero = np.zeros((b - a, 2))
            y_cols = _columns(data.angles[a:b], zero, dt, vs)
            z_cols = _columns(sim_angles[a:b], zero, dt, vs)
            q = smoothing.derivatives(data.angles[a:b], dt)[0]
            qz = smoothing.derivatives(sim_angles[a:b], dt)[0]
            ids = np.arange(b - a) // max(1, int(est.BLOCK_S / dt))
            segments.append(st.Segment(
                i, a, b, y_cols @ pmap.jacobian, z_cols @ pmap.jacobian,
                -(y_cols @ pmap.offset), _trig(q), _trig(qz), next_block + ids))
            next_block += int(ids.max()) + 1
    p = nominal.parameters.params
    problem = st.Problem(tuple(segments), tuple(held_commands(b.volts) for b in bags),
                         tuple(held_commands(v) for _, v in runs), dt, p.arm_body_m,
                         p.arm_motor_m, np.ones(3))
    if not segments:
        return problem
    # weights: 1 / sigma of each axis under the paper's structure, one set for every candidate
    x, z, y, block = st.regression(problem, st.actuator_of(st.Structure.PAPER, np.zeros(0)))
    first = est.make_blocks(x, y, z, block, np.ones(3))
    theta = est.solve(first.zx.sum(axis=0), first.zy.sum(axis=0))
    sigma = np.std(y - x @ theta, axis=0)
    return st.Problem(problem.segments, problem.volts, problem.sim_volts, dt, p.arm_body_m,
                      p.arm_motor_m, 1.0 / np.maximum(sigma, 1e-12))


def _trig(q: Array) -> Array:
    return np.stack([np.cos(q[:, 1]), np.sin(q[:, 1]) * np.cos(q[:, 0]), np.sin(q[:, 0])],
                    axis=1)


@dataclass(frozen=True)
class Comparison:
    """Every candidate's fit and the one the data support (the least GMM-BIC)."""

    fits: tuple[gmm.Fit, ...]
    chosen: gmm.Fit

    def table(self) -> list[str]:
        """The comparison as printed lines."""
        lines = [f"{'structure':<22} {'Q':>9} {'dof':>4} {'p':>9} {'GMM-BIC':>9}  "
                 "actuator (95 % interval)"]
        for f in self.fits:
            eta = ", ".join(f"{n} = {v:.4g} [{lo:.4g}, {hi:.4g}]" for n, v, lo, hi in zip(
                f.structure.free, f.eta, f.eta_low, f.eta_high, strict=True)) or "ideal"
            mark = "  <- chosen" if f is self.chosen else ""
            lines.append(f"{f.structure.value:<22} {f.q:>9.1f} {f.dof:>4} {f.p_value:>9.2g} "
                         f"{f.criterion:>9.1f}  {eta}{mark}")
        return lines


def compare(problem: st.Problem, structures: tuple[st.Structure, ...] = tuple(st.Structure)
            ) -> Comparison:
    """Fit each candidate; the least GMM-BIC is chosen."""
    prep = gmm.prepare(problem, gmm.test_instruments(problem))
    fits = tuple(gmm.fit_structure(prep, s) for s in structures)
    return Comparison(fits, min(fits, key=lambda f: f.criterion))
