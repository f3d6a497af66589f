"""The sensitivity table: a small Monte Carlo per plausible alternative of each open choice.

Every row changes one choice of the scenario (docs/scenario.md lists the alternatives); the
row's means say how much Table 1 depends on it. ``make run`` (``heli-sil paper``) prints it.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

from heli_core.config import ConfigError
from heli_core.scenario import LoadedScenario, with_overrides
from heli_sil.evaluation.montecarlo import run_montecarlo, settings_for
from heli_sil.evaluation.study import Engine


@dataclass(frozen=True)
class Variation:
    """One alternative of one open choice."""

    choice: str
    alternative: str
    overrides: dict[str, Any]


def sensitivity_variations(loaded: LoadedScenario) -> list[Variation]:
    """The plausible alternatives of each open choice (docs/scenario.md)."""
    s = loaded.scenario
    fr = s.friction
    paper_q_order = ["phi", "theta", "psi", "dphi", "dtheta", "dpsi", "int_theta", "int_psi"]
    return [
        Variation("baseline", "the paper scenario as chosen", {}),
        Variation("circle size", "radius 10 deg",
                  {"reference.radius_pitch_deg": 10.0, "reference.radius_yaw_deg": 10.0}),
        Variation("circle size", "radius 25 deg",
                  {"reference.radius_pitch_deg": 25.0, "reference.radius_yaw_deg": 25.0}),
        Variation("circle period", "10 s", {"reference.period_s": 10.0}),
        Variation("circle period", "40 s", {"reference.period_s": 40.0}),
        Variation("tau_d N(0; 0.01)", "0.01 is the std", {"disturbance.meaning": "std"}),
        Variation("mass step", "no step at all", {"mass_step.interpretation": "none"}),
        Variation("mass step", "17.8 % of the body mass",
                  {"mass_step.interpretation": "body_mass_fraction"}),
        Variation("friction", "none", {"friction.viscous_n_m_s_per_rad": [0.0] * 3,
                                       "friction.coulomb_n_m": [0.0] * 3}),
        Variation("friction", "x3", {
            "friction.viscous_n_m_s_per_rad": [3 * v for v in fr.viscous_n_m_s_per_rad],
            "friction.coulomb_n_m": [3 * v for v in fr.coulomb_n_m]}),
        Variation("Q state order", "[phi, theta, psi, ...] (the paper's q order)",
                  {"lqr.q_state_order": paper_q_order}),
        Variation("PID reference rates", "not fed forward", {"pid.feed_reference_rates": False}),
        Variation("circle period", "120 s", {"reference.period_s": 120.0}),
        Variation("circle start", "at q_i, no blend", {"reference.start": "at_start"}),
        *[Variation("rate estimate (both)", text, {f"{c}.{k}": v for c in ("pid", "nnpd")
                                                   for k, v in ov.items()})
          for text, ov in (
              ("first-order 50 rad/s", {"rate_estimate": "first_order",
                                        "derivative_cutoff_rad_s": 50.0}),
              ("first-order 20 rad/s", {"rate_estimate": "first_order",
                                        "derivative_cutoff_rad_s": 20.0}),
              ("backward difference", {"rate_estimate": "backward_difference"}))],
        *[Variation("LQR -> NNPD mapping", m, {"nnpd.gain_mapping": m})
          for m in ("without_trim", "per_motor", "closed_loop_poles")],
        Variation("NN start", "W(0), V(0) uniform +-0.5", {
            "nnpd.initial_output_weight_scale": 0.5, "nnpd.initial_input_weight_scale": 0.5}),
        Variation("NN input", "tracking errors only", {"nnpd.nn_input": "errors"}),
        *[Variation("NN input units", u, {"nnpd.input_units": u})
          for u in ("degrees", "normalised")],
        Variation("weight-law integration", "exact linear part",
                  {"nnpd.integration": "exact_linear"}),
        *[Variation("robust term (33)", form, {"nnpd.robust_term": form})
          for form in ("bound_only", "error_bound")],
    ]


def sensitivity(loaded: LoadedScenario, runs: int, seed: int, out: Path, engine: Engine,
                progress: bool, duration_s: float | None = None) -> list[dict[str, Any]]:
    """A small Monte Carlo per variation; rows with means and PID/NNPD ratios."""
    rows: list[dict[str, Any]] = []
    for i, v in enumerate(sensitivity_variations(loaded)):
        row: dict[str, Any] = {"choice": v.choice, "alternative": v.alternative,
                               "overrides": v.overrides}
        try:
            with_overrides(loaded, v.overrides)
        except ConfigError as err:
            row["infeasible"] = str(err).split(": ", 1)[-1]
            rows.append(row)
            continue
        settings = settings_for(loaded.path, runs, ("pid", "nnpd"), seed, False,
                                duration_s=duration_s, overrides=v.overrides)
        t, _ = run_montecarlo(settings, out / f"{i:02d}", engine, progress=progress)
        for c in ("pid", "nnpd"):
            for a in ("theta", "psi"):
                row[f"{c}_{a}"] = t[c][a].mean
        row["ratio_theta"] = row["pid_theta"] / row["nnpd_theta"]
        row["ratio_psi"] = row["pid_psi"] / row["nnpd_psi"]
        rows.append(row)
    return rows


def sensitivity_markdown(rows: list[dict[str, Any]], runs: int) -> str:
    """The sensitivity table."""
    lines = [f"Sensitivity: mean MAE (deg) over {runs} runs per controller and point; ratio = "
             "PID / NNPD (above 1: NNPD better).", "",
             "| open choice | alternative | PID θ | PID ψ | NNPD θ | NNPD ψ | ratio θ | ratio ψ |",
             "|---|---|---|---|---|---|---|---|"]
    for r in rows:
        if "infeasible" in r:
            lines.append(f"| {r['choice']} | {r['alternative']} | {r['infeasible']} "
                         "| | | | | |")
            continue
        lines.append(f"| {r['choice']} | {r['alternative']} | {r['pid_theta']:.3f} | "
                     f"{r['pid_psi']:.3f} | {r['nnpd_theta']:.3f} | {r['nnpd_psi']:.3f} | "
                     f"{r['ratio_theta']:.2f} | {r['ratio_psi']:.2f} |")
    return "\n".join(lines)
