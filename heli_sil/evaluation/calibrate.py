"""The calibration study: which readings of the paper's open choices reproduce its Table 1.

This is the one place (with its space, heli_sil.evaluation.calibrate_space, and its report,
calibrate_report) where the paper's Table 1 means are used, and only to measure how far a
reading is from them. The ``paper`` scenario never sees them; a reading found here is shipped,
if at all, as the separate, labelled scenario ``paper_calibrated``.

Every evaluation is the in-process Monte Carlo (heli_core.simulate.simulate_batch) over the
same seeds for every reading, so differences between readings are not seed noise. All draws
come from the study's seed. The study:
1. one at a time: each single choice alone, from the base scenario (``oat_runs`` seeds);
2. screening: ``plants`` plant parts drawn from every combination of the shared discrete
   choices, each with ``shapes`` reference shapes (a Latin hypercube) and every pairing of
   ``pid_variants`` PID and ``nnpd_variants`` NNPD variants (``screen_runs`` seeds); the
   shipped ``paper_calibrated``'s plant part and shape, when there is one, are the first;
3. refinement: around the ``refine_best`` best readings, ``refine_shapes`` perturbed shapes
   under the reading's own and three perturbed rate cutoffs per controller;
4. confirmation: the ``confirm_best`` best distinct readings with ``confirm_runs`` seeds;
5. the spread: Table 1's standard deviations of the base and the best reading under either
   reading of the noise (variance or std of tau_d), and the best reading's start-up and step.
Readings are ranked by the RMS of the relative errors of their four means; a reading fits
when all four lie within ``tolerance``. Physically refused readings are counted by rule.
"""

from __future__ import annotations

import itertools
import math
import sys
from concurrent.futures import Executor
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
from tqdm import tqdm

from heli_core.config import ConfigError, flatten
from heli_core.scenario import LoadedScenario, builtin_scenarios, load_scenario, with_overrides
from heli_core.seeding import run_seeds
from heli_core.simulate import simulate_batch
from heli_sil.evaluation.calibrate_report import blockers, figure_check, travel_loop_demand
from heli_sil.evaluation.calibrate_space import (
    CONTINUOUS,
    PAPER_TABLE1_MEANS,
    PLANT,
    Half,
    Halves,
    Variants,
    controller_variant,
    draw_shapes,
    one_at_a_time_alternatives,
    perturbed_shape,
    perturbed_variant,
    plant_overrides,
    residuals,
)


@dataclass(frozen=True)
class CalibrationSettings:
    """What defines a study (kept with its results)."""

    scenario_file: str
    seed: int = 0
    oat_runs: int = 16
    plants: int = 16
    shapes: int = 16
    pid_variants: int = 4
    nnpd_variants: int = 8
    screen_runs: int = 4
    refine_best: int = 4
    refine_shapes: int = 16
    confirm_best: int = 5
    confirm_runs: int = 100
    tolerance: float = 0.10
    duration_s: float | None = None


@dataclass(frozen=True)
class Task:
    """One batch: a controller under one set of settings, over shapes x seeds."""

    controller: str
    overrides: dict[str, Any]  # plant part and the controller's own, without the shape
    shapes: tuple[dict[str, float], ...]
    runs: int


def _evaluate(scenario_file: str, task: Task, seed: int, duration_s: float | None
              ) -> list[Half]:
    """In a worker: (means, stds) per shape over the seeds, or the rule that refused it."""
    base = load_scenario(scenario_file)
    loaded: list[LoadedScenario | str] = []
    for shape in task.shapes:
        try:
            loaded.append(with_overrides(base, {**task.overrides, **shape}))
        except ConfigError as err:
            loaded.append(str(err).split("refused: ", 1)[-1].split(":", 1)[0])
    valid = [x for x in loaded if not isinstance(x, str)]
    if not valid:
        return [x if isinstance(x, str) else "" for x in loaded]
    seeds = run_seeds(seed, task.runs)
    try:
        mae = simulate_batch(valid[0], task.controller, [s for _ in valid for s in seeds],
                             duration_s=duration_s,
                             references=[x.reference() for x in valid for _ in seeds])
    except ConfigError as err:  # a controller design the choices make impossible
        return ["design: " + str(err).split(":", 1)[0]] * len(loaded)
    mae = mae.reshape(len(valid), len(seeds), 2)
    out: list[Half] = []
    it = iter(range(len(valid)))
    for x in loaded:
        if isinstance(x, str):
            out.append(x)
            continue
        i = next(it)
        std = mae[i].std(axis=0, ddof=1) if len(seeds) > 1 else np.full(2, np.nan)
        out.append((mae[i].mean(axis=0).tolist(), std.tolist()))
    return out


