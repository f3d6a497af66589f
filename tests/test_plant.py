import dataclasses

import numpy as np

from heli_core.plant import Plant


def run_plant(cfg, volts_fn, n, seed=1):
    plant = Plant(cfg, np.deg2rad([-10.0, 0.0, 0.0]), np.random.default_rng(seed))
    out = []
    for k in range(n):
        out.append(plant.angles_rad)
        plant.step(volts_fn(k, plant.angles_rad))
    return np.array(out), plant


def hover_law(k, q):
    # a crude stabilising law so the state stays in a realistic range
    return np.array([2.35 - 8 * q[0] - 5 * q[1], 2.35 - 8 * q[0] + 5 * q[1]])


def test_substeps_converge(paper):
    cfg = paper.plant_config()
    a, _ = run_plant(dataclasses.replace(cfg, substeps=4), hover_law, 300)
    b, _ = run_plant(dataclasses.replace(cfg, substeps=16), hover_law, 300)
    assert np.max(np.abs(a - b)) < 1e-6


def test_saturation_is_enforced(paper):
    plant = Plant(paper.plant_config(), np.zeros(3), np.random.default_rng(0))
    applied = plant.step(np.array([50.0, -50.0]))
    np.testing.assert_array_equal(applied, [5.0, -5.0])


def test_mass_step_changes_the_dynamics_at_its_time(paper):
    cfg = dataclasses.replace(paper.plant_config(), disturbance_std_n_m=0.0,
                              mass_step_time_s=0.5)
    no_step = dataclasses.replace(cfg, mass_step_added_kg=0.0)
    a, _ = run_plant(cfg, hover_law, 100)
    b, _ = run_plant(no_step, hover_law, 100)
    np.testing.assert_array_equal(a[:51], b[:51])  # state at 0.5 s is before the step acts
    assert np.max(np.abs(a[60:] - b[60:])) > 1e-6


def test_disturbance_is_bounded_and_seeded(paper):
    from heli_core.plant import draw_disturbance
    cfg = paper.plant_config()
    d = draw_disturbance(cfg, np.random.default_rng(3), (20000,))
    assert np.max(np.abs(d)) <= cfg.disturbance_bound_n_m
    assert abs(np.std(d) - cfg.disturbance_std_n_m) < 0.01
    np.testing.assert_array_equal(d, draw_disturbance(cfg, np.random.default_rng(3), (20000,)))
