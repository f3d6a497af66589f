"""The calibration study's search space: the open choices, their ranges and why each is plausible.

A reading is one value per open choice, in three parts that the Monte Carlo evaluates apart:
the *plant* part (the reference's shape and every choice both controllers share: the noise's
meaning, friction, the Q order, the mass step's reading, where the circle starts), the PID's
own choices and the NNPD's own. A PID run depends only on the plant part and the PID's part,
an NNPD run only on the plant part and the NNPD's, so every pairing of a PID variant with an
NNPD variant under one plant part is a reading, evaluated at no extra cost.

The paper's Table 1 means are used here, and only here (with the search and its report).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from scipy.stats import qmc

from heli_core.config import flatten
from heli_core.scenario import LoadedScenario

# The paper's Table 1 means (degrees, 500 runs), given in issue 9; means only.
PAPER_TABLE1_MEANS: dict[str, tuple[float, float]] = {"pid": (2.6283, 0.5832),
                                                      "nnpd": (0.7428, 0.6149)}
MEANS_ORDER = (("pid", 0), ("pid", 1), ("nnpd", 0), ("nnpd", 1))  # theta, psi per controller
MEAN_NAMES = ("PID θ", "PID ψ", "NNPD θ", "NNPD ψ")

# the study's tables: per controller and plant part its variants; per (controller, plant part,
# shape, variant) the Monte Carlo's (means, stds) of one controller, or why it was refused
Variants = dict[str, list[list[dict[str, Any]]]]
Half = tuple[list[float], list[float]] | str
Halves = dict[tuple[str, int, int, int], Half]

# Continuous choices of the reference: (low, high, why this range is physically plausible).
CONTINUOUS: dict[str, tuple[float, float, str]] = {
    "reference.radius_pitch_deg": (2.0, 25.0, "the circle must stay between the elevation "
                                   "stops (-27.5, +36 deg) around level hover"),
    "reference.radius_yaw_deg": (2.0, 40.0, "travel has no stop; beyond 40 deg the roll the "
                                 "travel loop needs nears its stops"),
    "reference.period_s": (10.0, 120.0, "a lab trajectory: faster needs more than the "
                           "motors' authority; up to 120 s, three of the 40 s runs"),
    "reference.center_pitch_deg": (-10.0, 10.0, "around level hover, where the LQR is "
                                   "designed"),
    "reference.lead_in_s": (0.0, 10.0, "the blend from q_i onto the circle: none to a quarter "
                            "of the run"),
}
# Discrete choices both controllers share: the alternatives of each reading of the paper.
PLANT: dict[str, list[Any]] = {
    "disturbance.meaning": ["variance", "std"],
    "friction_scale": [0.0, 1.0, 3.0],  # times the scenario's viscous and Coulomb friction
    "lqr.q_state_order": [
        ["theta", "phi", "psi", "dtheta", "dphi", "dpsi", "int_theta", "int_psi"],
        ["phi", "theta", "psi", "dphi", "dtheta", "dpsi", "int_theta", "int_psi"]],
    "mass_step.interpretation": ["imbalance_fraction", "none", "body_mass_fraction"],
    "reference.start": ["blend", "at_start"],
}
RATE_CUTOFF_RAD_S = (10.0, 100.0)  # first-order cutoffs real rigs use (log-uniform)
QUANSER_FILTER = {"rate_estimate": "second_order", "derivative_cutoff_rad_s": 2 * math.pi * 20,
                  "derivative_damping": 0.9}
# Each controller's own discrete choices (the rate estimate is drawn apart: rate_variant).
PID: dict[str, list[Any]] = {"pid.feed_reference_rates": [True, False]}
NNPD: dict[str, list[Any]] = {
    "nnpd.gain_mapping": ["sum_difference", "without_trim", "per_motor", "closed_loop_poles"],
    "nnpd.initial_output_weight_scale": [0.0, 0.5],
    "nnpd.initial_input_weight_scale": [0.0, 0.5],
    "nnpd.nn_input": ["full", "errors"],
    "nnpd.input_units": ["radians", "degrees", "normalised"],
    "nnpd.integration": ["euler", "exact_linear"],
    "nnpd.robust_term": ["estimate_norm", "bound_only", "error_bound"],
}
# Why each alternative is a plausible reading of the paper (the shipped scenario's reasons).
PLAUSIBLE: dict[str, str] = {
    "disturbance.meaning": "N(0; 0.01) names the variance in the usual notation, the std in "
                           "MATLAB's normrnd(mu, sigma)",
    "friction_scale": "the paper bounds friction only (3.5 N m, above the whole authority)",
    "lqr.q_state_order": "the paper gives Q without its state order: Quanser's or its own q",
    "mass_step.interpretation": "'mass nominal variation of 17.8 %' names no mass",
    "reference.start": "the paper starts reference and plant at q_i and calls the path a "
                       "circle: either joined from q_i or through it",
    "reference": "the paper gives no size, period, centre or lead-in of its circle",
    "rate_estimate": "the paper feeds back angles only and names no rate estimate: "
                     "Quanser's lab filter, a first-order filter at a rig's cutoff "
                     "(10-100 rad/s), or the plain difference",
    "pid.feed_reference_rates": "a tracking LQR may feed the reference's rates or not",
    "nnpd.gain_mapping": "the paper says only that its PD design 'is based on a LQR "
                         "controller' (heli_core/design.py names the readings)",
    "nnpd.initial_output_weight_scale": "§3.3 takes W(0) = 0, but its Figure 5 shows 'large "
                                        "weights estimation errors' at the start",
    "nnpd.initial_input_weight_scale": "V(0) = 0 leaves every hidden unit alike; Lewis "
                                       "draws V(0) at random",
    "nnpd.nn_input": "Lewis's input, or the tracking errors only",
    "nnpd.input_units": "the paper gives its angles in degrees; its equations are unitless",
    "nnpd.integration": "the paper's MATLAB discretisation of (34)-(35) is not stated",
    "nnpd.robust_term": "||Z_tilde||_F of eq. (33) is unknown on line",
}


def rate_variant(prefix: str, rng: np.random.Generator) -> dict[str, Any]:
    """A rate estimate for controller ``prefix`` (pid/nnpd): each kind a third of the draws."""
    kind = int(rng.integers(3))
    if kind == 0:
        lo, hi = RATE_CUTOFF_RAD_S
        cutoff = float(math.exp(rng.uniform(math.log(lo), math.log(hi))))
        return {f"{prefix}.rate_estimate": "first_order",
                f"{prefix}.derivative_cutoff_rad_s": cutoff}
    if kind == 1:
        return {f"{prefix}.{k}": v for k, v in QUANSER_FILTER.items()}
    return {f"{prefix}.rate_estimate": "backward_difference"}


def controller_variant(controller: str, rng: np.random.Generator) -> dict[str, Any]:
    """One seeded draw of a controller's own choices (dotted scenario settings)."""
    space = PID if controller == "pid" else NNPD
    out = rate_variant(controller, rng)
    out.update({k: values[int(rng.integers(len(values)))] for k, values in space.items()})
    return out


