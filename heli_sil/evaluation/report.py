"""The report: Table 1, figures 4-7 of one run per controller, assumptions, sensitivity.

Figures are drawn with matplotlib (Agg) from a run's series, whether it came from a bag
(heli_sil.evaluation.analysis.BagTrajectory) or from the in-process runner (heli_core.simulate).
"""

from __future__ import annotations

import json
from dataclasses import asdict
from pathlib import Path
from typing import Any, Protocol

import matplotlib
import matplotlib.pyplot as plt
import numpy as np
from numpy.typing import NDArray

from heli_core.scenario import LoadedScenario, default_scenario_path
from heli_sil.evaluation.analysis import read_trajectory
from heli_sil.evaluation.calibrate_space import PAPER_TABLE1_MEANS
from heli_sil.evaluation.montecarlo import (
    Stat,
    failed,
    load_results,
    scenario_of,
    table,
)
from heli_sil.evaluation.paired import paired_markdown, paired_table, pairs, shown
from heli_sil.evaluation.sensitivity import sensitivity as sensitivity  # re-export
from heli_sil.evaluation.sensitivity import sensitivity_markdown

matplotlib.use("Agg")  # the figures are files: no display

Array = NDArray[np.float64]
COLORS = {"pid": "tab:blue", "nnpd": "tab:red"}
OTHER_COLORS = ("tab:green", "tab:purple", "tab:orange", "tab:brown", "tab:pink", "tab:olive")


def color_of(name: str, names: list[str]) -> str:
    """Ours keep their colours in every figure; other controllers take the next free ones."""
    others = [n for n in names if n not in COLORS]
    return COLORS.get(name) or OTHER_COLORS[others.index(name) % len(OTHER_COLORS)]


class Series(Protocol):
    """What a figure needs of one run."""

    @property
    def time_s(self) -> Array: ...  # noqa: D102
    @property
    def angles_rad(self) -> Array: ...  # noqa: D102
    @property
    def reference_rad(self) -> Array: ...  # noqa: D102
    @property
    def volts(self) -> Array: ...  # noqa: D102
    @property
    def nn_volts(self) -> Array: ...  # noqa: D102


def _mark_step(ax: Any, t_step: float) -> None:
    ax.axvline(t_step, color="0.4", ls=":", lw=1)


def figures(runs: dict[str, Series], loaded: LoadedScenario, out: Path) -> list[Path]:
    """Figures 4-7 in the spirit of the paper; returns the PNG paths."""
    out.mkdir(parents=True, exist_ok=True)
    t_step = loaded.scenario.mass_step.time_s
    step_label = f"mass step t = {t_step:g} s"
    paths = []
    any_run = next(iter(runs.values()))
    ref_deg = np.rad2deg(any_run.reference_rad)

    fig, ax = plt.subplots(figsize=(6.4, 5.2))
    ax.plot(ref_deg[:, 1], ref_deg[:, 0], "k--", lw=1.2, label="reference")
    for name, r in runs.items():
        q = np.rad2deg(r.angles_rad)
        ax.plot(q[:, 2], q[:, 0], color=color_of(name, list(runs)), lw=1, label=shown(name))
        k = int(np.searchsorted(r.time_s, t_step))
        if k < len(q):
            ax.plot(q[k, 2], q[k, 0], "o", color=color_of(name, list(runs)), ms=5)
    ax.set_xlabel("travel ψ (deg)")
    ax.set_ylabel("elevation θ (deg)")
    ax.set_title(f"Fig. 4: path of point C (dots: {step_label})")
    ax.set_aspect("equal", adjustable="datalim")
    ax.grid(alpha=0.3)
    ax.legend()
    paths.append(_save(fig, out / "fig4_path_of_point_c.png"))

    fig, axes = plt.subplots(3, 1, figsize=(8, 7.5), sharex=True)
    labels = ("elevation θ (deg)", "roll φ (deg)", "travel ψ (deg)")  # as fig. 4 and the docs
    for i, ax in enumerate(axes):
        if i != 1:
            ax.plot(any_run.time_s, ref_deg[:, 0 if i == 0 else 1], "k--", lw=1, label="ref")
        for name, r in runs.items():
            ax.plot(r.time_s, np.rad2deg(r.angles_rad[:, i]), lw=1,
                    color=color_of(name, list(runs)), label=shown(name))
        _mark_step(ax, t_step)
        ax.set_ylabel(labels[i])
        ax.grid(alpha=0.3)
    axes[0].legend(loc="upper right")
    axes[0].set_title("Fig. 5: generalized coordinates")
    axes[-1].set_xlabel("time (s)")
    paths.append(_save(fig, out / "fig5_generalized_coordinates.png"))

    fig, axes = plt.subplots(2, 1, figsize=(8, 5.5), sharex=True)
    for i, (ax, label) in enumerate(zip(axes, ("e_θ (deg)", "e_ψ (deg)"), strict=True)):
        for name, r in runs.items():
            err = np.rad2deg(r.reference_rad[:, i] - r.angles_rad[:, 0 if i == 0 else 2])
            ax.plot(r.time_s, err, color=color_of(name, list(runs)), lw=1, label=shown(name))
        _mark_step(ax, t_step)
        ax.axhline(0, color="k", lw=0.5)
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    axes[0].legend(loc="upper right")
    axes[0].set_title(f"Fig. 6: tracking errors (dotted: {step_label})")
    axes[-1].set_xlabel("time (s)")
    paths.append(_save(fig, out / "fig6_tracking_errors.png"))

    fig, axes = plt.subplots(len(runs), 1, figsize=(8, 2.8 * len(runs) + 0.6), sharex=True,
                             squeeze=False)
    for ax, (name, r) in zip(axes[:, 0], runs.items(), strict=True):
        ax.plot(r.time_s, r.volts[:, 0], lw=1, label="V_front")
        ax.plot(r.time_s, r.volts[:, 1], lw=1, label="V_rear")
        if np.any(np.isfinite(r.nn_volts) & (r.nn_volts != 0)):
            ax.plot(r.time_s, r.nn_volts, lw=1.2, color="k", label="NN part (per motor)")
        sat = loaded.scenario.saturation_volts
        for v in (-sat, sat):
            ax.axhline(v, color="0.5", lw=0.6, ls="--")
        _mark_step(ax, t_step)
        ax.set_ylabel(f"{shown(name)} (V)")
        ax.grid(alpha=0.3)
        ax.legend(loc="upper right", fontsize=8)
    axes[0, 0].set_title("Fig. 7: control inputs (dashed: saturation)")
    axes[-1, 0].set_xlabel("time (s)")
    paths.append(_save(fig, out / "fig7_control_inputs.png"))
    return paths


