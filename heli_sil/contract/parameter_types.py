"""The types and ranges the nodes declare for their parameters, checked where a value is typed.

rclpy enforces a declared parameter's type and range itself: an INTEGER given for a DOUBLE is
refused, and so is a value outside the range, at start-up, inside the node. A bad ``--param``
then cost a graph start and its reason was one node's log line among many (issue 38). So the
CLI converts and checks every value against the same declarations before any process starts
(``typed``), and the nodes take their ranges from here (heli_sil.ros.scenario_parameters) and
convert an integer given for a double the same way (a params file written by hand).
"""

from __future__ import annotations

import math
from typing import Any

from heli_core.config import ConfigError

# Ranges rclpy enforces itself; everything else is checked by the core (signs, lengths, ...).
FLOAT_RANGES = {
    "sample_time_s": (1e-4, 1.0), "saturation_volts": (0.1, 48.0), "duration_s": (1e-3, 1e6),
    "mass_step.time_s": (0.0, 1e6), "mass_step.value": (0.0, 100.0),
    "disturbance.value": (0.0, 10.0), "disturbance.bound_sigmas": (0.1, 100.0),
    "reference.radius_pitch_deg": (0.1, 60.0),
    "reference.radius_yaw_deg": (0.1, 180.0), "reference.period_s": (0.1, 1e4),
    "reference.lead_in_s": (0.0, 1e4), "nnpd.f_gain": (1e-9, 1e6), "nnpd.g_gain": (1e-9, 1e6),
    "nnpd.e_modification": (0.0, 1e4), "nnpd.robust_gain": (0.0, 1e4),
    "nnpd.weight_bound": (0.0, 1e6), "nnpd.derivative_cutoff_rad_s": (0.1, 1e4),
    "pid.derivative_cutoff_rad_s": (0.1, 1e4), "pid.derivative_damping": (0.01, 100.0),
    "nnpd.derivative_damping": (0.01, 100.0), "nnpd.initial_output_weight_scale": (0.0, 1e3),
}
INT_RANGES = {"substeps": (1, 1000), "nnpd.n_hidden": (1, 1000), "seed": (0, 2**63 - 1),
              "reference.direction": (-1, 1)}


def ros_type(value: Any) -> str:
    """The ROS parameter type of a Python value, as rclpy names it."""
    if isinstance(value, bool):
        return "BOOL"
    if isinstance(value, int):
        return "INTEGER"
    if isinstance(value, float):
        return "DOUBLE"
    if isinstance(value, str):
        return "STRING"
    if isinstance(value, list | tuple):
        inner = {ros_type(v) for v in value} or {"DOUBLE"}
        return (inner.pop() if len(inner) == 1 else "MIXED") + "_ARRAY"
    return type(value).__name__.upper()


def _a(kind: str) -> str:
    """'an integer', 'a double array': the type in words."""
    words = kind.lower().replace("_", " ")
    return ("an " if words[0] in "aeiou" else "a ") + words


def _converted(value: Any, default: Any) -> Any:
    """``value`` in ``default``'s type where ROS would only refuse it: an integer for a double."""
    if isinstance(default, float) and ros_type(value) == "INTEGER":
        return float(value)
    if isinstance(default, list | tuple) and default and isinstance(default[0], float) \
            and isinstance(value, list | tuple):
        return [float(v) if ros_type(v) == "INTEGER" else v for v in value]
    return value


def typed(name: str, value: Any, default: Any, source: str = "--param") -> Any:
    """``value`` converted to the type the nodes declare for ``name`` and checked in its range.

    ``default``: the declared default (its type is the parameter's). ConfigError naming the
    parameter, the value and the rule: a wrong type, a value outside the declared range, a
    number that is not finite.
    """
    converted = _converted(value, default)
    want, got = ros_type(default), ros_type(converted)
    if want != got and not (want.endswith("_ARRAY") and converted == []):
        raise ConfigError(f"{source} {name}={value!r}: {_a(got)}, but {name} is {_a(want)} "
                          f"(default {default!r})")
    if isinstance(converted, float) and not math.isfinite(converted):
        raise ConfigError(f"{source} {name}={value!r}: not a finite number")
    for ranges in (FLOAT_RANGES, INT_RANGES):
        if name in ranges:
            lo, hi = ranges[name]
            if not lo <= converted <= hi:
                raise ConfigError(f"{source} {name}={value!r}: outside the range the nodes "
                                  f"declare for it, [{lo:g}, {hi:g}]")
    return converted
