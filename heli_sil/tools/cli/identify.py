"""Identification subcommands: ``excite`` records the experiment, ``identify`` fits the rig.

``excite``: the PID tracks the excitation reference (heli_core/excitation.py) through the
graph, recorded like any run (``run`` with the ``excite`` scenario). ``identify``: the bags
to a parameter set (heli_sil.evaluation.identification), with a held-out bag's prediction check.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path
from typing import Any

from heli_sil.tools.cli.common import add_scenario_arg, domain_id, load, nonnegative_int
from heli_sil.tools.cli.graph import add_plant_cmd_arg, add_run_settings, cmd_run

# heli_core.identify.structure.Structure's values (importing it here would load SciPy for
# every command; tests/test_structure.py checks they agree)
STRUCTURES = ("paper", "lag", "dead_band", "lag+dead_band", "lag+curve", "lag+dead_band+curve")


def excite_scenario() -> Path:
    """The shipped identification experiment."""
    from heli_core.scenario import load_scenario  # defers Numba and SciPy
    return load_scenario("excite", check=False).path


def cmd_excite(args: argparse.Namespace) -> int:
    """``run --controller pid`` on the excitation scenario."""
    if args.scenario is None:
        args.scenario = excite_scenario()
    if args.bag is None:
        seed = "" if args.seed is None else f"_seed{args.seed}"
        args.bag = Path("bags") / f"{time.strftime('%Y%m%d-%H%M%S')}_excite{seed}"
    return cmd_run(args)


def _table(ident: Any, nominal: Any) -> list[str]:
    from heli_core.identify.regressor import PHYSICAL_NAMES  # defers Numba
    s1 = ident.step1
    lines = [f"{'parameter':<26} {'nominal':>10} {'step 1':>10} {'95 % interval':>24} "
             f"{'identified':>10}"]
    for k, name in enumerate(PHYSICAL_NAMES):
        if not s1.identifiable[k]:
            lines.append(f"{name:<26} {ident.nominal_theta[k]:>10.5g} not identifiable: "
                         f"{s1.why_not[name]}")
            continue
        interval = f"[{s1.low[k]:.5g}, {s1.high[k]:.5g}]"
        lines.append(f"{name:<26} {ident.nominal_theta[k]:>10.5g} {s1.value[k]:>10.5g} "
                     f"{interval:>24} {ident.theta[k]:>10.5g}")
    return lines


def coverage_lines(coverages: list[Any]) -> list[str]:
    """A warning per bag that lacks part of the excitation experiment or holds a mass step."""
    lines = []
    for c in coverages:
        if c.missing:
            lines.append(f"warning: {c.path}: not the whole excitation experiment, the fit "
                         f"rests on less than it was designed for (missing: "
                         f"{', '.join(c.missing)})")
        if c.mass_step_s is not None:
            lines.append(f"warning: {c.path}: a mass step inside the fitted samples (run info: "
                         f"{c.mass_step}): the fit mixes two rigs, before and after it")
    return lines


def fit_warning_lines(ident: Any, rules: list[Any]) -> list[str]:
    """A warning per estimate output error left at its edge, per scenario rule broken."""
    from heli_core.identify.regressor import PHYSICAL_NAMES  # defers Numba
    lines = []
    fit, s1 = ident.fit, ident.step1
    for k in [k for k, edge in enumerate(fit.at_edge) if edge] if fit is not None else []:
        lines.append(f"warning: output error took {PHYSICAL_NAMES[k]} to {fit.reached[k]:.5g}, "
                     f"at the edge of its interval [{s1.low[k]:.5g}, {s1.high[k]:.5g}]: "
                     f"step 1's {s1.value[k]:.5g} kept (heli_core.identify.output_error)")
    for w in rules:
        lines.append(f"warning: with scenario {w.scenario}, the identified set breaks the rule "
                     f"'{w.rule}': {w.found}")
    return lines


def _holdout_lines(ident: Any, nominal: Any, holdout: Path, data: Any) -> list[str]:
    import numpy as np  # the ROS commands start without NumPy (cli.common)

    # defers Numba and SciPy
    from heli_core.identify.output_error import PREDICT_WINDOW_S
    from heli_sil.evaluation.identification import holdout_predictions
    w, predicted = holdout_predictions(ident, nominal, data)
    lines = []
    for label, angles in predicted.items():
        err = angles[:, 1:] - w.angles[:, 1:]
        rms = np.rad2deg(np.sqrt(np.mean(err**2, axis=(0, 1))))
        lines.append(f"held-out {holdout}: {label} set, angle RMS error [theta, phi, psi] "
                     f"{rms.round(4).tolist()} deg over {len(w.x0)} windows of "
                     f"{PREDICT_WINDOW_S:g} s")
    return lines


def structure_lines(ident: Any) -> list[str]:
    """The candidate actuators' comparison, the verdict, the disturbance and the encoders."""
    lines = []
    if ident.comparison is not None:
        lines.append("the motors' structure (heli_core.identify.gmm: Hansen's test, GMM-BIC):")
        lines += ["  " + line for line in ident.comparison.table()]
    if ident.verdict is not None:
        lines.append(("verdict: " if ident.verdict.explains else "warning: verdict: ")
                     + ident.verdict.sentence())
    if ident.disturbance_std_n_m is not None:
        lines.append("disturbance (std per sample) [theta, phi, psi] "
                     f"{[round(float(v), 4) for v in ident.disturbance_std_n_m]} N m")
    counts = ident.encoder_counts
    lines.append("encoders: " + (f"{list(counts)} counts/rev [theta, phi, psi]" if any(counts)
                                 else "the angles are not quantised (read exactly)"))
    return lines


