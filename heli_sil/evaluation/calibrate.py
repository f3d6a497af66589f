"""The calibration study: which readings of the paper's open choices reproduce its Table 1.

This is the one place where the paper's Table 1 means are used (``PAPER_TABLE1_MEANS``), and
only to measure how far a reading is from them. The ``paper`` scenario never sees them: its
choices stay the principled ones of ``heli_core/data/scenarios/paper.yaml``. A reading found
here is shipped, if at all, as the separate, labelled scenario ``paper_calibrated``.

A reading is one value for each open choice within a physically plausible range
(``CONTINUOUS``, ``DISCRETE``); every reading must also pass the scenario's physical rules
(rests at 0 V, hover margin, authority to track), or it is refused and counted. Each is
evaluated with the in-process Monte Carlo (heli_core.simulate.simulate_batch) over the same
seeds for every reading, so differences between readings are not seed noise.

The search, all seeded:
1. screening: ``shapes`` reference shapes (a Latin hypercube over the continuous choices), each
   under every combination of the discrete choices, ``screen_runs`` seeds per reading;
2. refinement: around the ``refine_best`` best readings, ``refine_shapes`` perturbed shapes
   with the same discrete choices;
3. confirmation: the ``confirm_best`` best distinct readings with ``confirm_runs`` seeds.
Readings are ranked by the RMS of the relative errors of their four means (how close they come
overall); a reading "fits" when all four lie within ``tolerance`` (10 %). ``blockers`` says,
for each mean, how close it gets while the other three are within the tolerance.
"""

from __future__ import annotations

import itertools
import json
import math
import sys
from concurrent.futures import ProcessPoolExecutor
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from scipy.stats import qmc
from tqdm import tqdm

from heli_core.config import ConfigError
from heli_core.scenario import LoadedScenario, load_scenario, with_overrides
from heli_core.seeding import run_seeds
from heli_core.simulate import simulate_batch

# The paper's Table 1 means (degrees, 500 runs), given in issue 9; means only.
PAPER_TABLE1_MEANS: dict[str, tuple[float, float]] = {"pid": (2.6283, 0.5832),
                                                      "nnpd": (0.7428, 0.6149)}
MEANS_ORDER = (("pid", 0), ("pid", 1), ("nnpd", 0), ("nnpd", 1))  # theta, psi per controller

# Continuous choices: (low, high, why this range is physically plausible).
CONTINUOUS: dict[str, tuple[float, float, str]] = {
    "reference.radius_pitch_deg": (2.0, 25.0, "the circle must stay between the elevation "
                                   "stops (-27.5, +36 deg) around level hover"),
    "reference.radius_yaw_deg": (2.0, 40.0, "travel has no stop; beyond 40 deg the roll the "
                                 "travel loop needs nears its stops"),
    "reference.period_s": (10.0, 60.0, "a lab trajectory: faster needs more than the motors' "
                           "authority, slower is barely a motion"),
    "reference.center_pitch_deg": (-10.0, 10.0, "around level hover, where the LQR is "
                                   "designed"),
    "reference.lead_in_s": (0.0, 10.0, "the blend from q_i onto the circle: none to a quarter "
                            "of the run"),
}
# Discrete choices: the alternatives of each reading of the paper.
DISCRETE: dict[str, list[Any]] = {
    "disturbance.meaning": ["variance", "std"],
    "friction_scale": [0.0, 1.0, 3.0],  # times the scenario's viscous and Coulomb friction
    "lqr.q_state_order": [
        ["theta", "phi", "psi", "dtheta", "dphi", "dpsi", "int_theta", "int_psi"],
        ["phi", "theta", "psi", "dphi", "dtheta", "dpsi", "int_theta", "int_psi"]],
    "mass_step.interpretation": ["imbalance_fraction", "none", "body_mass_fraction"],
    "pid.feed_reference_rates": [True, False],
}
PID_ONLY = ("pid.feed_reference_rates",)


@dataclass(frozen=True)
class CalibrationSettings:
    """What defines a study (kept with its results)."""

    scenario_file: str
    seed: int = 0
    shapes: int = 48
    screen_runs: int = 4
    refine_best: int = 6
    refine_shapes: int = 24
    confirm_best: int = 5
    confirm_runs: int = 100
    tolerance: float = 0.10
    duration_s: float | None = None