def _save(fig: Any, path: Path) -> Path:
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def table1_markdown(t: dict[str, dict[str, Stat]], mode: str, seed: int,
                    failures: dict[str, int] | None = None) -> str:
    """Table 1 of the paper, for this project (with the failed runs, when there are any)."""
    lines = [f"Table 1. MAE over the Monte Carlo runs ({mode}, seed {seed}): mean ± sample "
             "standard deviation, degrees.", ""]
    if failures:
        lines += ["| controller | N | failed | MAE θ (deg) | MAE ψ (deg) |",
                  "|---|---|---|---|---|"]
    else:
        lines += ["| controller | N | MAE θ (deg) | MAE ψ (deg) |", "|---|---|---|---|"]
    for c, cols in t.items():
        th, ps = cols["theta"], cols["psi"]
        lines.append(f"| {shown(c)} | {th.n} | " + (f"{failures.get(c, 0)} | " if failures
                                                       else "")
                     + f"{th.mean:.4f} ± {th.std:.4f} | {ps.mean:.4f} ± {ps.std:.4f} |")
    return "\n".join(lines)


def paired_figure(rows: list[dict[str, Any]], controllers: tuple[str, ...], out: Path,
                  baseline: str = "pid") -> Path:
    """Per-run MAE of each controller against the baseline's (one point per seed, y = x)."""
    fig, axes = plt.subplots(1, 2, figsize=(10, 4.8))
    for j, (ax, angle) in enumerate(zip(axes, ("θ", "ψ"), strict=True)):
        values: list[float] = []
        for c in controllers:
            if c == baseline:
                continue
            _, mine, theirs = pairs(rows, c, baseline)
            ax.plot(theirs[:, j], mine[:, j], "o", ms=3, alpha=0.6, label=shown(c),
                    color=color_of(c, list(controllers)))
            values += [*mine[:, j], *theirs[:, j]]
        if values:
            lo, hi = min(values), max(values)
            ax.plot([lo, hi], [lo, hi], "k--", lw=1, label="equal")
        ax.set_xlabel(f"{shown(baseline)} MAE {angle} (deg)")
        ax.set_ylabel(f"controller's MAE {angle} (deg)")
        ax.set_title(f"MAE {angle} per run (below the line: better than {shown(baseline)})")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    out.mkdir(parents=True, exist_ok=True)
    return _save(fig, out / f"fig8_per_run_mae_vs_{baseline}.png")


