"""Physics checks of the model against physics (not against itself)."""

import numpy as np
import pytest

from heli_core.integrate import rk4_step
from heli_core.model import (
    NO_FRICTION,
    Friction,
    Rig,
    accelerations,
    coriolis_matrix,
    energy,
    gravity,
    input_map,
    mass_matrix,
)


def random_states(rng, n=20):
    q = rng.uniform([-0.6, -0.6, -3.0], [0.6, 0.6, 3.0], size=(n, 3))
    dq = rng.uniform(-2.0, 2.0, size=(n, 3))
    return q, dq


def test_mdot_minus_2c_is_skew_symmetric(rig, rng):
    q, dq = random_states(rng)
    h = 1e-6
    m_dot = (mass_matrix(rig, q + h * dq) - mass_matrix(rig, q - h * dq)) / (2 * h)
    s = m_dot - 2.0 * coriolis_matrix(rig, q, dq)
    np.testing.assert_allclose(s, -np.swapaxes(s, -1, -2), atol=1e-7)
    x = rng.normal(size=(len(q), 3))
    np.testing.assert_allclose(np.einsum("ni,nij,nj->n", x, s, x), 0.0, atol=1e-7)


def test_coriolis_vector_matches_the_derived_closed_form(params, rng):
    """h = C q' against the hand-derived expressions of MODEL_NOTES §2 (symmetric motors)."""
    rig0 = Rig.from_params(params)
    m, la, lh, mw, lw = (params.motor_mass_kg, params.arm_body_m, params.arm_motor_m,
                         params.counterweight_mass_kg, params.arm_counterweight_m)
    q, dq = random_states(rng)
    e, r = q[:, 0], q[:, 1]
    de, dr, dl = dq[:, 0], dq[:, 1], dq[:, 2]
    p = m * lh**2
    h1 = (2 * p * np.sin(2 * r) * de * dr - 4 * p * np.sin(r) ** 2 * np.cos(e) * dr * dl
          + 0.5 * np.sin(2 * e) * (2 * m * la**2 + mw * lw**2 - 2 * p * np.sin(r) ** 2) * dl**2)
    h2 = (-p * np.sin(2 * r) * de**2 + 4 * p * np.sin(r) ** 2 * np.cos(e) * de * dl
          + p * np.sin(2 * r) * np.cos(e) ** 2 * dl**2)
    h3 = (-p * np.sin(e) * np.sin(2 * r) * de**2
          + (2 * p * np.sin(r) ** 2 - (2 * m * la**2 + mw * lw**2)) * np.sin(2 * e) * de * dl
          + 4 * p * np.cos(e) * np.cos(r) ** 2 * de * dr
          - 2 * p * np.sin(2 * r) * np.cos(e) ** 2 * dr * dl)
    h = np.einsum("nij,nj->ni", coriolis_matrix(rig0, q, dq), dq)
    np.testing.assert_allclose(h, np.stack([h1, h2, h3], axis=1), atol=1e-12)


def positions(params, added_mass_kg, q):
    """Point-mass positions (MODEL_NOTES §2): counterweight, front, rear, disturbance mass."""
    e, r, lam = q
    la, lw, lh = params.arm_body_m, params.arm_counterweight_m, params.arm_motor_m
    cw = np.array([-np.sin(lam) * np.cos(e) * lw, -np.cos(lam) * np.cos(e) * lw, -np.sin(e) * lw])
    c = np.array([np.sin(lam) * np.cos(e) * la, np.cos(lam) * np.cos(e) * la, np.sin(e) * la])

    def motor(s):
        bar = np.array([np.cos(lam) * np.cos(r) - np.sin(lam) * np.sin(e) * np.sin(r),
                        -np.sin(lam) * np.cos(r) - np.cos(lam) * np.sin(e) * np.sin(r),
                        np.cos(e) * np.sin(r)])
        return c + s * lh * bar
    masses = [params.counterweight_mass_kg, params.motor_mass_kg, params.motor_mass_kg,
              added_mass_kg]
    return masses, [cw, motor(1.0), motor(-1.0), c]


def jacobian(f, q, h=1e-6):
    return np.stack([(f(q + h * ei) - f(q - h * ei)) / (2 * h) for ei in np.eye(3)], axis=-1)


