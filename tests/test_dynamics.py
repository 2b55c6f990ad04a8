import numpy as np
from scipy.integrate import solve_ivp

from drake_homogame.dynamics import rollout, unicycle_derivatives, unicycle_step, unicycle_step_with_jacobians


def test_step_is_the_exact_flow_of_the_ode():
    rng = np.random.default_rng(0)
    for _ in range(20):
        x = rng.uniform(-3, 3, 3)
        u = np.array([rng.uniform(0, 0.55), rng.uniform(-2, 2)])
        sol = solve_ivp(lambda t, s: unicycle_derivatives(s, u), (0, 0.1), x, rtol=1e-11, atol=1e-12)
        np.testing.assert_allclose(unicycle_step(x, u, 0.1), sol.y[:, -1], atol=1e-9)


def test_step_with_zero_turn_rate_is_straight():
    np.testing.assert_allclose(unicycle_step(np.array([1.0, 2.0, np.pi / 2]), np.array([0.5, 0.0]), 0.1),
                               [1.0, 2.05, np.pi / 2], atol=1e-12)


def test_jacobians_match_finite_differences():
    rng = np.random.default_rng(1)
    X = rng.uniform(-2, 2, (5, 3))
    U = np.column_stack([rng.uniform(0, 0.55, 5), np.r_[0.0, 1e-5, rng.uniform(-0.5, 0.5, 3)]])
    _, jx, ju = unicycle_step_with_jacobians(X, U, 0.1)
    h = 1e-7
    for n in range(5):
        for c in range(3):
            d = np.zeros(3); d[c] = h
            fd = (unicycle_step(X[n] + d, U[n], 0.1) - unicycle_step(X[n] - d, U[n], 0.1)) / (2 * h)
            np.testing.assert_allclose(jx[n][:, c], fd, atol=1e-7)
        for c in range(2):
            d = np.zeros(2); d[c] = h
            fd = (unicycle_step(X[n], U[n] + d, 0.1) - unicycle_step(X[n], U[n] - d, 0.1)) / (2 * h)
            np.testing.assert_allclose(ju[n][:, c], fd, atol=1e-7)


def test_rollout_lands_where_stepping_one_step_at_a_time_does():
    """``rollout`` computes all steps at once; the states are those of T single steps
    (several agents at once, and straight stretches with omega = 0)."""
    rng = np.random.default_rng(3)
    x0 = rng.uniform(-3, 3, (4, 3))
    U = np.stack([rng.uniform(0, 0.55, (4, 25)), rng.uniform(-2, 2, (4, 25))], axis=-1)
    U[:, 5:9, 1] = 0.0
    X = rollout(x0, U, 0.1)
    stepped = [x0]
    for k in range(25):
        stepped.append(unicycle_step(stepped[-1], U[:, k], 0.1))
    np.testing.assert_allclose(X, np.stack(stepped, axis=1), rtol=0, atol=1e-12)
    assert X.shape == (4, 26, 3)