@dataclass
class Reading:
    """One value per open choice, and what the Monte Carlo made of it."""

    discrete: dict[str, Any]
    shape: dict[str, float]
    means: dict[str, list[float]] = field(default_factory=dict)  # controller -> [th, psi]
    stds: dict[str, list[float]] = field(default_factory=dict)
    runs: int = 0
    refused: str | None = None

    @property
    def residuals(self) -> list[float]:
        """Relative errors of the four means against the paper's (pid th, psi, nnpd th, psi)."""
        return [self.means[c][i] / PAPER_TABLE1_MEANS[c][i] - 1.0 for c, i in MEANS_ORDER]

    @property
    def worst(self) -> float:
        """The largest relative error of the four means (inf when refused)."""
        return max(abs(r) for r in self.residuals) if len(self.means) == 2 else math.inf

    @property
    def score(self) -> float:
        """How close the four means come: the RMS of their relative errors (inf: refused)."""
        if len(self.means) != 2:
            return math.inf
        return math.sqrt(sum(r * r for r in self.residuals) / len(MEANS_ORDER))

    def overrides(self, base: LoadedScenario) -> dict[str, Any]:
        """Scenario settings of this reading."""
        return reading_overrides(base, self.discrete, self.shape)

    def label(self) -> str:
        """A short text of the reading."""
        d = self.discrete
        order = "Quanser" if d["lqr.q_state_order"][0] == "theta" else "[phi, theta, psi, ...]"
        return (f"radius {self.shape['reference.radius_pitch_deg']:.1f}/"
                f"{self.shape['reference.radius_yaw_deg']:.1f} deg, period "
                f"{self.shape['reference.period_s']:.1f} s, centre "
                f"{self.shape['reference.center_pitch_deg']:+.1f} deg, lead-in "
                f"{self.shape['reference.lead_in_s']:.1f} s; tau_d 0.01 = "
                f"{d['disturbance.meaning']}, friction x{d['friction_scale']:g}, Q order "
                f"{order}, mass step {d['mass_step.interpretation']}, PID rates fed "
                f"{'forward' if d['pid.feed_reference_rates'] else 'not'}")


def reading_overrides(base: LoadedScenario, discrete: dict[str, Any],
                      shape: dict[str, float]) -> dict[str, Any]:
    """The dotted scenario settings of a reading (the friction scale applied to the base's)."""
    values: dict[str, Any] = {k: v for k, v in discrete.items() if k != "friction_scale"}
    fr, scale = base.scenario.friction, float(discrete["friction_scale"])
    values["friction.viscous_n_m_s_per_rad"] = [scale * v for v in fr.viscous_n_m_s_per_rad]
    values["friction.coulomb_n_m"] = [scale * v for v in fr.coulomb_n_m]
    values.update(shape)
    return values


def _discrete_combinations(controller: str) -> list[dict[str, Any]]:
    keys = [k for k in DISCRETE if controller == "pid" or k not in PID_ONLY]
    return [dict(zip(keys, values, strict=True))
            for values in itertools.product(*(DISCRETE[k] for k in keys))]


def _latin_shapes(n: int, seed: int) -> list[dict[str, float]]:
    names = list(CONTINUOUS)
    unit = qmc.LatinHypercube(d=len(names), seed=seed).random(n)
    lows = np.array([CONTINUOUS[k][0] for k in names])
    highs = np.array([CONTINUOUS[k][1] for k in names])
    return [dict(zip(names, (lows + u * (highs - lows)).tolist(), strict=True)) for u in unit]


def _evaluate_group(scenario_file: str, controller: str, discrete: dict[str, Any],
                    shapes: list[dict[str, float]], seeds: list[int],
                    duration_s: float | None) -> list[tuple[list[float], list[float]] | str]:
    """In a worker: one batch of every shape under one discrete combination.

    Returns per shape (means, stds) over the seeds, or the rule that refused it.
    """
    base = load_scenario(scenario_file)
    loaded: list[LoadedScenario | str] = []
    for shape in shapes:
        try:
            loaded.append(with_overrides(base, reading_overrides(base, discrete, shape)))
        except ConfigError as err:
            loaded.append(str(err).split("refused: ", 1)[-1].split(":", 1)[0])
    valid = [x for x in loaded if not isinstance(x, str)]
    if not valid:
        return [x if isinstance(x, str) else "" for x in loaded]
    references = [x.reference() for x in valid for _ in seeds]
    mae = simulate_batch(valid[0], controller,
                         [s for _ in valid for s in seeds], duration_s=duration_s,
                         references=references)
    mae = mae.reshape(len(valid), len(seeds), 2)
    out: list[tuple[list[float], list[float]] | str] = []
    i = 0
    for x in loaded:
        if isinstance(x, str):
            out.append(x)
            continue
        std = mae[i].std(axis=0, ddof=1) if len(seeds) > 1 else np.full(2, np.nan)
        out.append((mae[i].mean(axis=0).tolist(), std.tolist()))
        i += 1
    return out