def run_tasks(settings: CalibrationSettings, tasks: list[Task], pool: Executor, progress: bool,
              what: str) -> list[list[Half]]:
    """Every task's results, in order, on ``pool`` (the caller's processes)."""
    with tqdm(total=len(tasks), desc=what, unit="batch", disable=not progress,
              file=sys.stderr, dynamic_ncols=True) as bar:
        futures = [pool.submit(_evaluate, settings.scenario_file, t, settings.seed,
                               settings.duration_s) for t in tasks]
        out = []
        for f in futures:
            out.append(f.result())
            bar.update(1)
    return out


@dataclass
class Reading:
    """A plant part, a shape, a PID and an NNPD variant, and what the Monte Carlo made of it."""

    plant: dict[str, Any]
    shape: dict[str, float]
    pid: dict[str, Any]
    nnpd: dict[str, Any]
    means: dict[str, list[float]]
    stds: dict[str, list[float]]
    runs: int

    @property
    def residuals(self) -> list[float]:
        """Relative errors of the four means (pid theta, psi, nnpd theta, psi)."""
        return residuals(self.means)

    @property
    def score(self) -> float:
        """The RMS of the four relative errors."""
        return math.sqrt(sum(r * r for r in self.residuals) / 4)

    @property
    def worst(self) -> float:
        """The largest relative error."""
        return max(abs(r) for r in self.residuals)

    def overrides(self, base: LoadedScenario) -> dict[str, Any]:
        """Every scenario setting of this reading."""
        return {**plant_overrides(base, self.plant, self.shape), **self.pid, **self.nnpd}


def _halves(settings: CalibrationSettings, plants: list[dict[str, Any]],
            shapes: list[list[dict[str, float]]], variants: dict[str, list[list[dict[str, Any]]]],
            base: LoadedScenario, runs: int, pool: Executor, progress: bool, what: str
            ) -> dict[tuple[str, int, int, int], Half]:
    """{(controller, plant, shape, variant): half} for every plant, its shapes and variants."""
    keys, tasks = [], []
    for c in ("pid", "nnpd"):
        for m, plant in enumerate(plants):
            for v, variant in enumerate(variants[c][m]):
                keys.append((c, m, v))
                tasks.append(Task(c, {**plant_overrides(base, plant, {}), **variant},
                                  tuple(shapes[m]), runs))
    out: dict[tuple[str, int, int, int], Half] = {}
    for (c, m, v), result in zip(keys, run_tasks(settings, tasks, pool, progress, what),
                                 strict=True):
        for s, half in enumerate(result):
            out[(c, m, s, v)] = half
    return out


def _readings(plants: list[dict[str, Any]], shapes: list[list[dict[str, float]]],
              variants: Variants, halves: Halves, runs: int
              ) -> tuple[list[Reading], dict[str, int]]:
    """Every pairing of PID and NNPD variants under each plant part and shape."""
    readings: list[Reading] = []
    refused: dict[str, int] = {}  # plant parts x shapes by rule; controller designs by variant
    for m, plant in enumerate(plants):
        for s, shape in enumerate(shapes[m]):
            first = halves[("pid", m, s, 0)]
            if isinstance(first, str) and not first.startswith("design"):
                refused[first or "refused"] = refused.get(first or "refused", 0) + 1
                continue
            for c in ("pid", "nnpd"):
                for v in range(len(variants[c][m])):
                    half = halves[(c, m, s, v)]
                    if isinstance(half, str):
                        refused[f"{c} {half}"] = refused.get(f"{c} {half}", 0) + 1
            for p, q in itertools.product(range(len(variants["pid"][m])),
                                          range(len(variants["nnpd"][m]))):
                hp, hn = halves[("pid", m, s, p)], halves[("nnpd", m, s, q)]
                if isinstance(hp, str) or isinstance(hn, str):
                    continue
                readings.append(Reading(plant, shape, variants["pid"][m][p],
                                        variants["nnpd"][m][q], {"pid": hp[0], "nnpd": hn[0]},
                                        {"pid": hp[1], "nnpd": hn[1]}, runs))
    return readings, refused