def plant_overrides(base: LoadedScenario, plant: dict[str, Any], shape: dict[str, float]
                    ) -> dict[str, Any]:
    """The dotted scenario settings of a plant part (the friction scale applied to the base's)."""
    values: dict[str, Any] = {k: v for k, v in plant.items() if k != "friction_scale"}
    if "friction_scale" in plant:
        fr, scale = base.scenario.friction, float(plant["friction_scale"])
        values["friction.viscous_n_m_s_per_rad"] = [scale * v for v in fr.viscous_n_m_s_per_rad]
        values["friction.coulomb_n_m"] = [scale * v for v in fr.coulomb_n_m]
    values.update(shape)
    return values


def residuals(means: dict[str, list[float]]) -> list[float]:
    """Relative errors of the four means against the paper's (pid th, psi, nnpd th, psi)."""
    return [means[c][i] / PAPER_TABLE1_MEANS[c][i] - 1.0 for c, i in MEANS_ORDER]


def describe(values: dict[str, Any]) -> str:
    """A short text of dotted settings (the Q order by name)."""
    parts = []
    for k, v in values.items():
        if k == "lqr.q_state_order":
            v = "Quanser" if v[0] == "theta" else "[phi, theta, psi, ...]"
        elif isinstance(v, float):
            v = f"{v:.3g}"
        parts.append(f"{k.split('.', 1)[-1] if k.startswith('reference.') else k}={v}")
    return ", ".join(parts)


