"""From a rig's bags to its parameter set: step 1 (IV least squares), step 2 (output error).

What is estimated: theta = [m_h, Kf, viscous (3), Coulomb (3)]; the anchor (lengths, the
counterweight's mass, g, the stops) is the nominal set's, since angles and volts give only
ratios (heli_core.identify.regressor). The result is written as a parameter set in the
project's format (``heli_core/data/params/*.yaml``) with the identified friction; the
load-time physical rules are applied to it before it is written.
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
from heli_core.model import Friction
from heli_core.params import MEASURED, HeliParams
from heli_core.scenario import LoadedScenario
from heli_sil.evaluation.identify_data import (
    Regression,
    concatenate,
    read_bag,
    regression,
    windows,
)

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

    Compared: m_h and Kf, the two every excitation bag determines to a few per cent.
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
             n_boot: int = 400, output_error: bool = True) -> Identification:
    """Identify the rig of ``bag_paths`` (its anchor and controller: ``nominal``'s)."""
    bags = [read_bag(b, nominal) for b in bag_paths]
    pmap = PhysicalMap(nominal.parameters.params)
    regs = [regression([b], nominal, pmap, est.BLOCK_S) for b in bags]
    if len(regs) > 1:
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
    base = Identification(tuple(bag_paths), step1, theta, None, nominal_theta,
                          {b.path: b.dropped for b in bags}, pmap, vs, (SCALE_NOTE,), acf,
                          lags * dt)
    bad = [n for n, ok in zip(PHYSICAL_NAMES[:2], step1.identifiable[:2], strict=True) if not ok]
    if bad:
        raise est.NotIdentifiable("not identifiable from these bags: " + "; ".join(
            f"{n}: {step1.why_not[n]}" for n in bad))
    if not output_error:
        return base
    cfg = nominal.plant_config()
    w = [windows(b, dt, oe.WINDOW_S) for b in bags]
    win = oe.Windows(*(np.concatenate([getattr(x, f) for x in w]) for f in ("x0", "volts",
                                                                             "angles")))
    free = step1.identifiable & (np.arange(len(theta)) >= 2)  # the friction (docstring)
    fit = oe.fit(cfg, win, theta, free, base.model, step1.low, step1.high)
    return replace(base, theta=fit.theta, fit=fit)


def check_rules(ident: Identification, nominal: LoadedScenario) -> None:
    """The load-time physical rules on the identified set; a broken one names the estimate."""
    params, friction = ident.model()
    problem = params.rest_problem()
    if problem is not None:
        raise ConfigError(f"identified set refused (rule: rests on its table at 0 V): "
                          f"{problem}; caused by the estimate body_mass_kg = "
                          f"{params.body_mass_kg:.5g} kg (with Kf = "
                          f"{params.thrust_per_volt_n_per_v:.5g} N/V)")
    loaded = replace(nominal, parameters=replace(nominal.parameters, params=params),
                     scenario=replace(nominal.scenario, friction=friction))
    for rule, ok, text in loaded.consistency():
        if not ok and rule in ("rests on its table at 0 V", "hover inside the saturation margin"):
            raise ConfigError(f"identified set refused (rule: {rule}): {text}; caused by the "
                              f"estimates body_mass_kg = {params.body_mass_kg:.5g} kg, "
                              f"thrust_per_volt_n_per_v = {params.thrust_per_volt_n_per_v:.5g}"
                              f" N/V, coulomb_theta = {friction.coulomb_n_m[0]:.4g} N m")


def parameter_set_yaml(ident: Identification, nominal: LoadedScenario, name: str) -> str:
    """The identified set as a parameter-set file (heli_core/data/params format)."""
    params, friction = ident.model()
    today = dt.date.today().isoformat()
    bags = ", ".join(Path(b).name for b in ident.bags)
    src = f"identified from {bags}, {today}"
    nominal_sources = nominal.parameters.sources
    s1 = ident.step1
    values: dict[str, object] = {}
    for key in MEASURED + ("gravity_m_s2",):
        value = getattr(params, key)
        if key in PHYSICAL_NAMES:
            k = PHYSICAL_NAMES.index(key)
            values[key] = {"value": float(value), "source": (
                f"{src}; 95 % interval [{s1.low[k]:.6g}, {s1.high[k]:.6g}] (step 1, bootstrap "
                f"over {s1.n_blocks} blocks), refined by output error")}
        else:
            values[key] = {"value": float(value), "source": "anchor, kept from the nominal "
                           f"set {nominal.parameters.name}: "
                           + nominal_sources.get(f"values.{key}", "nominal")}
    fr: dict[str, object] = {}
    for field_name, offset in (("viscous_n_m_s_per_rad", 0), ("coulomb_n_m", 3)):
        parts, notes = [], []
        for axis in range(3):
            k = 2 + offset + axis
            parts.append(float(ident.theta[k]))
            label = FRICTION_NAMES[offset + axis]
            notes.append(f"{label}: [{s1.low[k]:.4g}, {s1.high[k]:.4g}]" if s1.identifiable[k]
                         else f"{label}: not identifiable ({s1.why_not[PHYSICAL_NAMES[k]]}), "
                         "nominal value kept")
        fr[field_name] = {"value": parts, "source": f"{src}; 95 % intervals " + "; ".join(notes)}
    fr["coulomb_velocity_scale_rad_s"] = {
        "value": friction.coulomb_velocity_scale_rad_s, "source": "the nominal scenario's"}
    doc = {"name": name, "description": (
        f"Identified from {bags} on {today} by heli-sil identify (issue 25): body mass, Kf and "
        f"friction; lengths, counterweight mass and stops kept from {nominal.parameters.name}. "
        f"Not identifiable from angles and volts: {SCALE_NOTE}."),
        "values": values, "friction": fr}
    return yaml.safe_dump(doc, sort_keys=False, width=1000)