def _distinct(readings: list[Reading]) -> list[Reading]:
    """Readings that differ in a discrete choice or by > 10 % of a continuous range."""
    chosen: list[Reading] = []
    for r in readings:
        same = any(r.plant == c.plant and r.pid == c.pid and r.nnpd == c.nnpd and all(
            abs(r.shape[k] - c.shape[k]) <= 0.1 * (CONTINUOUS[k][1] - CONTINUOUS[k][0])
            for k in CONTINUOUS) for c in chosen)
        if not same:
            chosen.append(r)
    return chosen


SHAPE_FREE_RULES = ("rests on its table at 0 V", "hover inside the saturation margin",
                    "the disturbance cannot lift the resting body off its table")


def _shape_free_refusals(base: LoadedScenario, combos: list[dict[str, Any]]
                         ) -> tuple[list[dict[str, Any]], dict[str, int]]:
    """The combinations no shape can rescue (rest, lift and hover rules) out, counted by rule."""
    feasible: list[dict[str, Any]] = []
    refused: dict[str, int] = {}
    for plant in combos:
        try:
            with_overrides(base, plant_overrides(base, plant, {}))
        except ConfigError as err:
            rule = str(err).split("refused: ", 1)[-1].split(":", 1)[0]
            if rule in SHAPE_FREE_RULES:
                key = f"{rule}, whatever the shape: plant parts"
                refused[key] = refused.get(key, 0) + 1
                continue
        feasible.append(plant)
    return feasible, refused


def _warm_start(base: LoadedScenario) -> tuple[dict[str, Any], dict[str, float]] | None:
    """The shipped paper_calibrated's plant part and shape (the last study's best), if any."""
    if "paper_calibrated" not in builtin_scenarios():
        return None
    shipped, ours = flatten(load_scenario("paper_calibrated").scenario), flatten(base.scenario)
    plant = {k: shipped[k] for k in PLANT if k in shipped}
    viscous = ours["friction.viscous_n_m_s_per_rad"][0]
    plant["friction_scale"] = (shipped["friction.viscous_n_m_s_per_rad"][0] / viscous
                               if viscous else 1.0)
    return plant, {k: float(shipped[k]) for k in CONTINUOUS}


def _confirm(settings: CalibrationSettings, base: LoadedScenario, readings: list[Reading],
             runs: int, pool: Executor, progress: bool, what: str) -> list[Reading]:
    """The readings again with ``runs`` seeds (each its own plant part, shape, variants)."""
    plants = [r.plant for r in readings]
    shapes = [[r.shape] for r in readings]
    variants = {"pid": [[r.pid] for r in readings], "nnpd": [[r.nnpd] for r in readings]}
    halves = _halves(settings, plants, shapes, variants, base, runs, pool, progress, what)
    out = []
    for m in range(len(readings)):
        got, _ = _readings([plants[m]], [shapes[m]], {c: [v[m]] for c, v in variants.items()},
                           {(c, 0, 0, 0): halves[(c, m, 0, 0)] for c in ("pid", "nnpd")}, runs)
        out += got
    return out


def one_at_a_time(settings: CalibrationSettings, base: LoadedScenario, pool: Executor,
                  progress: bool) -> list[dict[str, Any]]:
    """Each single choice alone from ``base``: its four means (rows; the first is the base)."""
    alternatives: list[tuple[str, dict[str, Any]]] = [("base", {})]
    alternatives += one_at_a_time_alternatives(base)
    tasks, keys = [], []
    for i, (_, ov) in enumerate(alternatives):
        for c in ("pid", "nnpd"):
            if i == 0 or not any(k.startswith("nnpd." if c == "pid" else "pid.") for k in ov):
                tasks.append(Task(c, ov, ({},), settings.oat_runs))
                keys.append((i, c))
    results = run_tasks(settings, tasks, pool, progress, "calibration: one at a time")
    rows: list[dict[str, Any]] = [{"choice": label, "overrides": ov, "means": {}, "stds": {}}
                                  for label, ov in alternatives]
    for (i, c), result in zip(keys, results, strict=True):
        half = result[0]
        if isinstance(half, str):
            rows[i]["refused"] = half
        else:
            rows[i]["means"][c], rows[i]["stds"][c] = half
    for row in rows[1:]:  # a choice of one controller leaves the other's means as the base's
        for c in ("pid", "nnpd"):
            if "refused" not in row and c not in row["means"]:
                row["means"][c], row["stds"][c] = rows[0]["means"][c], rows[0]["stds"][c]
    return rows


