"""Whether the disturbance lifts the resting body off its table: a scenario's load-time rule.

At 0 V a body-heavy rig lies on its table (the lower elevation stop) under its weight torque
G0 cos(theta_rest). A draw of tau_d above that torque pushes it up for one 10 ms sample: it
lifts by micro-radians and falls back (the table is a stop with inelastic impacts,
heli_core.stops). A rig on which that happens still rests on its table, so the rule is not
"bound below the weight torque" but what it claims: the rule holds at once when the
elevation's bound (bound_sigmas x std x its axis weight, a rig's own disturbance weighing each
axis) is below the weight torque (no draw can lift the body); otherwise the
plant decides it: ``LIFT_WINDOW_S`` at 0 V from resting on the table, and the rule holds iff
the largest lift stays below one elevation encoder count. A broken rule names its remedy: the
largest disturbance this rig carries with no draw beyond the weight torque, as the
``--param disturbance.value=<x>`` that applies it.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from heli_core.model import Rig
from heli_core.plant import Plant, PlantConfig
from heli_core.seeding import rng_streams
from heli_core.settings import DisturbanceMeaning, DisturbanceSettings, DisturbanceSource

# 20 s at 0 V from the table, the draws of the scenario's seed: 2000 draws per axis, so a
# draw beyond the weight torque that comes once in a few hundred samples comes several times,
# with the runs of them that lift the body most; paid at load only when the bound reaches the
# weight torque (0.1-0.2 s on the shared 2-core machine, Numba compiled)
LIFT_WINDOW_S = 20.0
# one elevation encoder count (Quanser states 4096 counts/rev, tests/rig_driver.py): a lift
# the rig's own encoder cannot see has not lifted the body off its table
ELEVATION_COUNT_RAD = 2.0 * math.pi / 4096


def weight_torque_on_table_n_m(cfg: PlantConfig) -> float:
    """G0 cos(theta_rest): the torque holding the resting body on its table (before a step)."""
    return float(Rig.from_params(cfg.params).gravity_moment_n_m
                 * math.cos(cfg.params.stops_rad[0][0]))


def table_lift_rad(cfg: PlantConfig, seed: int, duration_s: float = LIFT_WINDOW_S) -> float:
    """The largest elevation above the table over ``duration_s`` at 0 V from resting on it.

    The plant of ``cfg`` (its disturbance, mass step, friction and stops), its tau_d drawn
    from the plant's stream of ``seed`` (heli_core.seeding: the draws a run of that seed
    makes), from level roll at travel 0 (eq. (1) does not depend on the travel angle).
    """
    table = cfg.params.stops_rad[0][0]
    plant = Plant(cfg, np.array([table, 0.0, 0.0]), rng_streams(seed)[0])
    highest = table
    for _ in range(int(round(duration_s / cfg.sample_time_s))):
        plant.step(np.zeros(2))
        highest = max(highest, float(plant.x[0]))
    return highest - table


def _round_down(x: float, digits: int = 3) -> float:
    """``x`` > 0 rounded down to ``digits`` significant digits (a limit quoted safely)."""
    unit = 10.0 ** (math.floor(math.log10(x)) - digits + 1)
    return math.floor(x / unit * (1 + 1e-12)) * unit


def largest_carried(cfg: PlantConfig, disturbance: DisturbanceSettings) -> tuple[float, float]:
    """The largest disturbance with no draw beyond the weight torque on the table.

    (std = weight torque / bound_sigmas in N m, ``disturbance.value`` of it in its meaning,
    rounded down to three digits.)
    """
    std = weight_torque_on_table_n_m(cfg) / disturbance.bound_sigmas
    variance = disturbance.meaning is DisturbanceMeaning.VARIANCE
    return std, _round_down(std**2 if variance else std)


def lift_rule(cfg: PlantConfig, disturbance: DisturbanceSettings, seed: int
              ) -> tuple[bool, str]:
    """(holds, what was found) of the rule (module docstring); a broken one names its remedy.

    Undecided (broken) for a rig that does not rest on its table by its own weight (the rule
    "rests on its table at 0 V" names why).
    """
    if cfg.params.rest_problem() is not None:
        return False, "undecided: the body does not rest on its table by its own weight"
    on_table = weight_torque_on_table_n_m(cfg)
    bound = cfg.disturbance_bound_n_m * cfg.disturbance_axis_weights[0]  # the elevation's
    if bound < on_table:
        return True, (f"the disturbance bound ({bound:.3f} N m) is below the weight torque on "
                      f"the table ({on_table:.3f} N m): no draw can lift the resting body")
    lift = table_lift_rad(cfg, seed)
    found = (f"draws up to the disturbance bound ({bound:.3f} N m) exceed the weight torque "
             f"on the table ({on_table:.3f} N m); simulated {LIFT_WINDOW_S:g} s at 0 V from "
             f"the table (seed {seed}), they lift the body by at most {lift:.2e} rad (one "
             f"elevation encoder count: {ELEVATION_COUNT_RAD:.2e} rad)")
    if lift < ELEVATION_COUNT_RAD:
        return True, found
    std, value = largest_carried(cfg, disturbance)
    # a rig's own level (source: rig) leaves disturbance.value aside: the remedy draws the
    # scenario's reading again, at that value
    rig = disturbance.source is DisturbanceSource.RIG
    return False, (
        f"{found}; the largest disturbance this rig carries with no draw beyond the weight "
        f"torque: std {std:.4g} N m (the weight torque / bound_sigmas "
        f"{disturbance.bound_sigmas:g}), disturbance.value {value:.4g} as a "
        f"{disturbance.meaning.value}: remedy: "
        + ("--param disturbance.source=scenario " if rig else "")
        + f"--param disturbance.value={value:.4g}, or set disturbance.value to at most "
        f"{value:.4g} in the scenario file" + (" with source scenario" if rig else ""))


def rest_angle_deg(cfg: PlantConfig, initial_posture_deg: tuple[float, float, float],
                   duration_s: float = 20.0) -> tuple[float, str]:
    """Where the body comes to rest with the motors off: simulated, not assumed.

    The plant ``cfg`` without its disturbance at 0 V from the initial posture for
    ``duration_s``; returns the final elevation in degrees and how it was found.
    """
    calm = replace(cfg, disturbance_std_n_m=0.0, disturbance_bound_n_m=0.0)
    plant = Plant(calm, np.deg2rad(initial_posture_deg), np.random.default_rng(0))
    for _ in range(int(round(duration_s / cfg.sample_time_s))):
        plant.step(np.zeros(2))
    moving = float(np.abs(plant.x[3]))
    return (float(np.rad2deg(plant.x[0])),
            f"simulated: {duration_s:g} s at 0 V from q_i, elevation rate then "
            f"{moving:.1e} rad/s")