def one_at_a_time_alternatives(base: LoadedScenario) -> list[tuple[str, dict[str, Any]]]:
    """(label, overrides) of each single choice that differs from ``base`` (the `paper`)."""
    out: list[tuple[str, dict[str, Any]]] = []
    for key, values in {**PLANT, **PID, **NNPD}.items():
        for v in values:
            ov = plant_overrides(base, {key: v}, {})
            current = _current(base, ov)
            if ov != current:
                out.append((describe({key: v}), ov))
    for period in (40.0, 60.0, 120.0):
        if period != base.scenario.reference.period_s:
            out.append((f"period_s={period:g}", {"reference.period_s": period}))
    for c in ("pid", "nnpd"):
        for cutoff in (10.0, 20.0, 50.0, 100.0):
            out.append((f"{c} rate first_order {cutoff:g} rad/s",
                        {f"{c}.rate_estimate": "first_order",
                         f"{c}.derivative_cutoff_rad_s": cutoff}))
        out.append((f"{c} rate backward_difference",
                    {f"{c}.rate_estimate": "backward_difference"}))
        q = {f"{c}.{k}": v for k, v in QUANSER_FILTER.items()}
        if q != _current(base, q):
            out.append((f"{c} rate Quanser second_order", q))
    return out


def _current(base: LoadedScenario, overrides: dict[str, Any]) -> dict[str, Any]:
    """The scenario's values of the same settings."""
    flat = flatten(base.scenario)
    return {k: flat[k] for k in overrides}


def draw_shapes(n: int, rng: np.random.Generator) -> list[dict[str, float]]:
    """``n`` shapes spread over CONTINUOUS's box (a Latin hypercube)."""
    names = list(CONTINUOUS)
    unit = qmc.LatinHypercube(d=len(names), seed=rng).random(n)
    lo, hi = (np.array([CONTINUOUS[k][i] for k in names]) for i in (0, 1))
    return [dict(zip(names, (lo + u * (hi - lo)).tolist(), strict=True)) for u in unit]


def perturbed_shape(shape: dict[str, float], n: int, rng: np.random.Generator
                    ) -> list[dict[str, float]]:
    """``n`` shapes near ``shape`` (8 % of each range), inside the box."""
    return [{k: float(np.clip(v + rng.normal(scale=0.08 * (CONTINUOUS[k][1] - CONTINUOUS[k][0])),
                              CONTINUOUS[k][0], CONTINUOUS[k][1])) for k, v in shape.items()}
            for _ in range(n)]


def perturbed_variant(variant: dict[str, Any], rng: np.random.Generator) -> dict[str, Any]:
    """The variant with a first-order cutoff moved by a factor of about e^(+-0.3)."""
    out = dict(variant)
    for key, value in variant.items():
        if key.endswith("derivative_cutoff_rad_s") and out.get(
                key.replace("derivative_cutoff_rad_s", "rate_estimate")) == "first_order":
            lo, hi = RATE_CUTOFF_RAD_S
            out[key] = float(np.clip(value * math.exp(rng.normal(scale=0.3)), lo, hi))
    return out
