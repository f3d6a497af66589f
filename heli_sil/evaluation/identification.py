"""From a rig's bags to its parameter set: step 1 (IV least squares), step 2 (output error).

What is estimated: theta = [m_h, Kf, viscous (3), Coulomb (3)]; the anchor (lengths, the
counterweight's mass, g, the stops) is the nominal set's, since angles and volts give only
ratios (heli_core.identify.regressor). The result is written as a parameter set in the
project's format (``heli_core/data/params/*.yaml``) with the identified friction, whenever
its estimates are physical (``check_rules``: positive m_h and Kf, a rig resting on its table
by its own weight, a hover below the saturation); the scenario's rules it breaks are returned
as warnings, not refusals: the set describes the rig, whether or not a scenario suits it.
"""

from __future__ import annotations

import datetime as dt
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
import yaml
from numpy.typing import NDArray

from heli_core.config import ConfigError
from heli_core.identify import estimate as est
from heli_core.identify import output_error as oe
from heli_core.identify.regressor import FRICTION_NAMES, PHYSICAL_NAMES, PhysicalMap
from heli_core.identify.structure import Structure
from heli_core.model import Friction
from heli_core.params import IDEAL_ACTUATOR, MEASURED, HeliParams, RigActuator
from heli_core.scenario import LoadedScenario
from heli_sil.evaluation.identify_data import (
    BagData,
    Coverage,
    Regression,
    concatenate,
    coverage,
    instrument_run,
    read_bag,
    regression,
    windows,
)
from heli_sil.evaluation.identify_rig import (
    Verdict,
    disturbance_levels,
    encoder_counts,
    verdict_of,
)
from heli_sil.evaluation.identify_structures import Comparison, compare, problem_of

Array = NDArray[np.float64]


@dataclass(frozen=True)
class Identification:
    """Everything ``identify`` found."""

    bags: tuple[str, ...]
    step1: est.Estimate
    theta: Array  # after step 2; non-identifiable entries keep the nominal value
    fit: oe.OutputErrorFit | None
    nominal_theta: Array
    dropped: dict[str, list[str]]
    pmap: PhysicalMap
    coulomb_velocity_scale_rad_s: float
    not_identifiable_combinations: tuple[str, ...]
    whiteness: Array  # (lags, 3) autocorrelation of step 1's equation error
    whiteness_lags_s: Array
    coverage: tuple[Coverage, ...] = ()  # per bag: what of the excitation experiment it holds
    comparison: Comparison | None = None  # the candidate actuators (None: not compared)
    actuator: RigActuator = IDEAL_ACTUATOR  # the structure written
    verdict: Verdict | None = None  # does the written structure explain the data
    disturbance_std_n_m: Array | None = None  # (3,) the rig's disturbance per axis
    encoder_counts: tuple[float, float, float] = (0.0, 0.0, 0.0)  # read off the bags

    def model(self, theta: Array | None = None) -> tuple[HeliParams, Friction]:
        """The parameter set and friction of ``theta`` (the identified one by default)."""
        t = self.theta if theta is None else theta
        return (self.pmap.params_of(t),
                self.pmap.friction_of(t, self.coulomb_velocity_scale_rad_s))


SCALE_NOTE = ("the overall scale of the masses, Kf and the friction (angles and volts give "
              "only their ratios: twice the masses with twice the thrust fly alike); fixed by "
              "the anchor: the lengths La, Lw, Lh and the counterweight mass m_w of the nominal "
              "set")


def _check_one_rig(paths: list[str], regs: list[Regression], seed: int) -> None:
    """Refuse bags of different rigs: per-bag estimates whose intervals do not meet.

    Compared: m_h and Kf, the two every excitation bag determines to a few per cent, each
    bag's with the motors fitted (a missing dead band or curve biases Kf by the bag's own
    hover voltage: two bags of one rig at other voltages would differ under the paper's
    motors). With the paper's motors asked for, before anything is fitted.
    """
    rows = []
    for path, reg in zip(paths, regs, strict=True):
        try:
            rows.append((path, _step1(reg, seed, 100)))
        except est.NotIdentifiable:
            continue
    for k, name in enumerate(PHYSICAL_NAMES[:2]):
        for (pa, a), (pb, b) in zip(rows, rows[1:], strict=False):
            if a.high[k] < b.low[k] or b.high[k] < a.low[k]:
                raise ConfigError(
                    f"the bags are not of one rig: {name} is {a.value[k]:.5g} "
                    f"[{a.low[k]:.5g}, {a.high[k]:.5g}] from {pa} and {b.value[k]:.5g} "
                    f"[{b.low[k]:.5g}, {b.high[k]:.5g}] from {pb}; identify each rig's bags "
                    "on their own")


