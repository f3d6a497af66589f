"""Table 1 predicted on a parameter set against Table 1 measured on a rig (``heli-sil validate``).

Measured: each controller's runs on the rig (its driver in the plant's place), one run per
seed of ``run_seeds(S, N)`` (the Monte Carlo's), MAE from each bag. Predicted: the same seeds
in-process on the parameter set, the controllers designed on it. Per controller and axis, the
mean MAE of each over the runs the rig finished; the relative error is
``(predicted - measured) / measured``, the prediction's error in units of what the rig did,
and a figure is within the tolerance when ``|relative error| <= tolerance``. A controller
with a failed run on the rig has no figure within it: the rig did not run its Table 1 row.

Pure (no graph, no NumPy): the runs come in as ``RunMae``; the result, ``Validation``, is a
frozen dataclass written as JSON (``to_json``) and read back (``from_json``).
"""

from __future__ import annotations

import enum
import json
import math
from dataclasses import asdict, dataclass
from typing import Any

from heli_core.errors import HeliSilError


class ValidationError(HeliSilError, ValueError):
    """Runs that cannot be compared, or a validation.json that is not one."""


class Axis(enum.Enum):
    """The two angles of Table 1."""

    THETA = "theta"
    PSI = "psi"


@dataclass(frozen=True)
class RunMae:
    """One run's MAE (deg); ``failure`` says why a run has none (None: it finished)."""

    controller: str
    run: int
    seed: int
    mae_theta_deg: float | None
    mae_psi_deg: float | None
    failure: str | None = None
    bag: str | None = None  # measured runs: the bag it was computed from

    def __post_init__(self) -> None:
        finished = self.mae_theta_deg is not None and self.mae_psi_deg is not None
        if finished == (self.failure is not None):
            raise ValidationError(f"{self.controller} run {self.run}: a run has its MAE or a "
                                  f"failure, not both and not neither")

    def mae_deg(self, axis: Axis) -> float:
        """The MAE of ``axis`` (a finished run's)."""
        value = self.mae_theta_deg if axis is Axis.THETA else self.mae_psi_deg
        if value is None:
            raise ValidationError(f"{self.controller} run {self.run} failed: {self.failure}")
        return value


@dataclass(frozen=True)
class Comparison:
    """One figure of Table 1: a controller's mean MAE on one axis, measured and predicted."""

    controller: str
    axis: str  # Axis value
    measured_mean_deg: float  # NaN when no run finished on the rig
    predicted_mean_deg: float
    relative_error: float  # (predicted - measured) / measured; NaN without a measured mean
    within: bool
    runs: int  # the runs compared (finished on the rig)
    failed_runs: int  # runs that failed on the rig (left out of both means)


@dataclass(frozen=True)
class ValidationSettings:
    """What was compared: the parameter set, the scenario, the rig's driver, the seeds."""

    parameter_set: str
    scenario: str
    plant_cmd: str | None  # None: compared from existing bags (--from-bags)
    seed: int | None  # the Monte Carlo seed S (None: the bags' own seeds)
    duration_s: float | None
    tolerance: float

    def __post_init__(self) -> None:
        if not (math.isfinite(self.tolerance) and self.tolerance > 0):
            raise ValidationError(f"tolerance must be a finite number > 0, got "
                                  f"{self.tolerance!r}")


@dataclass(frozen=True)
class Validation:
    """The comparison: its settings, every run measured and predicted, the figures."""

    settings: ValidationSettings
    measured: tuple[RunMae, ...]
    predicted: tuple[RunMae, ...]
    figures: tuple[Comparison, ...]

    @property
    def all_within(self) -> bool:
        """Every figure within the tolerance (and there is at least one)."""
        return bool(self.figures) and all(f.within for f in self.figures)

    def to_json(self) -> str:
        """The validation as JSON, NaN as null (``from_json`` reads it back)."""
        return json.dumps(_finite({**asdict(self), "all_within": self.all_within}), indent=2,
                          allow_nan=False)

    @classmethod
    def from_json(cls, text: str) -> Validation:
        """A validation.json read back (ValidationError: not JSON, a field missing or unknown)."""
        try:
            data = json.loads(text)
            return cls(settings=ValidationSettings(**data["settings"]),
                       measured=tuple(RunMae(**r) for r in data["measured"]),
                       predicted=tuple(RunMae(**r) for r in data["predicted"]),
                       figures=tuple(_comparison(f) for f in data["figures"]))
        except (json.JSONDecodeError, KeyError, TypeError) as err:
            raise ValidationError(f"not a validation.json: {err}") from err