def write_comparison_report(mc_dir: Path, out: Path) -> Path:
    """The report of a Monte Carlo with any controllers (ours, users'): report.md and files.

    Table 1 with a row per controller and its failed runs; the paired differences of each
    against the PID and the NNPD (evaluation.paired); figures 4-7 of the first run that every
    controller with a finished run finished (one seed for all, from the bags), and the per-run
    MAE figure.
    """
    settings, rows = load_results(mc_dir)
    controllers = settings.controllers
    loaded = scenario_of(settings.scenario_file, dict(settings.overrides))
    t, failures = table(rows, controllers), failed(rows, controllers)
    mode = (f"{'through the graph' if settings.through_graph else 'in-process'}, "
            f"{settings.runs} runs")
    table_md = table1_markdown(t, mode, settings.seed, failures)
    diffs = paired_table(rows, controllers, settings.seed)
    paired_md = paired_markdown(diffs, failures)
    out.mkdir(parents=True, exist_ok=True)
    (out / "table1.md").write_text(table_md + "\n", encoding="utf-8")
    (out / "paired.md").write_text(paired_md + "\n", encoding="utf-8")
    (out / "paired.json").write_text(json.dumps([asdict(d) for d in diffs], indent=2),
                                     encoding="utf-8")
    ok = {c: {int(r["run"]) for r in rows if r["controller"] == c and not r.get("failure")}
          for c in controllers}
    drawn = [c for c in controllers if ok[c]]  # a controller whose every run failed: none
    common = sorted(set.intersection(*(ok[c] for c in drawn))) if drawn else []
    figs: list[Path] = []
    shown = ""
    if common and settings.through_graph:
        run = common[0]
        bags = {c: mc_dir / "bags" / f"{c}_{run:04d}" for c in drawn}
        if all(b.exists() for b in bags.values()):
            figs = figures({c: read_trajectory(b) for c, b in bags.items()}, loaded,
                           out / "figures")
            shown = (f"Figures 4-7: run {run} (seed {rows_seed(rows, run)}) of "
                     f"{', '.join(drawn)} (every controller with a finished run).")
    if "pid" in controllers and len(controllers) > 1:
        figs.append(paired_figure(rows, controllers, out / "figures"))
    failed_lines = [f"- {r['controller']} run {r['run']} (seed {r['seed']}): {r['failure']}"
                    for r in rows if r.get("failure")]
    parts = [f"# heli-sil report: Monte Carlo {mc_dir} (scenario '{loaded.scenario.name}')", "",
             table_md, "", "## Paired differences (same seeds)", "", paired_md, ""]
    if failed_lines:
        parts += ["## Failed runs", "", *failed_lines, ""]
    parts += [shown, "", *[f"![{p.stem}](figures/{p.name})" for p in figs], ""]
    report = out / "report.md"
    report.write_text("\n".join(parts), encoding="utf-8")
    return report


def rows_seed(rows: list[dict[str, Any]], run: int) -> str:
    """The seed of run ``run`` (the same for every controller)."""
    return next(str(r["seed"]) for r in rows if int(r["run"]) == run)


def table1_vs_paper_markdown(tables: dict[str, dict[str, dict[str, Stat]]], mode: str,
                             seed: int, descriptions: dict[str, str] | None = None) -> str:
    """Table 1 of each scenario beside the paper's means (the paper's Table 1: means only)."""
    names = list(tables)
    head = "| controller | paper θ | paper ψ | " + " | ".join(
        f"`{n}` θ | `{n}` ψ" for n in names) + " |"
    lines = [f"Table 1 beside the paper's means: MAE (deg) over the Monte Carlo runs ({mode}, "
             f"seed {seed}), mean ± sample std; the paper's column gives its means only.",
             "", head,
             "|---|---|---|" + "---|---|" * len(names)]
    for c in ("pid", "nnpd"):
        paper_th, paper_ps = PAPER_TABLE1_MEANS[c]
        cells = []
        for n in names:
            th, ps = tables[n][c]["theta"], tables[n][c]["psi"]
            cells.append(f"{th.mean:.4f} ± {th.std:.4f} | {ps.mean:.4f} ± {ps.std:.4f}")
        lines.append(f"| {shown(c)} | {paper_th:.4f} | {paper_ps:.4f} | "
                     + " | ".join(cells) + " |")
    ratios = [f"`{n}` {tables[n]['pid']['theta'].mean / tables[n]['nnpd']['theta'].mean:.2f}"
              for n in names]
    paper_ratio = PAPER_TABLE1_MEANS["pid"][0] / PAPER_TABLE1_MEANS["nnpd"][0]
    lines += ["", f"θ ratio PID/NNPD: paper {paper_ratio:.2f}, " + ", ".join(ratios) + "."]
    for name, text in (descriptions or {}).items():
        lines += ["", f"`{name}`: {' '.join(text.split())}"]
    if "paper" in tables:
        lines += ["", table1_reading(tables["paper"])]
    return "\n".join(lines)


