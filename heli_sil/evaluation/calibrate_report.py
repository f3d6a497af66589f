"""The calibration study's report: what stands in the way, the figures' claims, the text.

Pure functions of the study's results (heli_sil.evaluation.calibrate) and of a scenario.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from heli_core.design import design
from heli_core.scenario import LoadedScenario
from heli_core.simulate import simulate
from heli_sil.evaluation.calibrate_space import (
    MEAN_NAMES,
    MEANS_ORDER,
    PAPER_TABLE1_MEANS,
    PLAUSIBLE,
    describe,
    residuals,
)


def rate_label(variant: dict[str, Any], controller: str) -> str:
    """The rate estimate of a controller variant, first-order cutoffs in three bands."""
    kind = str(variant.get(f"{controller}.rate_estimate", ""))
    if kind != "first_order":
        return kind
    w = variant[f"{controller}.derivative_cutoff_rad_s"]
    band = "10-20" if w < 20 else "20-50" if w < 50 else "50-100"
    return f"first_order {band} rad/s"


def blockers(readings: list[Any], tolerance: float) -> dict[str, Any]:
    """What keeps each mean from the paper's, and the NNPD θ each NNPD rate estimate allows.

    A mean's range over every reading, and its best residual among the readings whose other
    three means lie within k x ``tolerance``, for the smallest k in (1, 2, 3, 5) with any.
    """
    def closest(pool: list[Any], k: int) -> dict[str, Any]:
        for factor in (1, 2, 3, 5):
            others = [r for r in pool if all(abs(x) <= factor * tolerance
                                             for j, x in enumerate(r.residuals) if j != k)]
            if others:
                best = min(others, key=lambda r: abs(r.residuals[k]))
                return {"others_within": factor * tolerance, "readings": len(others),
                        "best_residual": best.residuals[k]}
        return {}
    out: dict[str, Any] = {}
    for k, name in enumerate(MEAN_NAMES):
        values = [r.residuals[k] for r in readings]
        out[name] = {"range": [min(values), max(values)] if values else [],
                     **closest(readings, k)}
    by_rate: dict[str, list[Any]] = {}
    for r in readings:
        by_rate.setdefault(rate_label(r.nnpd, "nnpd"), []).append(r)
    out["NNPD θ by NNPD rate estimate"] = {
        label: {"range": [min(r.residuals[2] for r in pool), max(r.residuals[2] for r in pool)],
                **closest(pool, 2)} for label, pool in sorted(by_rate.items())}
    return out


def figure_check(loaded: LoadedScenario, seed: int = 0, duration_s: float | None = None
                 ) -> dict[str, Any]:
    """The paper's claims on Figures 5-7 measured on one run of ``loaded``.

    The NNPD "starts badly" (large weight errors): its elevation error over the first 5 s
    against the PID's and against its own later; "at t = 15 s the NN increases its
    contribution": the NN's part of each motor's voltage (``/nnpd/nn_voltages``) in windows
    before and after the step.
    """
    runs = {c: simulate(loaded, c, seed, duration_s) for c in ("pid", "nnpd")}
    t = runs["nnpd"].time_s
    step = loaded.scenario.mass_step.time_s

    def theta_error(c: str, lo: float, hi: float) -> float:
        r, keep = runs[c], (t >= lo) & (t < hi)
        return float(np.rad2deg(np.abs(r.reference_rad[keep, 0] - r.angles_rad[keep, 0])).mean())

    nn = runs["nnpd"].nn_volts
    windows = [(0.0, 5.0), (5.0, step), (step - 2.0, step), (step, step + 2.0),
               (step + 2.0, step + 5.0), (t[-1] - 5.0, t[-1] + 1.0)]
    return {
        "seed": seed,
        "theta_error_deg": {c: {f"{lo:g}-{hi:g} s": theta_error(c, lo, hi)
                                for lo, hi in ((0.0, 5.0), (5.0, step), (step, t[-1] + 1.0))}
                            for c in runs},
        "nn_volts_per_motor_mean": {f"{lo:g}-{hi:g} s": float(nn[(t >= lo) & (t < hi)].mean())
                                    for lo, hi in windows},
    }


def travel_loop_demand(loaded: LoadedScenario) -> dict[str, Any]:
    """What a psi MAE of the paper's 0.6 deg asks of the travel loop under its Q and R.

    On the circle (after the lead-in) psi_r = R_psi sin(w t). The linear closed loop of the
    LQR-based PID tracks it with an error of amplitude |S(jw)| R_psi; the MAE of a sinusoid is
    2/pi of its amplitude. So MAE_psi = 0.6 deg needs |S(jw)| R_psi <= 0.3 pi deg.
    """
    d = design(loaded).lqr
    a_cl = d.a - d.b @ d.k
    b_ref = d.b @ d.k[:, [2, 5]]  # x_ref = [0, 0, psi_r, 0, 0, psi_r', 0, 0]
    b_int = np.zeros(8)
    b_int[7] = -1.0  # the integrator integrates psi - psi_r

    def error_gain(period_s: float) -> float:
        w = 2 * math.pi / period_s
        x = np.linalg.solve(1j * w * np.eye(8) - a_cl, b_ref @ np.array([1.0, 1j * w]) + b_int)
        return float(abs(1.0 - x[2]))

    target = PAPER_TABLE1_MEANS["pid"][1]
    periods = [10.0, 20.0, 40.0, 60.0, 120.0]
    r = loaded.scenario.reference
    return {"error_gain_by_period_s": {str(p): error_gain(p) for p in periods},
            "max_radius_yaw_deg_by_period_s": {str(p): target * math.pi / 2 / error_gain(p)
                                               for p in periods},
            "scenario_period_s": r.period_s, "scenario_radius_yaw_deg": r.radius_yaw_deg,
            "predicted_mae_psi_deg": 2 / math.pi * error_gain(r.period_s) * r.radius_yaw_deg}


def _cells(means: dict[str, list[float]]) -> str:
    res = residuals(means)
    return " | ".join(f"{means[c][j]:.3f} ({res[k]:+.0%})" for k, (c, j) in enumerate(MEANS_ORDER))


def reading_label(b: dict[str, Any]) -> str:
    """A reading's choices as text."""
    return "; ".join(describe(part) for part in (b["plant"], b["shape"], b["pid"], b["nnpd"]))