def cmd_identify(args: argparse.Namespace) -> int:
    """Identify the rig of the bags; write its parameter set; check it on a held-out bag."""
    import numpy as np  # the ROS commands start without NumPy (cli.common)

    # defers Numba, SciPy and mcap
    from heli_core.identify.output_error import WINDOW_S
    from heli_sil.evaluation.identification import (
        SCALE_NOTE,
        check_rules,
        identify,
        parameter_set_yaml,
    )
    from heli_sil.evaluation.identify_data import coverage, read_bag, read_holdout

    nominal = load(args)
    start = time.perf_counter()
    # the held-out bag is read and checked before anything is fitted or written
    held = None if args.holdout is None else read_holdout(args.holdout, nominal)
    bags = [read_bag(b, nominal) for b in args.bags]
    for data in bags:
        for text in data.dropped:
            print(f"{data.path}: dropped: {text}")
    dt = nominal.scenario.sample_time_s
    for line in coverage_lines([coverage(data, dt) for data in bags]):
        print(line)  # before the fit: they may explain why it fails
    from heli_core.identify.structure import Structure  # defers SciPy
    ident = identify([str(b) for b in args.bags], nominal, seed=args.seed,
                     output_error=not args.no_output_error, bags=bags,
                     structure=None if args.structure == "choose" else Structure(args.structure))
    s1 = ident.step1
    print(f"step 1 (IV least squares): {s1.n_samples} samples in {s1.n_blocks} blocks; "
          f"condition number {s1.condition:.1f}")
    print("\n".join(_table(ident, nominal)))
    print(f"not identifiable, only in combination: {SCALE_NOTE}")
    band = 2.0 / np.sqrt(s1.n_samples)
    for lag, row in zip(ident.whiteness_lags_s, ident.whiteness, strict=True):
        print(f"whiteness: autocorrelation of the equation error at {lag:g} s [theta, phi, "
              f"psi] {row.round(3).tolist()} (white-noise band +-{band:.3f})")
    if ident.fit is not None:
        before, after = ident.fit.rms_before_deg, ident.fit.rms_after_deg
        print(f"step 2 (output error, {WINDOW_S:g} s windows): angle RMS [theta, phi, psi] "
              f"{before.round(4).tolist()} -> {after.round(4).tolist()} deg "
              f"({ident.fit.nfev} simulations)")
    print("\n".join(structure_lines(ident)))
    rules = check_rules(ident, nominal)  # refuses an unphysical set; the scenario's rules
    for line in fit_warning_lines(ident, rules):
        print(line)
    if args.out is not None:
        args.out.write_text(parameter_set_yaml(ident, nominal, args.out.stem))
        from heli_core.params import load_parameter_set  # defers NumPy
        load_parameter_set(args.out)  # the load-time rules, as every user of it will load it
        print(f"wrote {args.out}")
    if held is not None:
        print("\n".join(_holdout_lines(ident, nominal, args.holdout, held)))
    if args.report is not None:
        from heli_sil.evaluation.identify_report import write_report  # defers matplotlib
        print(f"report: {write_report(ident, nominal, args.report, args.holdout, held)}")
    print(f"identification took {time.perf_counter() - start:.1f} s wall", file=sys.stderr)
    return 0


def add_parsers(sub: Any) -> None:
    """Register excite and identify."""
    exc = sub.add_parser("excite", help="record the identification experiment through the "
                         "graph (the PID tracking heli_core/excitation.py)")
    add_run_settings(exc)
    exc.add_argument("--bag", type=Path, default=None, metavar="DIR",
                     help="bag directory to create (default: bags/<time>_excite_seed<N>)")
    exc.add_argument("--domain-id", type=domain_id, default=None, metavar="N")
    add_plant_cmd_arg(exc)
    exc.set_defaults(func=cmd_excite, controller="pid", controller_cmd=None, swap_at=None,
                     swap_to=None, standby=None, foxglove=None, netns=False,
                     remote_controller=False)
    idf = sub.add_parser("identify", help="identify the rig's parameters from its bags")
    idf.add_argument("bags", nargs="+", type=Path, metavar="BAG")
    idf.add_argument("--out", type=Path, default=None, metavar="FILE",
                     help="write the identified parameter set (YAML, heli_core/data/params "
                          "format)")
    idf.add_argument("--holdout", type=Path, default=None, metavar="BAG",
                     help="a bag left out of the fit: the nominal and identified sets' "
                          "prediction errors on it")
    idf.add_argument("--report", type=Path, default=None, metavar="DIR",
                     help="write the report (tables, correlation, figures) to DIR")
    idf.add_argument("--seed", type=nonnegative_int, default=0,
                     help="seed of the bootstrap (default 0)")
    idf.add_argument("--structure", default="choose", choices=["choose", *STRUCTURES],
                     help="the motors' structure to fit: choose (default: the one the data "
                          "support, by Hansen's test and GMM-BIC) or one of them")
    idf.add_argument("--no-output-error", action="store_true",
                     help="step 1 only (no output-error refinement)")
    add_scenario_arg(idf)
    idf.set_defaults(func=cmd_identify)
