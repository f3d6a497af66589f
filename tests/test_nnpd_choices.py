"""The NNPD's open choices: LQR -> PD mappings, input units, weight-law integration, eq. (33)."""

from dataclasses import replace

import numpy as np
import pytest

from heli_core.design import (
    MAPPINGS,
    closed_loop_poles,
    design,
    per_motor,
    sum_difference,
    without_trim,
)
from heli_core.lqr import LqrDesign
from heli_core.neural_net import N_INPUTS
from heli_core.nnpd import (
    NnInput,
    NnInputUnits,
    NnpdState,
    RobustTerm,
    WeightIntegration,
    integrate_weights,
    nnpd_step,
    weight_rates,
)
from heli_core.scenario import GainMapping, with_overrides


def kf_la(loaded):
    p = loaded.parameters.params
    return p.thrust_per_volt_n_per_v * p.arm_body_m


def test_every_mapping_is_registered_and_reachable_from_a_scenario(paper):
    assert set(MAPPINGS) == set(GainMapping)
    for m in GainMapping:
        g = design(with_overrides(paper, {"nnpd.gain_mapping": m.value})).nnpd
        assert np.all(g.lambda_per_s > 0) and np.all(g.kd_n_m_s_per_rad > 0)


def test_per_motor_is_half_of_sum_difference_for_a_mirror_symmetric_k(paper):
    lqr = design(paper).lqr
    front, rear = lqr.k
    np.testing.assert_allclose(rear[[0, 3, 6]], front[[0, 3, 6]], rtol=1e-9)  # the symmetry
    np.testing.assert_allclose(rear[[1, 2, 4, 5, 7]], -front[[1, 2, 4, 5, 7]], rtol=1e-9)
    full, half = sum_difference(lqr, kf_la(paper)), per_motor(lqr, kf_la(paper))
    np.testing.assert_allclose(half.lambda_per_s, full.lambda_per_s, rtol=1e-9)
    # Kd_theta, Kp_phi, Kd_phi are gains: half; Kd_psi and the roll reference are ratios
    assert half.kd_n_m_s_per_rad[0] == pytest.approx(full.kd_n_m_s_per_rad[0] / 2)
    assert half.kd_n_m_s_per_rad[1] == pytest.approx(full.kd_n_m_s_per_rad[1])
    assert half.kp_roll_volts_per_rad == pytest.approx(full.kp_roll_volts_per_rad / 2)
    assert half.kd_roll_volts_s_per_rad == pytest.approx(full.kd_roll_volts_s_per_rad / 2)
    assert half.roll_ref_rad_per_rad_s == pytest.approx(full.roll_ref_rad_per_rad_s)


def test_without_trim_drops_the_factor_two_u0_from_kd_psi_only(paper):
    lqr = design(paper).lqr
    full, plain = sum_difference(lqr, kf_la(paper)), without_trim(lqr, kf_la(paper))
    u0 = float(lqr.trim_volts[0])
    assert plain.kd_n_m_s_per_rad[1] * 2 * u0 == pytest.approx(full.kd_n_m_s_per_rad[1])
    assert plain.kd_n_m_s_per_rad[0] == full.kd_n_m_s_per_rad[0]
    np.testing.assert_array_equal(plain.lambda_per_s, full.lambda_per_s)


def test_sum_difference_reads_lambda_as_the_ratio_of_position_to_rate_gains(paper):
    lqr = design(paper).lqr
    ks, kd = lqr.k[0] + lqr.k[1], lqr.k[0] - lqr.k[1]
    g = sum_difference(lqr, kf_la(paper))
    np.testing.assert_allclose(g.lambda_per_s, [ks[0] / ks[3], kd[2] / kd[5]])


def test_closed_loop_poles_takes_the_slowest_pole_of_each_block(paper):
    # a closed loop with known poles: elevation (s+1)(s+2)(s+3), lateral -0.5, -4, ..., -7
    a = np.zeros((8, 8))
    a[0, 3] = 1.0  # theta' = theta'
    a[3, [0, 3, 6]] = [-11.0, -6.0, -6.0]  # theta'' = -11 theta - 6 theta' - 6 int theta
    a[6, 0] = 1.0  # (int theta)' = theta
    for i, pole in zip([1, 2, 4, 5, 7], [-0.5, -4.0, -5.0, -6.0, -7.0], strict=True):
        a[i, i] = pole
    real = design(paper).lqr
    lqr = LqrDesign(a=a, b=np.zeros((8, 2)), q=real.q, r=real.r, k=real.k,
                    trim_volts=real.trim_volts)
    np.testing.assert_allclose(np.sort(np.linalg.eigvals(a[np.ix_([0, 3, 6], [0, 3, 6])]).real),
                               [-3.0, -2.0, -1.0], rtol=1e-9)
    g = closed_loop_poles(lqr, kf_la(paper))
    np.testing.assert_allclose(g.lambda_per_s, [1.0, 0.5], rtol=1e-9)


def _state(g, rng):
    angles = np.array([-0.1, 0.05, 0.2])
    v = rng.normal(scale=0.3, size=(N_INPUTS, g.n_hidden))
    w = rng.normal(scale=0.3, size=(g.n_hidden + 1, 2))
    return angles, NnpdState.initial(g, angles, v, w)


REF = (np.array([0.1, 0.3]), np.array([0.02, -0.05]), np.array([0.01, 0.03]))