def _comparison(data: dict[str, Any]) -> Comparison:
    """A figure from its JSON object, null read back as NaN."""
    nan_fields = ("measured_mean_deg", "predicted_mean_deg", "relative_error")
    values: dict[str, Any] = {k: math.nan if v is None and k in nan_fields else v
                              for k, v in data.items()}
    return Comparison(**values)


def _finite(obj: Any) -> Any:
    """``obj`` with every non-finite float as None (JSON has no NaN)."""
    if isinstance(obj, dict):
        return {k: _finite(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_finite(v) for v in obj]
    return None if isinstance(obj, float) and not math.isfinite(obj) else obj


def _mean(values: list[float]) -> float:
    return math.fsum(values) / len(values) if values else math.nan


def compare(measured: list[RunMae], predicted: list[RunMae], tolerance: float
            ) -> tuple[Comparison, ...]:
    """The figures of Table 1, controller by controller (in ``measured``'s order), each axis.

    Runs pair by (controller, seed): every measured run needs its predicted twin. Both means
    are over the seeds the rig finished.
    """
    twins = {(r.controller, r.seed): r for r in predicted}
    missing = [(r.controller, r.seed) for r in measured if (r.controller, r.seed) not in twins]
    if missing:
        raise ValidationError(f"measured runs without a predicted run of the same seed: "
                              f"{missing}")
    out: list[Comparison] = []
    for controller in dict.fromkeys(r.controller for r in measured):
        runs = [r for r in measured if r.controller == controller]
        done = [r for r in runs if r.failure is None]
        failed = len(runs) - len(done)
        for axis in Axis:
            m = _mean([r.mae_deg(axis) for r in done])
            p = _mean([twins[(controller, r.seed)].mae_deg(axis) for r in done or runs])
            rel = (p - m) / m if math.isfinite(m) and m > 0 else math.nan
            out.append(Comparison(controller, axis.value, m, p, rel,
                                  failed == 0 and math.isfinite(rel) and abs(rel) <= tolerance,
                                  len(done), failed))
    return tuple(out)


def validate(settings: ValidationSettings, measured: list[RunMae], predicted: list[RunMae]
             ) -> Validation:
    """The Validation of these runs (``compare`` at the settings' tolerance)."""
    return Validation(settings, tuple(measured), tuple(predicted),
                      compare(measured, predicted, settings.tolerance))


def format_table(v: Validation) -> str:
    """The figures as a text table, with the verdict as its last line."""
    lines = [f"{'controller':<12} {'axis':<6} {'measured':>10} {'predicted':>10} "
             f"{'rel. error':>10}  within {v.settings.tolerance:.0%}"]
    for f in v.figures:
        note = f" ({f.failed_runs} of {f.runs + f.failed_runs} runs failed on the rig)" \
            if f.failed_runs else ""
        rel = f"{f.relative_error:>+10.1%}" if math.isfinite(f.relative_error) else f"{'n/a':>10}"
        lines.append(f"{f.controller:<12} {f.axis:<6} {f.measured_mean_deg:>10.4f} "
                     f"{f.predicted_mean_deg:>10.4f} {rel}  {'yes' if f.within else 'no'}{note}")
    n = len({f.controller for f in v.figures})
    runs = max((f.runs + f.failed_runs for f in v.figures), default=0)
    within = sum(f.within for f in v.figures)
    lines.append(f"{within} of {len(v.figures)} figures within {v.settings.tolerance:.0%} "
                 f"(mean MAE in deg over {runs} runs per controller, {n} controllers; "
                 f"parameter set {v.settings.parameter_set})")
    return "\n".join(lines)

