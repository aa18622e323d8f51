"""The SOL problem: P-ODE, control law and value against the paper's formulas and the ARE."""

import control
import numpy as np
import pytest

import solcasadi as sc
from solcasadi import bases as B


def _random_unstable(n, m, seed):
    rng = np.random.default_rng(seed)
    while True:
        A = rng.normal(size=(n, n))
        if np.linalg.eigvals(A).real.max() > 0.2:
            return A, rng.normal(size=(n, m))


@pytest.mark.parametrize("gamma", [0.0, 0.3])
@pytest.mark.parametrize("seed", [0, 1])
def test_linear_system_converges_to_are(gamma, seed):
    """Φ = [x, 1]: the x-block of forward-integrated P is the ARE solution of (A − γ/2 I, B, Q, R)."""
    n, m = 3, 2
    A, Bm = _random_unstable(n, m, seed)
    Q = np.diag([1.0, 2.0, 0.5])
    r = np.array([0.7, 1.5])
    pr = sc.SOLProblem(B.linear(n) + B.constant(n), m, Q, r, gamma=gamma)
    p = pr.p
    Xi = np.zeros((n, pr.K))
    Xi[:, :n] = A
    for j in range(m):
        Xi[:, p * (j + 1) + n] = Bm[:, j]     # B u_j enters through the constant basis times u_j
    P = np.zeros((p, p))
    x = np.random.default_rng(seed).normal(size=n)   # any x: for Φ=[x,1] the ODE is state independent
    step = pr.stepper(5)
    for _ in range(600):
        P = step(x, P, Xi, 0.05)[0].full()
    _, S, _ = control.lqr(A - gamma / 2 * np.eye(n), Bm, Q, np.diag(r))
    rel = np.abs(P[:n, :n] - S).max() / np.abs(S).max()
    assert rel < 1e-6
    assert np.abs(P[n:, :]).max() < 1e-12


def _numpy_formulas(bases, m, Qbar, r, gamma, x, P, Xi):
    f = bases.function()
    import casadi as ca
    J = ca.Function("J", [bases.x], [bases.jacobian])
    phi = f(x).full().ravel()
    G = J(x).full()
    p = len(phi)
    W = Xi[:, :p]
    Wj = [Xi[:, p * (j + 1):p * (j + 2)] for j in range(m)]
    S = sum(np.outer(Wj[j] @ phi, Wj[j] @ phi) / r[j] for j in range(m))
    Pdot = Qbar + P @ G @ W + W.T @ G.T @ P - gamma * P - P @ G @ S @ G.T @ P
    u = np.array([-phi @ P @ G @ Wj[j] @ phi / r[j] for j in range(m)])
    V = phi @ P @ phi
    return Pdot, u, V


def test_symbolic_equals_paper_formulas():
    rng = np.random.default_rng(7)
    n, m = 3, 2
    # linear bases deliberately not first
    bases = B.sin(n) + B.cross(n) + B.linear(n) + B.constant(n) + B.power(n, 2)
    Q = np.array([[2.0, 0.3, 0.0], [0.3, 1.0, 0.1], [0.0, 0.1, 0.5]])
    r = np.array([0.5, 3.0])
    pr = sc.SOLProblem(bases, m, Q, r, gamma=0.2)
    li = pr.linear_indices
    assert li == [6, 7, 8]
    np.testing.assert_array_equal(pr.Qbar[np.ix_(li, li)], Q)
    assert np.count_nonzero(pr.Qbar) == np.count_nonzero(Q)
    for _ in range(10):
        x = rng.normal(size=n)
        A = rng.normal(size=(pr.p, pr.p))
        P = A + A.T
        Xi = rng.normal(size=(n, pr.K))
        Pdot, u, V = _numpy_formulas(bases, m, pr.Qbar, r, 0.2, x, P, Xi)
        got = pr.rhs(x, P, Xi).full()
        assert np.abs(got - Pdot).max() <= 1e-12 * np.abs(Pdot).max()
        np.testing.assert_allclose(pr.control(x, P, Xi).full().ravel(), u, rtol=1e-12, atol=1e-12 * np.abs(u).max())
        assert float(pr.value(x, P)) == pytest.approx(V, rel=1e-12)


def test_rk4_is_four_stage_runge_kutta():
    rng = np.random.default_rng(3)
    pr = sc.SOLProblem(B.linear(2) + B.sin(2), 1, np.eye(2), 1.0, gamma=0.1)
    x, Xi = rng.normal(size=2), rng.normal(size=(2, pr.K))
    P = np.eye(pr.p) * 0.1
    dt = 0.01
    f = lambda P_: pr.rhs(x, P_, Xi).full()  # noqa: E731
    k1 = f(P); k2 = f(P + dt / 2 * k1); k3 = f(P + dt / 2 * k2); k4 = f(P + dt * k3)
    ref = P + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    np.testing.assert_allclose(pr.rk4(x, P, Xi, dt).full(), 0.5 * (ref + ref.T), rtol=1e-13, atol=1e-15)


@pytest.mark.parametrize("kwargs, exc, match", [
    (dict(R=0.0), sc.ParameterError, "R must be positive"),
    (dict(R=-2.0), sc.ParameterError, "R must be positive"),
    (dict(R=[1.0, 2.0]), sc.DimensionError, "R must have 1"),
    (dict(R=[[1.0]], Q=np.diag([1.0, -1.0])), sc.ParameterError, "positive semi-definite"),
    (dict(Q=[[1.0, 2.0], [0.0, 1.0]]), sc.ParameterError, "symmetric"),
    (dict(Q=np.eye(3)), sc.DimensionError, r"Q must have shape \(2, 2\)"),
    (dict(Q=[[np.nan, 0], [0, 1]]), sc.ParameterError, "Q must be finite"),
    (dict(gamma=-0.1), sc.ParameterError, "gamma"),
    (dict(x_ref=[1.0]), sc.DimensionError, "x_ref"),
    (dict(m=0), sc.ParameterError, "m"),
    (dict(R="a"), sc.ArgumentError, "R must be a number"),
])
def test_bad_arguments_name_the_problem(kwargs, exc, match):
    args = dict(bases=B.linear(2) + B.sin(2), m=1, Q=np.eye(2), R=1.0)
    args.update(kwargs)
    with pytest.raises(exc, match=match):
        sc.SOLProblem(**args)


def test_r_as_diagonal_matrix_and_off_diagonal_refused():
    pr = sc.SOLProblem(B.linear(2), 2, np.eye(2), np.diag([1.0, 4.0]))
    np.testing.assert_array_equal(pr.r, [1.0, 4.0])
    with pytest.raises(sc.ParameterError, match="diagonal"):
        sc.SOLProblem(B.linear(2), 2, np.eye(2), [[1.0, 0.1], [0.1, 1.0]])
