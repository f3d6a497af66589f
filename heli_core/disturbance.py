"""tau_d's level on each axis: the scenario's reading of the paper, or the rig's own (issue 32).

``disturbance.source: scenario`` (the paper's) reads tau_d ~ N(0; 0.01) the same way on every
axis and every rig; ``rig`` draws the level the parameter set identified on each axis (written
by ``heli-sil identify``).
"""

from __future__ import annotations

from heli_core.config import ConfigError
from heli_core.params import ParameterSet
from heli_core.settings import DisturbanceSettings, DisturbanceSource


def disturbance_std(settings: DisturbanceSettings, parameters: ParameterSet
                    ) -> tuple[float, tuple[float, float, float]]:
    """(std in N m, each axis's share of it): the scenario's, or the rig's own.

    ``source: rig`` takes the parameter set's identified level per axis: its largest is the
    std, the others a share of it (a set with no disturbance: ConfigError, naming the remedy).
    """
    if settings.source is DisturbanceSource.SCENARIO:
        return settings.std_n_m, (1.0, 1.0, 1.0)
    rig = parameters.disturbance
    if rig is None:
        raise ConfigError(
            f"disturbance.source is 'rig' but the parameter set {parameters.name!r} "
            "carries no disturbance: use a set written by `heli-sil identify` (it "
            "identifies one) or --param disturbance.source=scenario")
    top = max(rig.std_n_m)
    if top == 0.0:
        return 0.0, (1.0, 1.0, 1.0)
    share = tuple(float(v / top) for v in rig.std_n_m)
    return float(top), (share[0], share[1], share[2])
