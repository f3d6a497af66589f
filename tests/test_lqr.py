import numpy as np
import pytest

from heli_core.config import ConfigError
from heli_core.lqr import (
    STATE_NAMES,
    design_lqr,
    linearize,
    lqr_gain,
    weights_in_internal_order,
)
from heli_core.model import Friction, Rig, accelerations


def test_linearization_equals_finite_difference_jacobian(params):
    rig = Rig.from_params(params)
    fr = Friction((0.02, 0.007, 0.02), (0.0, 0.0, 0.0))  # Coulomb has no derivative at rest
    for elevation in (0.0, 0.3):
        a, b, u0 = linearize(rig, fr, elevation)
        x0 = np.array([elevation, 0.0, 0.0, 0.0, 0.0, 0.0])

        def f(x, u):
            return np.concatenate([x[3:], accelerations(rig, fr, x[:3], x[3:], u)])
        h = 1e-6
        a_fd = np.stack([(f(x0 + h * e, u0) - f(x0 - h * e, u0)) / (2 * h) for e in np.eye(6)],
                        axis=1)
        b_fd = np.stack([(f(x0, u0 + h * e) - f(x0, u0 - h * e)) / (2 * h) for e in np.eye(2)],
                        axis=1)
        np.testing.assert_allclose(a, a_fd, atol=1e-7)
        np.testing.assert_allclose(b, b_fd, atol=1e-7)


def test_scalar_lqr_has_the_closed_form_gain():
    for q, r in ((1.0, 1.0), (4.0, 0.25), (10.0, 3.0)):
        k = lqr_gain(np.zeros((1, 1)), np.ones((1, 1)), np.array([[q]]), np.array([[r]]))
        assert k[0, 0] == pytest.approx(np.sqrt(q / r), rel=1e-10)


def test_double_integrator_lqr_has_the_closed_form_gain():
    q1, q2, r = 9.0, 2.0, 0.5
    k = lqr_gain(np.array([[0.0, 1.0], [0.0, 0.0]]), np.array([[0.0], [1.0]]),
                 np.diag([q1, q2]), np.array([[r]]))
    k1 = np.sqrt(q1 / r)
    np.testing.assert_allclose(k[0], [k1, np.sqrt(q2 / r + 2 * k1)], rtol=1e-10)


def test_paper_design_is_stable_and_symmetric(paper):
    from heli_core.design import design
    d = design(paper)
    assert np.all(d.lqr.closed_loop_poles.real < 0)
    k = d.lqr.k
    # elevation columns equal for both motors, roll/travel columns opposite
    np.testing.assert_allclose(k[0, [0, 3, 6]], k[1, [0, 3, 6]])
    np.testing.assert_allclose(k[0, [1, 2, 4, 5, 7]], -k[1, [1, 2, 4, 5, 7]])


def test_state_order_moves_the_weights():
    quanser = weights_in_internal_order(tuple(range(1, 9)), STATE_NAMES)
    np.testing.assert_array_equal(np.diag(quanser), np.arange(1, 9))
    swapped = ("phi", "theta") + STATE_NAMES[2:]
    other = weights_in_internal_order(tuple(range(1, 9)), swapped)
    assert np.diag(other)[0] == 2 and np.diag(other)[1] == 1
    with pytest.raises(ConfigError, match="q_state_order"):
        weights_in_internal_order(tuple(range(1, 9)), ("theta",) * 8)


def test_bad_weights_are_rejected(params):
    rig = Rig.from_params(params)
    with pytest.raises(ConfigError, match="R needs 2 weights > 0"):
        design_lqr(rig, Friction(), (1.0,) * 8, STATE_NAMES, (5.0, 0.0))
    with pytest.raises(ConfigError, match="Q needs 8"):
        design_lqr(rig, Friction(), (1.0,) * 7, STATE_NAMES, (5.0, 5.0))