def _step1(reg: Regression, seed: int, n_boot: int) -> est.Estimate:
    if len(reg.y) == 0:
        raise est.NotIdentifiable("nothing is identifiable: no valid sample (the body did "
                                  "not leave its stops, or every sample was dropped); none "
                                  "of " + ", ".join(PHYSICAL_NAMES) + " can be estimated")
    first = est.make_blocks(reg.x, reg.y, reg.z, reg.block, np.ones(3))
    theta = est.solve(first.zx.sum(axis=0), first.zy.sum(axis=0))
    sigma = np.std(reg.y - reg.x @ theta, axis=0)
    blocks = est.make_blocks(reg.x, reg.y, reg.z, reg.block, 1.0 / np.maximum(sigma, 1e-12))
    return est.estimate(blocks, PHYSICAL_NAMES, n_boot, seed)


def identify(bag_paths: list[str], nominal: LoadedScenario, seed: int = 0,
             n_boot: int = 400, output_error: bool = True,
             bags: list[BagData] | None = None,
             structure: Structure | None = None) -> Identification:
    """Identify the rig of ``bag_paths`` (its anchor and controller: ``nominal``'s).

    ``bags``: the bags already read (``read_bag``, in the order of ``bag_paths``).
    ``structure``: the actuator to fit; None compares every candidate and fits the one the
    data support (heli_core.identify.gmm).
    """
    bags = [read_bag(b, nominal) for b in bag_paths] if bags is None else bags
    pmap = PhysicalMap(nominal.parameters.params)
    runs = [instrument_run(b, nominal) for b in bags]  # once: every candidate's instrument
    def per_bag(act: RigActuator) -> list[Regression]:
        return [regression([b], nominal, pmap, est.BLOCK_S, act, [r])
                for b, r in zip(bags, runs, strict=True)]

    # the paper's motors asked for: two rigs' bags are refused before anything is fitted
    early = len(bags) > 1 and structure is Structure.PAPER
    if early:
        _check_one_rig(bag_paths, per_bag(IDEAL_ACTUATOR), seed)
    problem = problem_of(bags, nominal, pmap, runs)
    comparison = None
    if problem.segments:
        comparison = compare(problem, tuple(Structure) if structure is None else
                             (Structure.PAPER, structure) if structure is not Structure.PAPER
                             else (Structure.PAPER,))
        if structure is not None:  # the structure asked for, compared with the paper's
            chosen = next(f for f in comparison.fits if f.structure is structure)
            comparison = replace(comparison, chosen=chosen)
    act = comparison.chosen.actuator if comparison is not None else IDEAL_ACTUATOR
    regs = per_bag(act)
    if len(regs) > 1 and not early:  # with the motors the data chose
        _check_one_rig(bag_paths, regs, seed)
    reg = concatenate(regs)
    step1 = _step1(reg, seed, n_boot)
    vs = nominal.scenario.friction.coulomb_velocity_scale_rad_s
    nominal_theta = pmap.theta_of(nominal.parameters.params, nominal.scenario.friction)
    theta = np.where(step1.identifiable, step1.value, nominal_theta)
    dt = nominal.scenario.sample_time_s
    # beyond the smoother's 0.25 s window, inside a block
    lags = np.round(np.array([0.5, 1.0, 1.5]) / dt)
    acf = est.residual_autocorrelation(reg.y - reg.x @ step1.value, reg.block,
                                       lags.astype(np.int64))
    bad = [n for n, ok in zip(PHYSICAL_NAMES[:2], step1.identifiable[:2], strict=True) if not ok]
    if bad:
        raise est.NotIdentifiable("not identifiable from these bags: " + "; ".join(
            f"{n}: {step1.why_not[n]}" for n in bad))
    levels, counts = None, encoder_counts(bags)
    if theta[0] > 0 and theta[1] > 0:  # an unphysical estimate is refused by check_rules
        # what the written set leaves: a weak term's free estimate is the instruments' noise
        levels = disturbance_levels(reg.y - reg.x @ theta, pmap.params_of(theta),
                                    counts, dt)
    base = Identification(tuple(bag_paths), step1, theta, None, nominal_theta,
                          {b.path: b.dropped for b in bags}, pmap, vs, (SCALE_NOTE,), acf,
                          lags * dt, tuple(coverage(b, dt) for b in bags), comparison, act,
                          None if comparison is None else verdict_of(comparison),
                          levels, counts)
    if not output_error:
        return base
    cfg = replace(nominal.plant_config(), actuator=act)
    w = [windows(b, dt, oe.WINDOW_S, act) for b in bags]
    win = oe.Windows(*(np.concatenate([getattr(x, f) for x in w]) for f in ("x0", "volts",
                                                                             "angles",
                                                                             "thrust0")))
    free = step1.identifiable & (np.arange(len(theta)) >= 2)  # the friction (docstring)
    fit = oe.fit(cfg, win, theta, free, base.model, step1.low, step1.high)
    return replace(base, theta=fit.theta, fit=fit)