def test_mass_matrix_gravity_and_input_map_match_the_kinematics(params, rig, rng):
    q_all, _ = random_states(rng, 8)
    for q in q_all:
        masses, _ = positions(params, 0.05, q)
        jacs = [jacobian(lambda qq, i=i: positions(params, 0.05, qq)[1][i], q)
                for i in range(4)]
        m_kin = sum(mi * j.T @ j for mi, j in zip(masses, jacs, strict=True))
        np.testing.assert_allclose(mass_matrix(rig, q), m_kin, atol=1e-8)

        def potential(qq, masses=masses):
            return sum(mi * params.gravity_m_s2 * p[2]
                       for mi, p in zip(masses, positions(params, 0.05, qq)[1], strict=True))
        g_kin = np.array([(potential(q + 1e-6 * ei) - potential(q - 1e-6 * ei)) / 2e-6
                          for ei in np.eye(3)])
        np.testing.assert_allclose(gravity(rig, q), g_kin, atol=1e-7)
        # thrust along the rotor normal n = bar x arm (up at the zero posture); virtual work
        _, pos = positions(params, 0.05, q)
        arm = pos[3] / params.arm_body_m
        bar = (pos[1] - pos[3]) / params.arm_motor_m
        normal = np.cross(bar, arm)
        t_kin = np.stack([jacs[1].T @ normal, jacs[2].T @ normal], axis=1)
        np.testing.assert_allclose(input_map(rig, q), params.thrust_per_volt_n_per_v * t_kin,
                                   atol=1e-8)


def test_thrust_points_up_at_the_zero_posture(rig):
    tq = input_map(rig, np.zeros(3))
    assert tq[0, 0] > 0 and tq[0, 1] > 0  # both thrusts raise the body


def test_energy_is_conserved_without_input_friction_or_disturbance(rig):
    x = np.array([0.2, 0.3, 0.0, 0.5, -1.0, 0.8])

    def f(xx):
        return np.concatenate([xx[3:], accelerations(rig, NO_FRICTION, xx[:3], xx[3:],
                                                     np.zeros(2))])
    e0 = energy(rig, x[:3], x[3:])
    for _ in range(4000):  # 4 s at 1 ms
        x = rk4_step(f, x, 1e-3)
    drift = abs(energy(rig, x[:3], x[3:]) - e0)
    assert drift < 1e-7 * max(1.0, abs(e0)), drift


def free_motion_energies(rig, friction, n=2000, dt_s=1e-3):
    """Energy every ms of the free motion (no input, no stop reached) from a moving state."""
    x = np.array([0.2, 0.3, 0.0, 0.5, -1.0, 0.8])

    def f(xx):
        return np.concatenate([xx[3:], accelerations(rig, friction, xx[:3], xx[3:],
                                                     np.zeros(2))])
    energies, rates = [float(energy(rig, x[:3], x[3:]))], [x[3:]]
    for _ in range(n):
        x = rk4_step(f, x, dt_s)
        energies.append(float(energy(rig, x[:3], x[3:])))
        rates.append(x[3:])
    return np.array(energies), np.array(rates)


def strictly_decreasing(energies):
    return bool(np.all(np.diff(energies) < -1e-9))


def test_friction_makes_the_energy_strictly_decrease_while_the_body_moves(rig):
    fr = Friction((0.05, 0.01, 0.05), (0.01, 0.002, 0.01))
    energies, rates = free_motion_energies(rig, fr)
    assert np.all(np.linalg.norm(rates, axis=1) > 0.1)  # it moves all along
    assert strictly_decreasing(energies)
    # and by as much as friction dissipates: dE/dt = -q'^T F(q')
    power = np.einsum("ni,ni->n", rates, fr.torque(rates))
    dissipated = np.sum(0.5 * (power[1:] + power[:-1])) * 1e-3
    assert energies[0] - energies[-1] == pytest.approx(dissipated, rel=1e-3)
    # the check has teeth: without friction the energy does not decrease
    frictionless, _ = free_motion_energies(rig, NO_FRICTION)
    assert not strictly_decreasing(frictionless)


