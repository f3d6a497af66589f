"""Paired comparison of controllers over the same Monte Carlo seeds.

Run i of every controller uses the same seed (heli_core.seeding.run_seeds), hence the same
disturbance draws and initial network weights where they apply, so controllers are compared
run by run: the difference d_i = MAE_c,i - MAE_baseline,i removes the run-to-run spread that
both share, which Table 1's mean +- std cannot. Reported per angle:

- the mean difference (negative: ``c`` tracks better than the baseline);
- its 95 % confidence interval, a percentile bootstrap over runs (resampling whole runs, so
  θ and ψ stay paired too) with a seeded generator: the same rows give the same interval;
- the fraction of runs in which ``c`` has the lower MAE.

Only runs that finished for both controllers are paired; failed runs are counted and named
(never averaged in), see ``pairs``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

ANGLES = ("theta", "psi")
BOOTSTRAP_RESAMPLES = 10_000  # the 2.5/97.5 % quantiles move by < 1 % of the CI beyond this
CONFIDENCE = 0.95


@dataclass(frozen=True)
class PairedDifference:
    """``controller`` minus ``baseline`` over the runs both finished, for one angle (deg)."""

    controller: str
    baseline: str
    angle: str
    n_pairs: int
    mean_diff_deg: float
    ci_low_deg: float
    ci_high_deg: float
    fraction_better: float  # runs with a strictly lower MAE than the baseline's


def shown(controller: str) -> str:
    """A controller's name in tables and figures, one label per controller everywhere.

    Ours as the paper names them (PID, NNPD), a user's as they labelled it (``--label``).
    """
    return controller.upper() if controller in ("pid", "nnpd") else controller


def finished_maes(rows: list[dict[str, Any]], controller: str) -> dict[int, np.ndarray]:
    """{run: [θ MAE, ψ MAE]} of ``controller``'s finished runs (failed ones are left out)."""
    return {int(r["run"]): np.array([float(r[f"mae_{a}_deg"]) for a in ANGLES])
            for r in rows if r["controller"] == controller and not r.get("failure")}


def pairs(rows: list[dict[str, Any]], controller: str, baseline: str
          ) -> tuple[list[int], np.ndarray, np.ndarray]:
    """The runs both finished, and their [run, angle] MAE arrays (controller, baseline)."""
    mine, theirs = finished_maes(rows, controller), finished_maes(rows, baseline)
    runs = sorted(set(mine) & set(theirs))
    if not runs:
        return [], np.empty((0, 2)), np.empty((0, 2))
    return runs, np.array([mine[i] for i in runs]), np.array([theirs[i] for i in runs])


def bootstrap_mean_ci(diffs: np.ndarray, rng: np.random.Generator,
                      resamples: int = BOOTSTRAP_RESAMPLES, confidence: float = CONFIDENCE
                      ) -> tuple[np.ndarray, np.ndarray]:
    """Percentile bootstrap CI of the column means of ``diffs`` [run, angle]: (low, high).

    Whole rows are resampled, so the angles of one run stay together.
    """
    n = len(diffs)
    picks = rng.integers(0, n, size=(resamples, n))
    means = diffs[picks].mean(axis=1)  # [resample, angle]
    tail = (1.0 - confidence) / 2.0
    return np.quantile(means, tail, axis=0), np.quantile(means, 1.0 - tail, axis=0)


def paired_differences(rows: list[dict[str, Any]], controller: str, baseline: str,
                       seed: int, resamples: int = BOOTSTRAP_RESAMPLES
                       ) -> list[PairedDifference]:
    """θ and ψ differences of ``controller`` against ``baseline`` (empty: no common run).

    The bootstrap generator is seeded from ``seed`` and the two names, so each comparison's
    interval is reproducible and does not change when other controllers are added.
    """
    runs, mine, theirs = pairs(rows, controller, baseline)
    if not runs:
        return []
    diffs = mine - theirs
    tag = [ord(ch) for ch in f"{controller}\0{baseline}"]
    low, high = (bootstrap_mean_ci(diffs, np.random.default_rng([seed, *tag]), resamples)
                 if len(runs) > 1 else (np.full(2, np.nan), np.full(2, np.nan)))
    better = (mine < theirs).mean(axis=0)
    return [PairedDifference(controller, baseline, a, len(runs), float(diffs[:, j].mean()),
                             float(low[j]), float(high[j]), float(better[j]))
            for j, a in enumerate(ANGLES)]


def paired_table(rows: list[dict[str, Any]], controllers: tuple[str, ...], seed: int,
                 baselines: tuple[str, ...] = ("pid", "nnpd"),
                 resamples: int = BOOTSTRAP_RESAMPLES) -> list[PairedDifference]:
    """Every controller against every baseline present (not against itself)."""
    return [d for b in baselines if b in controllers for c in controllers if c != b
            for d in paired_differences(rows, c, b, seed, resamples)]


def paired_markdown(diffs: list[PairedDifference], failed: dict[str, int]) -> str:
    """The paired table, one line per (controller, baseline), and the failed runs' counts."""
    lines = ["| controller | vs | pairs | Δ MAE θ (deg) [95 % CI] | θ better in | "
             "Δ MAE ψ (deg) [95 % CI] | ψ better in |", "|---|---|---|---|---|---|---|"]
    by_pair: dict[tuple[str, str], dict[str, PairedDifference]] = {}
    for d in diffs:
        by_pair.setdefault((d.controller, d.baseline), {})[d.angle] = d
    for (c, b), angles in by_pair.items():
        th, ps = angles["theta"], angles["psi"]
        lines.append(f"| {shown(c)} | {shown(b)} | {th.n_pairs} | {_cell(th)} | "
                     f"{th.fraction_better:.0%} | {_cell(ps)} | {ps.fraction_better:.0%} |")
    lines.append("")
    lines.append("Δ = controller − baseline, per run over the same seeds (negative: the "
                 "controller's MAE is lower); CI: percentile bootstrap over runs, "
                 f"{BOOTSTRAP_RESAMPLES} resamples, seeded.")
    if any(failed.values()):
        lines.append("Failed runs (not paired, not averaged): " + ", ".join(
            f"{shown(c)} {n}" for c, n in failed.items() if n)
            + "; their reasons are in runs.csv.")
    return "\n".join(lines)


def _cell(d: PairedDifference) -> str:
    return f"{d.mean_diff_deg:+.4f} [{d.ci_low_deg:+.4f}, {d.ci_high_deg:+.4f}]"