def test_degree_inputs_equal_radian_inputs_with_the_input_weights_scaled(paper, rng):
    g = design(paper).nnpd
    angles, state = _state(g, rng)
    deg = replace(g, input_units=NnInputUnits.DEGREES)
    scaled_v = state.v.copy()
    scaled_v[1:] *= 180.0 / np.pi  # every row but the bias
    _, out_deg = nnpd_step(deg, state, angles, *REF, 0.01)
    _, out_rad = nnpd_step(g, NnpdState(state.rates, state.w, scaled_v), angles, *REF, 0.01)
    np.testing.assert_allclose(out_deg.nn_torque_n_m, out_rad.nn_torque_n_m, rtol=1e-12)
    assert not np.allclose(out_deg.nn_torque_n_m,
                           nnpd_step(g, state, angles, *REF, 0.01)[1].nn_torque_n_m)


def test_the_errors_input_is_the_full_input_without_the_reference_rows(paper, rng):
    g = design(paper).nnpd
    angles, state = _state(g, rng)
    cut_v = state.v.copy()
    cut_v[5:] = 0.0
    _, errors = nnpd_step(replace(g, nn_input=NnInput.ERRORS), state, angles, *REF, 0.01)
    _, full = nnpd_step(g, NnpdState(state.rates, state.w, cut_v), angles, *REF, 0.01)
    np.testing.assert_allclose(errors.nn_torque_n_m, full.nn_torque_n_m, rtol=1e-12)


def test_the_robust_term_forms_add_their_gains_on_r(paper):
    g = design(paper).nnpd
    angles = np.array([-0.1, 0.0, 0.2])
    state = NnpdState.initial(g, angles)  # Z_hat = 0: estimate_norm = bound_only = kz Z_M
    sums = {}
    for form in RobustTerm:
        _, out = nnpd_step(replace(g, robust_term=form, saturation_volts=1e9), state, angles,
                           *REF, 0.01)
        sums[form] = float(np.sum(out.volts))
        r = out.filtered_error
    assert sums[RobustTerm.ESTIMATE_NORM] == sums[RobustTerm.BOUND_ONLY]
    extra = g.robust_gain * g.weight_bound * r[0]  # one more Z_M on the elevation row
    k = g.thrust_per_volt_n_per_v * g.arm_body_m  # T_bar = [Kf La, 0] at phi = 0
    assert sums[RobustTerm.ERROR_BOUND] - sums[RobustTerm.ESTIMATE_NORM] == pytest.approx(
        extra / k, rel=1e-9)


def _weights(g, rng):
    w = rng.normal(size=(g.n_hidden + 1, 2))
    v = rng.normal(size=(N_INPUTS, g.n_hidden))
    x = np.concatenate([[1.0], rng.normal(size=N_INPUTS - 1)])
    return w, v, x, np.array([0.3, -0.4])


def test_exact_integration_is_the_closed_form_of_the_linear_part(paper, rng):
    g = replace(design(paper).nnpd, integration=WeightIntegration.EXACT_LINEAR)
    w, v, x, r = _weights(g, rng)
    dw, dv = weight_rates(g, w, v, x, r)
    dt = 0.01
    for start, rate, gain, got in zip((w, v), (dw, dv), (g.f_gain, g.g_gain),
                                      integrate_weights(g, w, v, x, r, dt), strict=True):
        c = g.e_modification * np.hypot(*r) * gain  # W' = A - c W
        forcing = rate + c * start
        expected = np.exp(-c * dt) * start + (1 - np.exp(-c * dt)) / c * forcing
        np.testing.assert_allclose(got, expected, rtol=1e-12)


def test_euler_and_exact_agree_to_second_order_in_the_step(paper, rng):
    g = design(paper).nnpd
    exact = replace(g, integration=WeightIntegration.EXACT_LINEAR)
    w, v, x, r = _weights(g, rng)
    gaps = []
    for dt in (1e-3, 5e-4):
        e_w, _ = integrate_weights(g, w, v, x, r, dt)
        x_w, _ = integrate_weights(exact, w, v, x, r, dt)
        np.testing.assert_allclose(e_w, w + dt * weight_rates(g, w, v, x, r)[0], rtol=1e-12)
        gaps.append(float(np.max(np.abs(e_w - x_w))))
    assert gaps[0] / gaps[1] == pytest.approx(4.0, rel=0.05)  # O(dt^2): halving dt quarters it


def test_exact_integration_never_flips_a_decaying_weight_where_euler_does(paper):
    # x = 0 but the bias, W = V = 0 but one entry: the linear part decays W' = -c W; cT = 3
    g = replace(design(paper).nnpd, e_modification=300.0 / (20.0 * 0.5))
    w = np.zeros((g.n_hidden + 1, 2))
    w[3, 1] = 1.0
    v = np.zeros((N_INPUTS, g.n_hidden))
    x = np.zeros(N_INPUTS)
    x[0] = 1.0
    r = np.array([0.0, 0.5])
    dt = 0.01
    euler, _ = integrate_weights(g, w, v, x, r, dt)
    exact, _ = integrate_weights(replace(g, integration=WeightIntegration.EXACT_LINEAR), w, v, x,
                                 r, dt)
    c = g.e_modification * 0.5 * g.f_gain
    assert c * dt == pytest.approx(3.0)
    forcing = weight_rates(g, w, v, x, r)[0][3, 1] + c  # the sigmoid's part on this entry
    assert exact[3, 1] == pytest.approx(np.exp(-3.0) + (1 - np.exp(-3.0)) / c * forcing)
    assert exact[3, 1] > 0 > euler[3, 1]
