"""``identify --report DIR``: estimates against nominal, correlations, held-out figures.

Files: ``estimates.csv`` (nominal, step 1 with its 95 % interval, identified, or why not
identifiable), ``correlation.csv`` and ``correlation.png`` (of the bootstrap draws),
``holdout.png`` (measured angles and the nominal and identified sets' predictions over the
held-out bag's windows), ``residual_spectrum.png`` (Welch spectra of the prediction errors:
what is left by a right model is the disturbance's response, with no peak or low-frequency
excess that a missing term would leave), ``summary.json``.
"""

from __future__ import annotations

import csv
import json
from pathlib import Path
from typing import Any

import numpy as np
from scipy.signal import welch

from heli_core.identify.output_error import PREDICT_WINDOW_S
from heli_core.identify.regressor import PHYSICAL_NAMES
from heli_core.scenario import LoadedScenario
from heli_sil.evaluation.identification import SCALE_NOTE, Identification, holdout_predictions
from heli_sil.evaluation.identify_data import BagData, read_holdout

AXES = ("theta", "phi", "psi")


def _estimates(ident: Identification, path: Path) -> None:
    s1 = ident.step1
    with path.open("w", newline="", encoding="utf-8") as fh:
        w = csv.writer(fh)
        w.writerow(["parameter", "nominal", "step1", "low95", "high95", "identified",
                    "not_identifiable_because"])
        for k, name in enumerate(PHYSICAL_NAMES):
            ok = bool(s1.identifiable[k])
            w.writerow([name, ident.nominal_theta[k], s1.value[k] if ok else "",
                        s1.low[k] if ok else "", s1.high[k] if ok else "",
                        ident.theta[k] if ok else "", s1.why_not.get(name, "")])
        w.writerow(["(combination)", "", "", "", "", "", SCALE_NOTE])


def _correlation(ident: Identification, out: Path) -> None:
    import matplotlib
    matplotlib.use("Agg")  # files only, no display
    import matplotlib.pyplot as plt
    c = ident.step1.correlation
    with (out / "correlation.csv").open("w", newline="", encoding="utf-8") as fh:
        w = csv.writer(fh)
        w.writerow(["", *PHYSICAL_NAMES])
        for name, row in zip(PHYSICAL_NAMES, c, strict=True):
            w.writerow([name, *(f"{v:.4f}" for v in row)])
    fig, ax = plt.subplots(figsize=(7, 6))
    im = ax.imshow(c, vmin=-1, vmax=1, cmap="coolwarm")
    ax.set_xticks(range(len(PHYSICAL_NAMES)), PHYSICAL_NAMES, rotation=60, ha="right")
    ax.set_yticks(range(len(PHYSICAL_NAMES)), PHYSICAL_NAMES)
    fig.colorbar(im, ax=ax, label="correlation of the step 1 estimates (bootstrap)")
    fig.tight_layout()
    fig.savefig(out / "correlation.png", dpi=100)
    plt.close(fig)


def _holdout(ident: Identification, nominal: LoadedScenario, bag: Path, out: Path,
             data: BagData) -> dict[str, Any]:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    dt = nominal.scenario.sample_time_s
    w, predicted = holdout_predictions(ident, nominal, data)
    sets = predicted
    length = w.volts.shape[1]
    t = (np.arange(len(w.x0))[:, None] * length + np.arange(length + 1)[None, :]) * dt
    fig, axes = plt.subplots(3, 1, figsize=(11, 8), sharex=True)
    # each window from its measured start: one line per set, the windows apart by a NaN (a
    # line per window made the figure 13 s of a 60 s identification)
    t_gap = np.concatenate([t, np.full((len(t), 1), np.nan)], axis=1).ravel()
    for a, ax in enumerate(axes):
        ax.plot(t[:, 1:].ravel(), np.rad2deg(w.angles[:, 1:, a]).ravel(), "k.", ms=1,
                label="measured")
        for label, style in (("nominal", "r-"), ("identified", "b-")):
            p = np.rad2deg(predicted[label][:, :, a])
            ax.plot(t_gap, np.concatenate([p, np.full((len(p), 1), np.nan)], axis=1).ravel(),
                    style, lw=0.7, label=label)
        ax.set_ylabel(f"{AXES[a]} (deg)")
    axes[0].legend(loc="upper right")
    axes[-1].set_xlabel(f"time in the valid windows of {bag.name} (s)")
    fig.tight_layout()
    fig.savefig(out / "holdout.png", dpi=100)
    plt.close(fig)
    fig, axes = plt.subplots(1, 3, figsize=(12, 4))
    rms: dict[str, list[float]] = {}
    for label in sets:
        err = predicted[label][:, 1:] - w.angles[:, 1:]
        rms[label] = np.rad2deg(np.sqrt(np.mean(err**2, axis=(0, 1)))).tolist()
        for a, ax in enumerate(axes):
            f, pxx = welch(err[:, :, a].ravel(), fs=1.0 / dt, nperseg=min(length, 256))
            ax.loglog(f[1:], pxx[1:], label=label)
            ax.set_title(f"{AXES[a]} prediction error")
            ax.set_xlabel("Hz")
    axes[0].set_ylabel("PSD (rad^2/Hz)")
    axes[0].legend()
    fig.tight_layout()
    fig.savefig(out / "residual_spectrum.png", dpi=100)
    plt.close(fig)
    return {"holdout": str(bag), "window_s": PREDICT_WINDOW_S, "windows": len(w.x0),
            "rms_error_deg": rms}