def holdout_predictions(ident: Identification, nominal: LoadedScenario, data: BagData
                        ) -> tuple[oe.Windows, dict[str, Array]]:
    """A held-out bag's 1 s windows and each set's prediction of them (nominal, identified).

    The identified set's motors start each window where the bag's commands left them.
    """
    w = windows(data, nominal.scenario.sample_time_s, oe.PREDICT_WINDOW_S, ident.actuator)
    cfg = nominal.plant_config()
    return w, {"nominal": oe.simulate_windows(cfg, nominal.parameters.params,
                                              nominal.scenario.friction, w),
               "identified": oe.simulate_windows(replace(cfg, actuator=ident.actuator),
                                                 *ident.model(), w)}


@dataclass(frozen=True)
class RuleWarning:
    """A rule of the scenario the identified set breaks (the set is written all the same)."""

    scenario: str
    rule: str
    found: str


def check_rules(ident: Identification, nominal: LoadedScenario) -> list[RuleWarning]:
    """Refuse an unphysical set (ConfigError, naming the estimates); the scenario's broken rules.

    Unphysical: a non-positive m_h or Kf, a rig that does not rest on its table by its own
    weight (counterweight-heavy), or one that hovers at or beyond the saturation voltage (it
    cannot fly). Every other rule is the scenario's (the 80 % hover margin, the authority to
    track its reference, its disturbance on the table): broken, it is returned, not refused.
    """
    m_h, kf = float(ident.theta[0]), float(ident.theta[1])
    estimates = f"body_mass_kg = {m_h:.5g} kg, thrust_per_volt_n_per_v = {kf:.5g} N/V"
    if not (m_h > 0.0 and kf > 0.0):
        raise ConfigError(f"identified set refused (not physical): {estimates}")
    params, friction = ident.model()
    problem = params.rest_problem()
    if problem is not None:
        raise ConfigError(f"identified set refused (rule: rests on its table at 0 V): "
                          f"{problem}; caused by the estimate body_mass_kg = "
                          f"{params.body_mass_kg:.5g} kg (with Kf = "
                          f"{params.thrust_per_volt_n_per_v:.5g} N/V)")
    loaded = replace(nominal, parameters=replace(nominal.parameters, params=params,
                                                 actuator=ident.actuator),
                     scenario=replace(nominal.scenario, friction=friction))
    hover, saturation = loaded.hover_volts()[0], nominal.scenario.saturation_volts
    if hover >= saturation:
        raise ConfigError(f"identified set refused (it cannot hover): hover voltage per motor "
                          f"{hover:+.2f} V, at or beyond the {saturation:g} V saturation; "
                          f"caused by the estimates {estimates}")
    return [RuleWarning(nominal.scenario.name, rule, text)
            for rule, ok, text in loaded.consistency() if not ok]


def _source(ident: Identification, k: int) -> str:
    """What happened to estimate k: step 1's value, output error's move, or nominal kept."""
    s1, fit, name = ident.step1, ident.fit, PHYSICAL_NAMES[k]
    if not s1.identifiable[k]:
        return f"not identifiable ({s1.why_not[name]}): nominal value kept"
    text = (f"step 1 IV estimate {s1.value[k]:.6g}, 95 % interval [{s1.low[k]:.6g}, "
            f"{s1.high[k]:.6g}] (bootstrap over {s1.n_blocks} blocks)")
    if fit is None:
        return f"{text}; output error not run"
    if not fit.free[k]:
        return f"{text}; kept by output error (it moves the friction only)"
    if fit.at_edge[k]:
        return (f"{text}; output error reached {fit.reached[k]:.6g} at its interval's edge: "
                "step 1's value kept")
    return f"{text}; output error moved it from {s1.value[k]:.6g} to {fit.theta[k]:.6g}"