def _key(discrete: dict[str, Any], controller: str) -> str:
    return json.dumps({k: v for k, v in discrete.items()
                       if controller == "pid" or k not in PID_ONLY}, sort_keys=True)


def evaluate(settings: CalibrationSettings, readings: list[Reading], runs: int, jobs: int,
             progress: bool, what: str) -> None:
    """Fill in the means of ``readings`` (seeds: the first ``runs`` of the study's seed)."""
    seeds = run_seeds(settings.seed, runs)
    tasks: list[tuple[str, str, list[int]]] = []  # (controller, group key, reading indices)
    for controller in ("pid", "nnpd"):
        groups: dict[str, list[int]] = {}
        for i, r in enumerate(readings):
            groups.setdefault(_key(r.discrete, controller), []).append(i)
        tasks += [(controller, key, idx) for key, idx in groups.items()]
    # each NNPD group serves readings that differ only in PID-only choices: evaluate a shape
    # once per group (deduplicated by value)
    with ProcessPoolExecutor(max_workers=max(1, jobs)) as pool, \
            tqdm(total=len(tasks), desc=what, unit="batch", disable=not progress,
                 file=sys.stderr, dynamic_ncols=True) as bar:
        futures = {}
        for controller, _, idx in tasks:
            shapes, where = [], []
            for i in idx:
                shape = readings[i].shape
                if shape not in shapes:
                    shapes.append(shape)
                where.append(shapes.index(shape))
            discrete = readings[idx[0]].discrete
            future = pool.submit(_evaluate_group, settings.scenario_file, controller, discrete,
                                 shapes, seeds, settings.duration_s)
            futures[future] = (controller, idx, where)
        for future in futures:
            controller, idx, where = futures[future]
            result = future.result()
            for i, w in zip(idx, where, strict=True):
                value = result[w]
                if isinstance(value, str):
                    readings[i].refused = value or "refused"
                    readings[i].means.clear()
                    continue
                readings[i].means[controller] = value[0]
                readings[i].stds[controller] = value[1]
                readings[i].runs = runs
            bar.update(1)


def _perturbed(shape: dict[str, float], n: int, rng: np.random.Generator
               ) -> list[dict[str, float]]:
    out = []
    for _ in range(n):
        new = {}
        for k, value in shape.items():
            lo, hi, _ = CONTINUOUS[k]
            new[k] = float(np.clip(value + rng.normal(scale=0.08 * (hi - lo)), lo, hi))
        out.append(new)
    return out


def _distinct(readings: list[Reading], tolerance: float) -> list[Reading]:
    """Readings that differ in a discrete choice or by > 10 % of a continuous range."""
    chosen: list[Reading] = []
    for r in readings:
        same = any(r.discrete == c.discrete and all(
            abs(r.shape[k] - c.shape[k]) <= 0.1 * (CONTINUOUS[k][1] - CONTINUOUS[k][0])
            for k in CONTINUOUS) for c in chosen)
        if not same:
            chosen.append(r)
    return chosen