def rig_summary(ident: Identification) -> dict[str, Any]:
    """The structure comparison, the verdict, the disturbance and the encoders as data."""
    out: dict[str, Any] = {"encoder_counts_per_rev": list(ident.encoder_counts)}
    if ident.disturbance_std_n_m is not None:
        out["disturbance_std_n_m"] = ident.disturbance_std_n_m.tolist()
    c = ident.comparison
    if c is not None:
        out["structures"] = [{
            "structure": f.structure.value, "q": f.q, "dof": f.dof, "p_value": f.p_value,
            "gmm_bic": f.criterion, "chosen": f is c.chosen,
            "actuator": {n: {"value": float(v), "low95": float(lo), "high95": float(hi)}
                         for n, v, lo, hi in zip(f.structure.free, f.eta, f.eta_low,
                                                 f.eta_high, strict=True)},
            "largest_moments": [{"what": w, "z": z} for w, z in f.worst[:5]]}
            for f in c.fits]
    if ident.verdict is not None:
        out["verdict"] = {"explains": ident.verdict.explains,
                          "sentence": ident.verdict.sentence()}
    return out


def write_report(ident: Identification, nominal: LoadedScenario, out: Path,
                 holdout: Path | None, holdout_data: BagData | None = None) -> Path:
    """Write the report files into ``out`` (created); returns ``out``.

    ``holdout_data``: the held-out bag when read already (``read_holdout``).
    """
    out.mkdir(parents=True, exist_ok=True)
    _estimates(ident, out / "estimates.csv")
    _correlation(ident, out)
    s1 = ident.step1
    summary: dict[str, Any] = {
        "bags": list(ident.bags), "condition_number": s1.condition,
        "samples": s1.n_samples, "blocks": s1.n_blocks,
        "dropped": ident.dropped, "not_identifiable": s1.why_not,
        "not_identifiable_combinations": list(ident.not_identifiable_combinations),
        "whiteness": {f"{lag:g} s": row.tolist()
                      for lag, row in zip(ident.whiteness_lags_s, ident.whiteness, strict=True)},
        "estimates": {n: {"nominal": float(ident.nominal_theta[k]),
                          "step1": float(s1.value[k]), "low95": float(s1.low[k]),
                          "high95": float(s1.high[k]), "identified": float(ident.theta[k]),
                          "identifiable": bool(s1.identifiable[k])}
                      for k, n in enumerate(PHYSICAL_NAMES)},
        "coverage": {c.path: {"missing": list(c.missing), "mass_step_s": c.mass_step_s}
                     for c in ident.coverage}}
    fit = ident.fit
    if fit is not None:  # where output error reached its box's edge, step 1's value was kept
        summary["output_error_at_edge"] = {
            n: {"reached": float(fit.reached[k]), "kept": float(ident.theta[k]),
                "low95": float(s1.low[k]), "high95": float(s1.high[k])}
            for k, n in enumerate(PHYSICAL_NAMES) if fit.at_edge[k]}
    if holdout is not None:
        data = holdout_data if holdout_data is not None else read_holdout(holdout, nominal)
        summary.update(_holdout(ident, nominal, holdout, out, data))
    summary.update(rig_summary(ident))
    (out / "summary.json").write_text(json.dumps(summary, indent=2))
    return out