def calibration_markdown(result: dict[str, Any]) -> str:
    """The study as a report section."""
    s, tol = result["settings"], result["settings"]["tolerance"]
    oat = result["one_at_a_time"]
    lines = ["## Calibration study (uses the paper's Table 1 means; not the `paper` scenario)",
             "", "The paper's Table 1 means (degrees, 500 runs): " + ", ".join(
                 f"{c.upper()} θ {m[0]:.4f} ψ {m[1]:.4f}"
                 for c, m in result["paper_means"].items()) + ".", "",
             f"### One choice at a time ({s['oat_runs']} seeds; each row changes one choice "
             "of the base scenario; in brackets: against the paper's mean; Δ: against the "
             "base's)", "", "| choice | " + " | ".join(MEAN_NAMES) + " | Δ " +
             " | Δ ".join(MEAN_NAMES) + " |", "|---|" + "---|" * 8]
    base = oat[0]["means"]
    for row in oat:
        if "refused" in row:
            lines.append(f"| {row['choice']} | refused: {row['refused']} |" + " |" * 7)
            continue
        deltas = [row["means"][c][j] / base[c][j] - 1.0 for c, j in MEANS_ORDER]
        lines.append(f"| {row['choice']} | {_cells(row['means'])} | "
                     + " | ".join(f"{d:+.0%}" for d in deltas) + " |")
    lines += ["", f"### Joint search ({result['evaluated']} readings from "
              f"{result['halves_evaluated']} evaluations of one controller on one shape: "
              f"{s['plants']} plant "
              f"parts × {s['shapes']} shapes × {s['pid_variants']} PID × {s['nnpd_variants']} "
              f"NNPD variants, {s['screen_runs']} seeds, then {s['refine_best']} × "
              f"{s['refine_shapes']} around the best; the {s['confirm_best']} best distinct "
              f"confirmed with {s['confirm_runs']} seeds; seed {s['seed']})", ""]
    if result["refused"]:
        lines += ["Refused: " + ", ".join(f"{n} ({rule})" for rule, n in
                                          sorted(result["refused"].items())) + ".", ""]
    lines += ["| # | reading | " + " | ".join(MEAN_NAMES) + " | RMS | worst |",
              "|---|---|" + "---|" * 6]
    for i, b in enumerate(result["best"], 1):
        lines.append(f"| {i} | {reading_label(b)} | {_cells(b['means'])} | {b['score']:.1%} | "
                     f"{b['worst']:.1%} |")
    u = result["uniqueness"]
    lines += ["", f"Uniqueness: {u['within_tolerance_screened']} of the screened readings fit "
              f"within {tol:.0%} ({u['distinct_within_tolerance']} distinct, under "
              f"{u['plant_parts_within_tolerance']} plant parts).", "",
              "What stands in the way (relative to the paper's means):"]
    for name, b in result["blockers"].items():
        if name.startswith("NNPD θ by"):
            continue
        lines.append(_blocker_line(name, b))
    lines += ["", "The NNPD θ each NNPD rate estimate allows:"]
    for label, b in result["blockers"]["NNPD θ by NNPD rate estimate"].items():
        lines.append(_blocker_line(label, b))
    lines += ["", _spread_text(result["spread"]), "", _figure_text(result["figures"]), "",
              _travel_text(result["travel_loop"]), "",
              ("A reading brings all four means within the tolerance: #1, shipped as "
               "`paper_calibrated`." if result["fits"] else
               "No reading brings all four means within the tolerance; the closest is #1.")]
    return "\n".join(lines)


def _blocker_line(name: str, b: dict[str, Any]) -> str:
    text = (f"- {name}: {b['range'][0]:+.0%} to {b['range'][1]:+.0%} over every reading"
            if b["range"] else f"- {name}: no reading")
    if "best_residual" in b:
        text += (f"; {b['best_residual']:+.0%} at best while the other three lie within "
                 f"{b['others_within']:.0%} ({b['readings']} readings)")
    return text