def run_calibration(settings: CalibrationSettings, jobs: int, progress: bool = True
                    ) -> dict[str, Any]:
    """The whole study; returns everything the report shows (JSON-ready)."""
    base = load_scenario(settings.scenario_file)
    combos = _discrete_combinations("pid")
    shapes = _latin_shapes(settings.shapes, settings.seed)
    screened = [Reading(dict(d), dict(s)) for d in combos for s in shapes]
    evaluate(settings, screened, settings.screen_runs, jobs, progress, "calibration: screen")
    ranked = sorted((r for r in screened if r.means), key=lambda r: r.score)
    rng = np.random.default_rng(np.random.SeedSequence(settings.seed).spawn(1)[0])
    refined = [Reading(dict(r.discrete), shape) for r in ranked[:settings.refine_best]
               for shape in _perturbed(r.shape, settings.refine_shapes, rng)]
    evaluate(settings, refined, settings.screen_runs, jobs, progress, "calibration: refine")
    every = sorted((r for r in screened + refined if r.means), key=lambda r: r.score)
    best = [Reading(dict(r.discrete), dict(r.shape))
            for r in _distinct(every, settings.tolerance)[:settings.confirm_best]]
    evaluate(settings, best, settings.confirm_runs, jobs, progress, "calibration: confirm")
    best.sort(key=lambda r: r.score)
    fitting = [r for r in every if r.worst <= settings.tolerance]
    refused: dict[str, int] = {}
    for r in screened + refined:
        if r.refused:
            refused[r.refused] = refused.get(r.refused, 0) + 1
    return {
        "settings": asdict(settings),
        "paper_means": PAPER_TABLE1_MEANS,
        "search_space": {"continuous": {k: [lo, hi, why] for k, (lo, hi, why)
                                        in CONTINUOUS.items()},
                         "discrete": DISCRETE},
        "evaluated": len(screened) + len(refined),
        "refused": refused,
        "best": [_reading_dict(r, base) for r in best],
        "uniqueness": {
            "within_tolerance_screened": len(fitting),
            "distinct_within_tolerance": len(_distinct(fitting, settings.tolerance)),
            "discrete_combinations_within_tolerance": len({_key(r.discrete, "pid")
                                                           for r in fitting}),
            "ranges_within_tolerance": {k: [min(r.shape[k] for r in fitting),
                                            max(r.shape[k] for r in fitting)]
                                        for k in CONTINUOUS} if fitting else {}},
        "fits": bool(best) and min(r.worst for r in best) <= settings.tolerance,
        "blockers": blockers(every, settings.tolerance),
        "theta_ratio": _ratio_summary(every),
        "travel_loop": travel_loop_demand(base),
        "evaluated_readings": [{"discrete": r.discrete, "shape": r.shape, "means": r.means}
                               for r in every],
    }


def blockers(readings: list[Reading], tolerance: float) -> dict[str, Any]:
    """What keeps each mean from the paper's.

    Its range over every evaluated reading, and its best residual among the readings whose
    other three means lie within k x ``tolerance``, for the smallest k in (1, 2, 3, 5) at which
    there are such readings.
    """
    out: dict[str, Any] = {}
    fitted = [r for r in readings if len(r.means) == 2]
    for k, (c, i) in enumerate(MEANS_ORDER):
        name = f"{c}_{'theta' if i == 0 else 'psi'}"
        values = [r.residuals[k] for r in fitted]
        entry: dict[str, Any] = {"range": [min(values), max(values)] if values else []}
        for factor in (1, 2, 3, 5):
            others = [r for r in fitted if all(abs(x) <= factor * tolerance
                                               for j, x in enumerate(r.residuals) if j != k)]
            if others:
                closest = min(others, key=lambda r: abs(r.residuals[k]))
                entry.update(others_within=factor * tolerance, readings=len(others),
                             best_residual=closest.residuals[k], reading=closest.label())
                break
        out[name] = entry
    return out


def _ratio_summary(readings: list[Reading]) -> dict[str, float]:
    """PID/NNPD theta MAE ratio over the evaluated readings, against the paper's."""
    ratios = np.array([r.means["pid"][0] / r.means["nnpd"][0] for r in readings
                       if len(r.means) == 2])
    paper = PAPER_TABLE1_MEANS["pid"][0] / PAPER_TABLE1_MEANS["nnpd"][0]
    if not len(ratios):
        return {"paper": paper}
    return {"paper": paper, "min": float(ratios.min()), "median": float(np.median(ratios)),
            "max": float(ratios.max())}


def _reading_dict(r: Reading, base: LoadedScenario) -> dict[str, Any]:
    return {"label": r.label(), "discrete": r.discrete, "shape": r.shape, "runs": r.runs,
            "means": r.means, "stds": r.stds, "residuals": r.residuals, "score": r.score,
            "worst": r.worst, "overrides": r.overrides(base)}


