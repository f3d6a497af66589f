"""A rig's own disturbance (issue 32): a parameter set carries it, ``disturbance.source: rig``
draws it; the paper's scenario keeps its own reading on every rig."""

import dataclasses
from importlib import resources

import numpy as np
import pytest
import yaml

from heli_core.config import ConfigError
from heli_core.params import RigDisturbance, load_parameter_set
from heli_core.plant import draw_disturbance
from heli_core.scenario import DisturbanceSource, with_parameter_set


def _set(path, disturbance):
    data = yaml.safe_load((resources.files("heli_core") / "data" / "params"
                           / "quanser_body_heavy.yaml").read_text())
    data["name"] = "windy"
    if disturbance is not None:
        data["disturbance"] = disturbance
    path.write_text(yaml.safe_dump(data))
    return path


def rig_source(loaded):
    return dataclasses.replace(loaded, scenario=dataclasses.replace(
        loaded.scenario, disturbance=dataclasses.replace(
            loaded.scenario.disturbance, source=DisturbanceSource.RIG)))


def test_a_rig_source_draws_the_sets_level_per_axis(paper, tmp_path):
    path = _set(tmp_path / "w.yaml", {"std_n_m": {"value": [0.05, 0.02, 0.08],
                                                  "source": "identified"}})
    assert load_parameter_set(path).disturbance == RigDisturbance((0.05, 0.02, 0.08))
    loaded = rig_source(with_parameter_set(paper, path, check=False))
    cfg = loaded.plant_config()
    d = draw_disturbance(cfg, np.random.default_rng(0), (40000,))
    np.testing.assert_allclose(d.std(axis=0), [0.05, 0.02, 0.08], rtol=0.03)
    bound = paper.scenario.disturbance.bound_sigmas * np.array([0.05, 0.02, 0.08])
    assert np.all(np.abs(d) <= bound + 1e-15) and np.all(np.abs(d).max(axis=0) > 0.9 * bound)
    # the scenario's own reading is untouched on that rig: the paper's draws, bit for bit
    same = with_parameter_set(paper, path, check=False).plant_config()
    np.testing.assert_array_equal(
        draw_disturbance(same, np.random.default_rng(1), (100,)),
        np.clip(np.random.default_rng(1).standard_normal((100, 3)) * same.disturbance_std_n_m,
                -same.disturbance_bound_n_m, same.disturbance_bound_n_m))


def test_a_rig_source_on_a_set_without_one_is_refused_with_the_remedy(paper):
    with pytest.raises(ConfigError, match="carries no disturbance.*heli-sil identify.*"
                       "disturbance.source=scenario"):
        rig_source(paper).plant_config()


def test_a_rig_disturbance_without_a_source_is_refused(tmp_path):
    path = _set(tmp_path / "w.yaml", {"std_n_m": [0.05, 0.02, 0.08]})
    with pytest.raises(ConfigError, match="disturbance.std_n_m needs its source"):
        load_parameter_set(path)


def test_a_rigs_encoders_give_the_controllers_whole_counts(paper):
    from heli_core.plant import Plant
    cfg = dataclasses.replace(paper.plant_config(), encoder_counts_per_rev=(4096.0, 0.0, 8192.0))
    plant = Plant(cfg, np.deg2rad([-10.0, 3.3, 0.0]), np.random.default_rng(0))
    for _ in range(50):
        plant.step(np.array([3.0, 2.5]))
    q, seen = plant.x[:3], plant.angles_rad
    counts = seen / (2 * np.pi / np.array([4096.0, 1.0, 8192.0]))
    assert np.allclose(counts[[0, 2]], np.round(counts[[0, 2]]), atol=1e-9)
    assert seen[1] == q[1]  # the roll read exactly (0 counts)
    assert np.all(np.abs(seen - q) <= np.pi / np.array([4096.0, np.inf, 8192.0]) + 1e-15)
    exact = Plant(paper.plant_config(), np.deg2rad([-10.0, 3.3, 0.0]), np.random.default_rng(0))
    np.testing.assert_array_equal(exact.angles_rad, exact.x[:3])
