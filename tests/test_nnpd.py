import numpy as np

from heli_core.design import design
from heli_core.filters import DerivativeState
from heli_core.neural_net import N_INPUTS, nn_forward, nn_input
from heli_core.nnpd import NnpdState, nnpd_step, weight_rates


def objective(w, v, x, r):
    """r^T f_hat: the backpropagation terms of (34)-(35) are its gradients times F, G."""
    f_hat, _, _ = nn_forward(w, v, x)
    return float(r @ f_hat)


def central_difference(f, a, h=1e-6):
    """df/da of a scalar function of an array, entry by entry."""
    grad = np.zeros_like(a)
    for idx in np.ndindex(a.shape):
        plus, minus = a.copy(), a.copy()
        plus[idx] += h
        minus[idx] -= h
        grad[idx] = (f(plus) - f(minus)) / (2 * h)
    return grad


def test_weight_laws_match_a_finite_difference_gradient(paper, rng):
    g = design(paper).nnpd
    w = rng.normal(scale=0.5, size=(g.n_hidden + 1, 2))
    v = rng.normal(scale=0.5, size=(N_INPUTS, g.n_hidden))
    x = np.concatenate([[1.0], rng.normal(size=N_INPUTS - 1)])
    r = rng.normal(size=2)
    from dataclasses import replace
    g0 = replace(g, e_modification=0.0)
    dw, dv = weight_rates(g0, w, v, x, r)
    grad_v = central_difference(lambda vv: objective(w, vv, x, r), v)
    np.testing.assert_allclose(dv, g.g_gain * grad_v, atol=1e-7)
    grad_w = central_difference(lambda ww: objective(ww, v, x, r), w)
    # (34) = F (dr^T f/dW  -  sigma' V^T x r^T): add the correction term back
    z = v.T @ x
    sig = 1 / (1 + np.exp(-z))
    correction = np.concatenate([[0.0], sig * (1 - sig) * z])
    np.testing.assert_allclose(dw + g.f_gain * np.outer(correction, r), g.f_gain * grad_w,
                               atol=1e-7)


def test_e_modification_shrinks_weights(paper, rng):
    g = design(paper).nnpd
    w = rng.normal(size=(g.n_hidden + 1, 2))
    v = rng.normal(size=(N_INPUTS, g.n_hidden))
    x = np.zeros(N_INPUTS)
    x[0] = 1.0
    r = np.array([0.3, -0.4])
    from dataclasses import replace
    dw_k, dv_k = weight_rates(g, w, v, x, r)
    dw_0, dv_0 = weight_rates(replace(g, e_modification=0.0), w, v, x, r)
    np.testing.assert_allclose(dw_k - dw_0, -g.f_gain * g.e_modification * 0.5 * w)
    np.testing.assert_allclose(dv_k - dv_0, -g.g_gain * g.e_modification * 0.5 * v)


def test_with_zero_output_weights_the_nnpd_is_its_pd_part(paper):
    g = design(paper).nnpd
    angles = np.array([-0.1, 0.05, 0.2])
    ref_pos, ref_vel, ref_acc = np.array([0.1, 0.3]), np.array([0.02, -0.05]), np.zeros(2)
    state = NnpdState.initial(g, angles)
    state = NnpdState(DerivativeState(angles, np.zeros(3)), state.w, state.v)
    _, out = nnpd_step(g, state, angles, ref_pos, ref_vel, ref_acc, 0.01)
    np.testing.assert_array_equal(out.nn_torque_n_m, 0.0)
    e = ref_pos - angles[[0, 2]]
    r = ref_vel + g.lambda_per_s * e  # rates estimated 0
    z_norm = 0.0
    tau = g.kd_n_m_s_per_rad * r + g.robust_gain * (z_norm + g.weight_bound) * r
    kf_la = g.thrust_per_volt_n_per_v * g.arm_body_m
    t_bar = np.array([kf_la * np.cos(angles[1]), -kf_la * np.sin(angles[1]) * np.cos(angles[0])])
    v_sum = t_bar @ tau / (t_bar @ t_bar)
    v_diff = g.kp_roll_volts_per_rad * (-g.roll_ref_rad_per_rad_s * r[1] - angles[1])
    expected = np.clip([(v_sum + v_diff) / 2, (v_sum - v_diff) / 2], -5, 5)
    np.testing.assert_allclose(out.volts, expected, rtol=1e-12)


def test_nn_input_layout():
    x = nn_input(np.array([1.0, 2.0]), np.array([3.0, 4.0]), np.array([5.0, 6.0]),
                 np.array([7.0, 8.0]), np.array([9.0, 10.0]))
    np.testing.assert_array_equal(x, [1, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10])