def travel_loop_demand(loaded: LoadedScenario) -> dict[str, Any]:
    """What a psi MAE of the paper's 0.6 deg asks of the travel loop under its Q and R.

    On the circle (after the lead-in) psi_r = R_psi sin(w t). The linear closed loop of the
    LQR-based PID (reference positions and rates fed, integrators on) tracks it with an error
    of amplitude |S(jw)| R_psi, S = 1 - T the travel error's response; the MAE of a sinusoid is
    2/pi of its amplitude. So MAE_psi = 0.6 deg needs |S(jw)| R_psi <= 0.3 pi deg.
    """
    from heli_core.design import design
    d = design(loaded).lqr
    a_cl = d.a - d.b @ d.k
    # reference input: x_ref = [0, 0, psi_r, 0, 0, psi_r', 0, 0]; the integrator integrates
    # psi - psi_r: the 8th row gets -psi_r
    b_ref = d.b @ d.k[:, [2, 5]]  # columns: psi_r, psi_r'
    b_int = np.zeros((8, 1))
    b_int[7, 0] = -1.0

    def error_gain(period_s: float) -> float:
        w = 2 * math.pi / period_s
        u = b_ref @ np.array([1.0, 1j * w]) + b_int[:, 0]
        x = np.linalg.solve(1j * w * np.eye(8) - a_cl, u)
        return float(abs(1.0 - x[2]))

    target = PAPER_TABLE1_MEANS["pid"][1]
    periods = [10.0, 20.0, 30.0, 40.0, 60.0]
    return {
        "target_mae_psi_deg": target,
        "error_gain_by_period_s": {str(p): error_gain(p) for p in periods},
        "max_radius_yaw_deg_by_period_s": {str(p): target * math.pi / 2 / error_gain(p)
                                           for p in periods},
        "scenario_period_s": loaded.scenario.reference.period_s,
        "scenario_radius_yaw_deg": loaded.scenario.reference.radius_yaw_deg,
        "predicted_mae_psi_deg": 2 / math.pi * error_gain(loaded.scenario.reference.period_s)
        * loaded.scenario.reference.radius_yaw_deg,
    }


def calibration_markdown(result: dict[str, Any]) -> str:
    """The study as a report section."""
    s, tol = result["settings"], result["settings"]["tolerance"]
    lines = ["## Calibration study (uses the paper's Table 1 means; not the `paper` scenario)",
             "",
             "The paper's Table 1 means (degrees, 500 runs): "
             + ", ".join(f"{c.upper()} θ {m[0]:.4f} ψ {m[1]:.4f}"
                         for c, m in result["paper_means"].items()) + ".",
             f"Searched: {result['evaluated']} readings ({s['shapes']} reference shapes × every "
             f"combination of the discrete choices, then {s['refine_best']} × "
             f"{s['refine_shapes']} around the best), {s['screen_runs']} seeds each; the "
             f"{s['confirm_best']} best distinct readings confirmed with {s['confirm_runs']} "
             "seeds. A reading fits when all four means lie within "
             f"{tol:.0%} of the paper's.", ""]
    if result["refused"]:
        lines.append("Refused by the physical rules: " + ", ".join(
            f"{n} ({rule})" for rule, n in sorted(result["refused"].items())) + ".")
        lines.append("")
    lines += ["| # | reading | PID θ | PID ψ | NNPD θ | NNPD ψ | RMS residual | worst |",
              "|---|---|---|---|---|---|---|---|"]
    for i, b in enumerate(result["best"], 1):
        m, res = b["means"], b["residuals"]
        cells = [f"{m[c][j]:.3f} ({res[k]:+.0%})" for k, (c, j) in enumerate(MEANS_ORDER)]
        lines.append(f"| {i} | {b['label']} | " + " | ".join(cells)
                     + f" | {b['score']:.1%} | {b['worst']:.1%} |")
    u = result["uniqueness"]
    lines += ["", f"Uniqueness: {u['within_tolerance_screened']} of the screened readings fit "
              f"within {tol:.0%} ({u['distinct_within_tolerance']} distinct, over "
              f"{u['discrete_combinations_within_tolerance']} combinations of the discrete "
              "choices)."]
    if u["ranges_within_tolerance"]:
        lines.append("Ranges among them: " + "; ".join(
            f"{k.split('.')[-1]} {lo:.1f}..{hi:.1f}"
            for k, (lo, hi) in u["ranges_within_tolerance"].items()) + ".")
    lines += ["", "What stands in the way, mean by mean (relative to the paper's):"]
    for name, b in result["blockers"].items():
        text = (f"- {name}: {b['range'][0]:+.0%} to {b['range'][1]:+.0%} over every reading"
                if b["range"] else f"- {name}: no reading evaluated")
        if "best_residual" in b:
            text += (f"; {b['best_residual']:+.0%} at best while the other three lie within "
                     f"{b['others_within']:.0%} ({b['readings']} readings)")
        lines.append(text)
    r = result["theta_ratio"]
    if "median" in r:
        lines.append(f"- θ ratio PID/NNPD: the paper's {r['paper']:.2f}; ours "
                     f"{r['min']:.2f} to {r['max']:.2f} (median {r['median']:.2f}) over the "
                     "evaluated readings.")
    t = result["travel_loop"]
    lines += ["", "What ψ MAE 0.6° asks of the travel loop (linear closed loop of the paper's Q "
              "and R, circle after the lead-in): error amplitude = |S(jω)| R_ψ, MAE = 2/π of "
              "it. " + "; ".join(
                  f"period {p} s: |S| = {g:.3f}, R_ψ ≤ "
                  f"{t['max_radius_yaw_deg_by_period_s'][p]:.1f}°"
                  for p, g in t["error_gain_by_period_s"].items()) + ". The `paper` "
              f"scenario's circle ({t['scenario_radius_yaw_deg']:g}°, "
              f"{t['scenario_period_s']:g} s) predicts ψ MAE "
              f"{t['predicted_mae_psi_deg']:.2f}°."]
    verdict = ("A reading brings all four means within the tolerance: shipped as scenario "
               "`paper_calibrated`." if result["fits"] else
               "No reading brings all four means within the tolerance; the closest is #1.")
    lines += ["", verdict]
    return "\n".join(lines)


