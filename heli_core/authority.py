"""The remedy a scenario refused by the rule "authority left to track" names.

The rule (heli_core.scenario) asks the reference to stay inside the elevation stops and what
following it needs (volts per motor, roll) to stay inside the saturation and the roll stop
less ``hover_margin_fraction``. That margin is used by the rules only, never in a run: a need
that fits with a smaller one is a scenario the rig can fly, accepted with
``--param hover_margin_fraction=<m>``. A need beyond the saturation or the roll stop, or a
reference past a stop, takes a smaller reference.
"""

from __future__ import annotations

import math

from heli_core.params import HeliParams
from heli_core.settings import ReferenceKind


def fitting_margin(volts_max: float, saturation_volts: float, roll_max_deg: float,
                   roll_stop_deg: float) -> float:
    """The largest hover_margin_fraction with which volts and roll both fit (not rounded).

    Negative when the need exceeds the saturation or the roll stop (no margin fits it).
    """
    return min(1.0 - volts_max / saturation_volts, 1.0 - roll_max_deg / roll_stop_deg)


def tracking_remedy(kind: ReferenceKind, p: HeliParams, saturation_volts: float,
                    span_rad: tuple[float, float], need: tuple[float, float],
                    margin: float) -> str:
    """The remedy the broken rule names (module docstring), "remedy: ...".

    ``span_rad``: the reference's elevation range; ``need``: what following it needs (volts
    per motor, degrees of roll); ``margin``: the scenario's hover_margin_fraction. The margin
    that fits is quoted rounded down to 2 decimals (with it the need fits).
    """
    excitation = kind is ReferenceKind.EXCITATION
    smaller = ("reference.excitation.elevation_accel_rad_s2=... or "
               "reference.excitation.travel_accel_rad_s2=..." if excitation
               else "reference.radius_yaw_deg=..., or a longer reference.period_s=...")
    (lower, _, _), (upper, _, _) = p.stops_rad
    past = [f"the {name} stop ({deg:+.1f} deg)" for name, deg, out in (
        ("lower", p.elevation_rest_deg, span_rad[0] < lower),
        ("upper", p.elevation_upper_stop_deg, span_rad[1] > upper)) if out]
    parts = []
    if past:
        pitch = "reference.excitation.step_deg" if excitation else "reference.radius_pitch_deg"
        parts.append(f"the reference leaves the elevation range past {' and '.join(past)}: "
                     f"a smaller one (--param {pitch}=...)")
    fits = fitting_margin(need[0], saturation_volts, need[1], p.roll_stop_deg)
    if 0.0 <= fits < margin:
        parts.append(f"--param hover_margin_fraction={math.floor(fits * 100.0) / 100.0:.2f} "
                     "(the largest margin this need fits; the margin is used only by these "
                     f"rules, it changes nothing in a run) or a smaller reference (--param "
                     f"{smaller})")
    elif fits < 0.0:
        beyond = [what for what, out in ((f"the saturation ({saturation_volts:g} V)",
                                          need[0] > saturation_volts),
                                         (f"the roll stop ({p.roll_stop_deg:g} deg)",
                                          need[1] > p.roll_stop_deg)) if out]
        parts.append(f"a smaller reference (--param {smaller}): this need exceeds "
                     f"{' and '.join(beyond)}, with no margin at all")
    return "remedy: " + "; ".join(parts)