def run_calibration(settings: CalibrationSettings, pool: Executor, progress: bool = True
                    ) -> dict[str, Any]:
    """The whole study; returns everything the report shows (JSON-ready)."""
    base = load_scenario(settings.scenario_file)
    rng = np.random.default_rng(np.random.SeedSequence(settings.seed))
    oat = one_at_a_time(settings, base, pool, progress)
    combos = [dict(zip(PLANT, v, strict=True)) for v in itertools.product(*PLANT.values())]
    feasible, shape_free = _shape_free_refusals(base, combos)
    plants = [feasible[i] for i in rng.permutation(len(feasible))[:settings.plants]]
    shapes = [draw_shapes(settings.shapes, rng) for _ in plants]
    warm = _warm_start(base)
    if warm is not None:
        plants[0], shapes[0][0] = warm
    variants = {c: [[controller_variant(c, rng) for _ in range(n)] for _ in plants]
                for c, n in (("pid", settings.pid_variants), ("nnpd", settings.nnpd_variants))}
    halves = _halves(settings, plants, shapes, variants, base, settings.screen_runs, pool,
                     progress, "calibration: screen")
    screened, refused = _readings(plants, shapes, variants, halves, settings.screen_runs)
    refused.update(shape_free)
    top = _distinct(sorted(screened, key=lambda r: r.score))[:settings.refine_best]
    r_shapes = [perturbed_shape(r.shape, settings.refine_shapes, rng) for r in top]
    r_variants = {c: [[getattr(r, c)] + [perturbed_variant(getattr(r, c), rng)
                                         for _ in range(3)] for r in top]
                  for c in ("pid", "nnpd")}
    r_halves = _halves(settings, [r.plant for r in top], r_shapes, r_variants, base,
                       settings.screen_runs, pool, progress, "calibration: refine")
    refined, _ = _readings([r.plant for r in top], r_shapes, r_variants, r_halves,
                           settings.screen_runs)
    every = sorted(screened + refined, key=lambda r: r.score)
    best = sorted(_confirm(settings, base, _distinct(every)[:settings.confirm_best],
                           settings.confirm_runs, pool, progress, "calibration: confirm"),
                  key=lambda r: r.score)
    fitting = [r for r in every if r.worst <= settings.tolerance]
    spread = _spread(settings, base, best[0] if best else None, pool, progress)
    return {
        "settings": asdict(settings), "paper_means": PAPER_TABLE1_MEANS,
        "one_at_a_time": oat, "evaluated": len(screened) + len(refined),
        "halves_evaluated": len(halves) + len(r_halves), "refused": refused,
        "best": [_reading_dict(r, base) for r in best],
        "uniqueness": {"within_tolerance_screened": len(fitting),
                       "distinct_within_tolerance": len(_distinct(fitting)),
                       "plant_parts_within_tolerance": len({str(r.plant) for r in fitting})},
        "fits": bool(best) and best[0].worst <= settings.tolerance,
        "blockers": blockers(every, settings.tolerance),
        "spread": spread,
        "figures": (figure_check(with_overrides(base, best[0].overrides(base)),
                                 duration_s=settings.duration_s) if best else {}),
        "travel_loop": travel_loop_demand(base),
    }


def _spread(settings: CalibrationSettings, base: LoadedScenario, best: Reading | None,
            pool: Executor, progress: bool) -> dict[str, Any]:
    """Table 1's standard deviations of ``base`` and the best reading, tau_d as variance/std."""
    cases: dict[str, dict[str, Any]] = {base.scenario.name: {}}
    if best is not None:
        cases["best reading"] = best.overrides(base)
    tasks, keys = [], []
    for name, ov in cases.items():
        for meaning in ("variance", "std"):
            for c in ("pid", "nnpd"):
                tasks.append(Task(c, {**ov, "disturbance.meaning": meaning}, ({},),
                                  settings.confirm_runs))
                keys.append((name, meaning, c))
    out: dict[str, Any] = {}
    for (name, meaning, c), result in zip(keys, run_tasks(settings, tasks, pool, progress,
                                                          "calibration: spread"), strict=True):
        half = result[0]
        entry = out.setdefault(name, {}).setdefault(meaning, {})
        entry[c] = half if isinstance(half, str) else {"mean": half[0], "std": half[1]}
    return out


def _reading_dict(r: Reading, base: LoadedScenario) -> dict[str, Any]:
    return {"plant": r.plant, "shape": r.shape, "pid": r.pid, "nnpd": r.nnpd, "runs": r.runs,
            "means": r.means, "stds": r.stds, "residuals": r.residuals, "score": r.score,
            "worst": r.worst, "overrides": r.overrides(base)}