def table1_reading(t: dict[str, dict[str, Stat]]) -> str:
    """What differs from the paper's Table 1 and why, beside the table (issue 38)."""
    ratio = {(c, a): t[c][a].mean / PAPER_TABLE1_MEANS[c][i]
             for c in ("pid", "nnpd") for i, a in enumerate(("theta", "psi"))}
    order = "holds" if t["nnpd"]["theta"].mean < t["pid"]["theta"].mean else "does not hold"
    return (
        "**Reading Table 1.** `paper` takes the paper's words where it gives them and resolves "
        "what it leaves open once each, with the reason (docs/scenario.md; the report lists "
        "them), never by the paper's numbers. Against the paper's means it gives PID θ "
        f"×{ratio['pid', 'theta']:.2f}, ψ ×{ratio['pid', 'psi']:.2f} and NNPD θ "
        f"×{ratio['nnpd', 'theta']:.2f}, ψ ×{ratio['nnpd', 'psi']:.2f}. The paper states "
        "neither the circle's size nor its period; the travel error grows with the circle's "
        "speed, and the period moves ψ more than any other open choice (the calibration "
        "study's one-choice table). The paper's claim, the NNPD's elevation error below the "
        f"PID's, {order} here. `paper_calibrated` is the reading a search tuned to the "
        "paper's means, a calibration study and labelled so: it and what stands in the way "
        "of every reading are in calibration_study.md.")


def _scenario_folder_file(name: str) -> Path | None:
    """A file shipped beside the scenarios (the calibration study), if there is one."""
    path = default_scenario_path().parent / name
    return path if path.is_file() else None


def write_report(out: Path, loaded: LoadedScenario, t: dict[str, dict[str, Stat]], mode: str,
                 seed: int, runs: dict[str, Series], run_sources: dict[str, str],
                 sensitivity_rows: list[dict[str, Any]] | None, sensitivity_runs: int,
                 tables: dict[str, dict[str, dict[str, Stat]]] | None = None,
                 descriptions: dict[str, str] | None = None) -> Path:
    """Write the report's files; returns report.md's path.

    report.md, table1.md/.json, table1_vs_paper.md, figures/, sensitivity.md/.json and
    calibration_study.md.
    """
    out.mkdir(parents=True, exist_ok=True)
    table_md = table1_markdown(t, mode, seed)
    (out / "table1.md").write_text(table_md + "\n", encoding="utf-8")
    versus_md = table1_vs_paper_markdown(tables or {loaded.scenario.name: t}, mode, seed,
                                         descriptions)
    (out / "table1_vs_paper.md").write_text(versus_md + "\n", encoding="utf-8")
    (out / "table1.json").write_text(json.dumps(
        {"mode": mode, "seed": seed,
         "table": {c: {a: asdict(s) for a, s in cols.items()} for c, cols in t.items()}},
        indent=2), encoding="utf-8")
    figs = figures(runs, loaded, out / "figures")
    single = []
    for name, r in runs.items():
        err = np.abs(r.reference_rad - r.angles_rad[:, [0, 2]])
        th, ps = np.rad2deg(err.mean(axis=0))
        single.append(f"| {shown(name)} | {run_sources[name]} | {th:.4f} | {ps:.4f} |")
    parts = [f"# heli-sil report: scenario '{loaded.scenario.name}'", "", table_md, "",
             versus_md, "",
             "## The run behind the figures", "",
             "| controller | source | MAE θ (deg) | MAE ψ (deg) |", "|---|---|---|---|", *single,
             "", *[f"![{p.stem}](figures/{p.name})" for p in figs], ""]
    if sensitivity_rows is not None:
        sens_md = sensitivity_markdown(sensitivity_rows, sensitivity_runs)
        (out / "sensitivity.md").write_text(sens_md + "\n", encoding="utf-8")
        (out / "sensitivity.json").write_text(json.dumps(sensitivity_rows, indent=2),
                                              encoding="utf-8")
        parts += ["## Sensitivity to the open choices", "", sens_md, ""]
    study = _scenario_folder_file("paper_calibrated.md")
    if study is not None:  # its own file: 1,700 words that are not this report's reading
        (out / "calibration_study.md").write_text(study.read_text(encoding="utf-8").replace(
            "## Calibration study", "# The calibration study", 1), encoding="utf-8")
        parts += ["## The calibration study", "",
                  "Which readings of the open choices reproduce the paper's Table 1, using its "
                  "means (not the `paper` scenario): [calibration_study.md]"
                  "(calibration_study.md).", ""]
    parts += ["## Assumptions (the scenario's open choices and their reasons)", "",
              *[f"- `{k}`: {v}" for k, v in loaded.reasons.items()], ""]
    report = out / "report.md"
    report.write_text("\n".join(parts), encoding="utf-8")
    return report