def parameter_set_yaml(ident: Identification, nominal: LoadedScenario, name: str) -> str:
    """The identified set as a parameter-set file (heli_core/data/params format)."""
    params, friction = ident.model()
    today = dt.date.today().isoformat()
    bags = ", ".join(Path(b).name for b in ident.bags)
    src = f"identified from {bags}, {today}"
    nominal_sources = nominal.parameters.sources
    values: dict[str, object] = {}
    for key in MEASURED + ("gravity_m_s2",):
        value = getattr(params, key)
        if key in PHYSICAL_NAMES:
            values[key] = {"value": float(value),
                           "source": f"{src}; {_source(ident, PHYSICAL_NAMES.index(key))}"}
        else:
            values[key] = {"value": float(value), "source": "anchor, kept from the nominal "
                           f"set {nominal.parameters.name}: "
                           + nominal_sources.get(f"values.{key}", "nominal")}
    fr: dict[str, object] = {}
    for field_name, offset in (("viscous_n_m_s_per_rad", 0), ("coulomb_n_m", 3)):
        parts = [float(ident.theta[2 + offset + axis]) for axis in range(3)]
        notes = [f"{FRICTION_NAMES[offset + axis]}: {_source(ident, 2 + offset + axis)}"
                 for axis in range(3)]
        fr[field_name] = {"value": parts, "source": f"{src}; " + "; ".join(notes)}
    fr["coulomb_velocity_scale_rad_s"] = {
        "value": friction.coulomb_velocity_scale_rad_s, "source": "the nominal scenario's"}
    doc = {"name": name, "description": (
        f"Identified from {bags} on {today} by heli-sil identify (issues 25, 32): body mass, "
        f"Kf, friction, the motors' structure ({_structure_name(ident)}), the disturbance "
        f"and the encoders; lengths, counterweight mass and stops kept from "
        f"{nominal.parameters.name}. Not identifiable from angles and volts: {SCALE_NOTE}."),
        "values": values, "friction": fr, **rig_sections(ident, src)}
    return yaml.safe_dump(doc, sort_keys=False, width=1000)


def _structure_name(ident: Identification) -> str:
    c = ident.comparison
    return "not compared" if c is None else c.chosen.structure.value


def rig_sections(ident: Identification, src: str) -> dict[str, object]:
    """The set's actuator, disturbance and encoders sections, each value with its source."""
    out: dict[str, object] = {}
    c = ident.comparison
    if c is not None and c.chosen.structure.free:
        f = c.chosen
        verdict = "" if ident.verdict is None else f"; verdict: {ident.verdict.sentence()}"
        table = "; ".join(f"{g.structure.value}: Q {g.q:.1f} (p {g.p_value:.2g}), GMM-BIC "
                          f"{g.criterion:.1f}" for g in c.fits)
        out["actuator"] = {name: {"value": float(v), "source": (
            f"{src}; structure '{f.structure.value}' chosen by the least GMM-BIC of the "
            f"candidates ({table}); 95 % interval [{lo:.4g}, {hi:.4g}] (GMM){verdict}")}
            for name, v, lo, hi in zip(f.structure.free, f.eta, f.eta_low, f.eta_high,
                                       strict=True)}
    if ident.disturbance_std_n_m is not None:
        out["disturbance"] = {"std_n_m": {
            "value": [float(v) for v in ident.disturbance_std_n_m],
            "source": f"{src}; step 1's equation error per axis [theta, phi, psi] through the "
                      "regression's filters, the encoders' quantisation taken off "
                      "(heli_sil.evaluation.identify_rig); drawn by a scenario with "
                      "disturbance.source: rig"}}
    if any(ident.encoder_counts):
        out["encoders"] = {"counts_per_rev": {
            "value": [float(v) for v in ident.encoder_counts],
            "source": f"{src}; the lattice of the recorded angles (0: not quantised)"}}
    return out