def _spread_text(spread: dict[str, Any]) -> str:
    lines = ["Our Table 1 standard deviations (deg) by the reading of τ_d's 0.01:", "",
             "| scenario | τ_d 0.01 is | " + " | ".join(f"{n} mean ± std" for n in MEAN_NAMES)
             + " |", "|---|---|" + "---|" * 4]
    for name, by in spread.items():
        for meaning, halves in by.items():
            cells = []
            for c, j in MEANS_ORDER:
                h = halves[c]
                cells.append(h if isinstance(h, str)
                             else f"{h['mean'][j]:.3f} ± {h['std'][j]:.3f}")
            lines.append(f"| {name} | {meaning} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def _figure_text(fig: dict[str, Any]) -> str:
    if not fig:
        return ""
    th, nn = fig["theta_error_deg"], fig["nn_volts_per_motor_mean"]
    return ("The best reading's run (seed " + str(fig["seed"]) + ") beside Figures 5-7: mean |θ "
            "error| (deg) " + "; ".join(f"{c.upper()} " + ", ".join(
                f"{w} {v:.3f}" for w, v in by.items()) for c, by in th.items())
            + ". The NN's part of each motor's voltage (/nnpd/nn_voltages), mean per window: "
            + ", ".join(f"{w} {v:+.3f} V" for w, v in nn.items()) + ".")


def _travel_text(t: dict[str, Any]) -> str:
    return ("What ψ MAE 0.6° asks of the travel loop (linear closed loop of the paper's Q and "
            "R, circle after the lead-in): error amplitude = |S(jω)| R_ψ, MAE = 2/π of it. "
            + "; ".join(f"period {p} s: |S| = {g:.3f}, R_ψ ≤ "
                        f"{t['max_radius_yaw_deg_by_period_s'][p]:.1f}°"
                        for p, g in t["error_gain_by_period_s"].items())
            + f". The base's circle ({t['scenario_radius_yaw_deg']:g}°, "
            f"{t['scenario_period_s']:g} s) predicts ψ MAE {t['predicted_mae_psi_deg']:.2f}°.")


def write_calibration(result: dict[str, Any], out: Path) -> Path:
    """calibration.json and calibration.md under ``out``."""
    out.mkdir(parents=True, exist_ok=True)
    (out / "calibration.json").write_text(json.dumps(result, indent=2, default=_plain),
                                          encoding="utf-8")
    md = out / "calibration.md"
    md.write_text(calibration_markdown(result) + "\n", encoding="utf-8")
    return md


def calibrated_scenario_yaml(base: LoadedScenario, result: dict[str, Any]) -> str:
    """The best reading as a scenario file (``paper_calibrated``), each choice with its reason."""
    import yaml  # the writer, only when a scenario is written
    best, tol = result["best"][0], result["settings"]["tolerance"]
    data = yaml.safe_load(base.path.read_text(encoding="utf-8"))
    fits = best["worst"] <= tol
    res = ", ".join(f"{n} {r:+.0%}" for n, r in zip(MEAN_NAMES, best["residuals"], strict=True))
    verdict = (f"all four means within {tol:.0%}" if fits else f"NOT within {tol:.0%}: the "
               f"closest reading found (worst residual {best['worst']:.0%})")
    changed = []
    for dotted, value in best["overrides"].items():
        node = data
        *parents, leaf = dotted.split(".")
        for key in parents:
            node = node[key]
        plain = value.tolist() if hasattr(value, "tolist") else value
        if node[leaf].get("value") == plain:
            continue
        topic = next((k for k in PLAUSIBLE if dotted.startswith(k)), None)
        if topic is None:
            topic = "friction_scale" if dotted.startswith("friction.") else (
                "rate_estimate" if "rate_estimate" in dotted or "derivative_" in dotted else "")
        why = PLAUSIBLE.get(topic, "an open choice of the paper")
        node[leaf] = {"value": plain, "reason": f"calibration study (heli-sil calibrate), "
                                                f"{verdict}; plausible: {why}"}
        changed.append(f"{dotted} = {plain:.4g}" if isinstance(plain, float)
                       else f"{dotted} = {plain!r}")
    data["name"] = "paper_calibrated"
    data["description"] = (
        "CALIBRATION STUDY, not the paper's principled choices: the reading of the open "
        "choices whose Table 1 means come closest to the paper's (heli-sil calibrate, seed "
        f"{result['settings']['seed']}, {best['runs']} runs: {res}; RMS {best['score']:.0%}); "
        f"{verdict}. Its choices: {'; '.join(changed)}; each value's reason says why it is a "
        "plausible reading. Fitted to the paper's means; use `paper` for the principled "
        "experiment.")
    header = "# Written by `heli-sil calibrate --write-scenario`; see the reasons.\n"
    return header + yaml.safe_dump(data, sort_keys=False, allow_unicode=True, width=100)


def _plain(value: Any) -> Any:
    if isinstance(value, np.generic):
        return value.item()
    raise TypeError(f"not JSON: {value!r}")