def write_calibration(result: dict[str, Any], out: Path) -> Path:
    """calibration.json and calibration.md under ``out``."""
    out.mkdir(parents=True, exist_ok=True)
    (out / "calibration.json").write_text(json.dumps(result, indent=2, default=_plain),
                                          encoding="utf-8")
    md = out / "calibration.md"
    md.write_text(calibration_markdown(result) + "\n", encoding="utf-8")
    return md


def calibrated_scenario_yaml(base: LoadedScenario, result: dict[str, Any]) -> str:
    """The best reading as a scenario file (``paper_calibrated``).

    Each changed value carries the study as its reason; the description gives the verdict.
    """
    import yaml
    best = result["best"][0]
    data = yaml.safe_load(base.path.read_text(encoding="utf-8"))
    fits = best["worst"] <= result["settings"]["tolerance"]
    residuals = ", ".join(f"{c.upper()} {'θ' if i == 0 else 'ψ'} {r:+.0%}"
                          for (c, i), r in zip(MEANS_ORDER, best["residuals"], strict=True))
    verdict = (f"all four means within {result['settings']['tolerance']:.0%}" if fits else
               f"NOT within {result['settings']['tolerance']:.0%}: the closest reading found "
               f"(worst residual {best['worst']:.0%})")
    data["name"] = "paper_calibrated"
    data["description"] = (
        "CALIBRATION STUDY, not the paper's principled choices: the reading of the open "
        "choices whose Table 1 means come closest to the paper's (heli-sil calibrate, seed "
        f"{result['settings']['seed']}, {best['runs']} runs: {residuals}; RMS "
        f"{best['score']:.0%}); {verdict}. Fitted to the paper's means; use `paper` for the "
        "principled experiment.")
    why = f"calibration study (heli-sil calibrate): the closest reading, {verdict}"
    for dotted, value in best["overrides"].items():
        node = data
        *parents, leaf = dotted.split(".")
        for key in parents:
            node = node[key]
        entry = node[leaf]
        plain = value.tolist() if hasattr(value, "tolist") else value
        node[leaf] = ({"value": plain, "reason": why} if entry.get("value") != plain
                      else entry)
    header = "# Written by `heli-sil calibrate --write-scenario`; see the reasons.\n"
    return header + yaml.safe_dump(data, sort_keys=False, allow_unicode=True, width=100)


def _plain(value: Any) -> Any:
    if isinstance(value, np.generic):
        return value.item()
    raise TypeError(f"not JSON: {value!r}")
