import numpy as np

from heli_core.reference import CircleReference


def test_reference_starts_at_the_initial_posture_at_rest(paper):
    ref = paper.reference()
    pos, vel, acc = ref.sample(0.0)
    np.testing.assert_allclose(pos, np.deg2rad([-27.0, 0.0]))
    np.testing.assert_allclose(vel, 0.0, atol=1e-15)


def test_derivatives_match_finite_differences(paper):
    ref = paper.reference()
    t = np.linspace(0.01, 39.0, 400)
    h = 1e-5
    p1, v1, _ = ref.sample(t + h)
    p0, v0, _ = ref.sample(t - h)
    _, vel, acc = ref.sample(t)
    np.testing.assert_allclose(vel, (p1 - p0) / (2 * h), atol=1e-7)
    np.testing.assert_allclose(acc, (v1 - v0) / (2 * h), atol=1e-6)


def test_after_the_lead_in_it_is_a_circle():
    ref = CircleReference(np.deg2rad(20), np.deg2rad(20), 20.0, 0.0, 0.0, 5.0, np.deg2rad(-27),
                          0.0)
    pos, _, _ = ref.sample(np.linspace(5.0, 40.0, 500))
    np.testing.assert_allclose(np.hypot(pos[:, 0], pos[:, 1]), np.deg2rad(20), rtol=1e-12)


def test_two_radii_make_an_ellipse_in_the_angles():
    ref = CircleReference(np.deg2rad(10), np.deg2rad(4), 30.0, np.deg2rad(5), np.deg2rad(2),
                          0.0, np.deg2rad(-5), np.deg2rad(2))
    pos, _, _ = ref.sample(np.linspace(0.0, 30.0, 301))
    u = (pos[:, 0] - np.deg2rad(5)) / np.deg2rad(10)
    v = (pos[:, 1] - np.deg2rad(2)) / np.deg2rad(4)
    np.testing.assert_allclose(u**2 + v**2, 1.0, rtol=1e-12)