def test_hover_voltage_balances_gravity(params, rig):
    v = rig.hover_volts()
    acc = accelerations(rig, NO_FRICTION, np.zeros(3), np.zeros(3), np.array([v, v]))
    np.testing.assert_allclose(acc, 0.0, atol=1e-12)
    # the body-heavy set: g (m_h La - m_w Lw) / (2 Kf La) = 9.81 * 0.037637 / 0.156911
    assert Rig.from_params(params).hover_volts() == pytest.approx(2.3534, abs=1e-3)
    tilted = rig.hover_volts(0.3)
    acc = accelerations(rig, NO_FRICTION, np.array([0.3, 0, 0]), np.zeros(3),
                        np.array([tilted, tilted]))
    np.testing.assert_allclose(acc, 0.0, atol=1e-12)


def test_batch_evaluation_equals_single(rig, rng):
    q, dq = random_states(rng, 5)
    volts = rng.uniform(-5, 5, size=(5, 2))
    fr = Friction((0.02, 0.01, 0.02), (0.01, 0.01, 0.01))
    batch = accelerations(rig, fr, q, dq, volts)
    single = np.stack([accelerations(rig, fr, q[i], dq[i], volts[i]) for i in range(5)])
    np.testing.assert_allclose(batch, single, rtol=1e-13, atol=1e-13)


def test_closed_form_coriolis_equals_the_christoffel_matrix(rig, rng):
    from heli_core.model import coriolis_vector
    q, dq = random_states(rng)
    np.testing.assert_allclose(coriolis_vector(rig, q, dq),
                               np.einsum("nij,nj->ni", coriolis_matrix(rig, q, dq), dq),
                               atol=1e-12)


def test_accelerations_equal_a_dense_solve_of_eq_1(rig, rng):
    fr = Friction((0.02, 0.01, 0.02), (0.01, 0.01, 0.01))
    q, dq = random_states(rng)
    volts = rng.uniform(-5, 5, size=(len(q), 2))
    dist = rng.normal(scale=0.1, size=(len(q), 3))
    rhs = (np.einsum("nij,nj->ni", input_map(rig, q), volts)
           - np.einsum("nij,nj->ni", coriolis_matrix(rig, q, dq), dq)
           - gravity(rig, q) - fr.torque(dq) - dist)
    dense = np.linalg.solve(mass_matrix(rig, q), rhs[..., None])[..., 0]
    np.testing.assert_allclose(accelerations(rig, fr, q, dq, volts, dist), dense, atol=1e-10)
    for i in range(3):  # the single-state path (Python floats) too
        np.testing.assert_allclose(accelerations(rig, fr, q[i], dq[i], volts[i], dist[i]),
                                   dense[i], atol=1e-10)


def test_held_joints_solve_eq_1_with_the_contact_torque(rig, rng):
    """locked_accelerations: q_i'' = 0 and M q'' = R + e_i lambda_i, for every lock pattern."""
    from heli_core.model import locked_accelerations
    fr = Friction((0.02, 0.01, 0.02), (0.01, 0.01, 0.01))
    q, dq = random_states(rng, 6)
    volts = rng.uniform(-5, 5, size=(len(q), 2))
    dist = rng.normal(scale=0.1, size=(len(q), 3))
    rhs = (np.einsum("nij,nj->ni", input_map(rig, q), volts)
           - np.einsum("nij,nj->ni", coriolis_matrix(rig, q, dq), dq)
           - gravity(rig, q) - fr.torque(dq) - dist)
    m = mass_matrix(rig, q)
    for lock in ([False, False, False], [True, False, False], [False, True, False],
                 [True, True, False]):
        locked = np.broadcast_to(np.array(lock), q.shape)
        acc, reaction = locked_accelerations(rig, fr, q, dq, volts, dist, locked)
        assert np.all(acc[:, :2][locked[:, :2]] == 0.0)
        np.testing.assert_allclose(np.einsum("nij,nj->ni", m, acc), rhs + reaction,
                                   atol=1e-10)
        assert np.all(reaction[~locked] == 0.0)
        for i in range(2):  # the single-state path gives the same
            a1, r1 = locked_accelerations(rig, fr, q[i], dq[i], volts[i], dist[i], locked[i])
            np.testing.assert_allclose(a1, acc[i], atol=1e-12)
            np.testing.assert_allclose(r1, reaction[i], atol=1e-12)
