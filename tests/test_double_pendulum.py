"""The double inverted pendulum plant and the optional SOL levers added for it."""

import numpy as np
import pytest
import scipy.linalg as sla

from solcasadi import bases as B
from solcasadi.controller import SOLController
from solcasadi.exceptions import ParameterError
from solcasadi.identify import OnlineIdentifier, stlsq
from solcasadi.problem import SOLProblem
from solcasadi.simulate import simulate
from solcasadi.runs import trajectory_summary
from solcasadi.systems import get_system
from solcasadi.systems import double_pendulum as dp
from conftest import flat_settings
from solcasadi.exceptions import DimensionError
from solcasadi.settings import FifoDatabase, Identification


def _numpy_rhs(x, u):
    """The paper's ẋ = [ẏ; M⁻¹f] evaluated independently with numpy (damping on the rates)."""
    m, m1, m2, l1, l2, d1, d2, d3, g = 6.0, 3.0, 1.0, 1.0, 2.0, 10.0, 1.0, 0.5, 9.8
    q, t1, t2, qd, t1d, t2d = x
    M = np.array([
        [m + m1 + m2, l1 * (m1 + m2) * np.cos(t1), m2 * l2 * np.cos(t2)],
        [l1 * (m1 + m2) * np.cos(t1), l1 ** 2 * (m1 + m2), l1 * l2 * m2 * np.cos(t1 - t2)],
        [m2 * l2 * np.cos(t2), l1 * l2 * m2 * np.cos(t1 - t2), l2 ** 2 * m2],
    ])
    f = np.array([
        l1 * (m1 + m2) * t1d ** 2 * np.sin(t1) + m2 * l2 * t2d ** 2 * np.sin(t2) - d1 * qd + u,
        -l1 * l2 * m2 * t2d ** 2 * np.sin(t1 - t2) + g * (m1 + m2) * l1 * np.sin(t1) - d2 * t1d,
        l1 * l2 * m2 * t1d ** 2 * np.sin(t1 - t2) + g * l2 * m2 * np.sin(t2) - d3 * t2d,
    ])
    return np.r_[qd, t1d, t2d, np.linalg.solve(M, f)]


def test_registered():
    s = get_system("double_pendulum")
    assert s.name == "double_pendulum"
    assert (s.n, s.m, s.problem().p) == (6, 1, 13)
    assert np.allclose(np.diag(s.Q), [15, 15, 15, 1, 1, 1]) and s.R[0] == 1.0


def test_plant_matches_independent_numpy():
    f = get_system("double_pendulum").f()
    rng = np.random.default_rng(0)
    for _ in range(20):
        x = rng.uniform([-2, -1.5, -1.5, -3, -3, -3], [2, 1.5, 1.5, 3, 3, 3])
        u = rng.uniform(-50, 50)
        np.testing.assert_allclose(np.asarray(f(x, [u])).ravel(), _numpy_rhs(x, u), rtol=1e-11, atol=1e-11)


def test_linearisation_input_coefficients_and_damping():
    A, Bm = dp.linearization()
    # with the paper's masses the input enters as ±1/m (m = 6 kg), not the ±5 of eq. double_id
    np.testing.assert_allclose(Bm.ravel(), [0, 0, 0, 1 / 6, -1 / 6, 0], atol=1e-12)
    # the damping reading: -d2 on θ̇1 shows up as -0.5 x5 in ẋ5 (paper's identified model: -0.598 x5)
    assert A[4, 4] == pytest.approx(-0.5, abs=1e-12)
    assert A[4, 1] == pytest.approx(19.6, abs=1e-12)
    assert np.max(np.linalg.eigvals(A).real) == pytest.approx(4.163, abs=1e-3)   # unstable upright


def test_lqr_baseline_regulates_from_the_initial_set():
    s = dp.system(0.1)
    x0 = s.sample_x0(3)
    assert np.all(np.abs(x0[1:3]) <= 0.1) and np.all(x0[[0, 3, 4, 5]] == 0)
    tr = simulate(s.plant(), s.lqr(), x0, 20.0, h=0.005, domain=s.domain)   # the cart returns slowly
    assert trajectory_summary(s, tr)["regulated"]


# --- the optional mechanisms ---------------------------------------------------------

def _data(seed=0, N=200, K=5, n=2):
    rng = np.random.default_rng(seed)
    T = rng.normal(size=(N, K))
    Xi = rng.normal(size=(n, K))
    return T, Xi, T @ Xi.T


def test_stlsq_columns_mask_fits_only_those_columns():
    T, _, Y = _data()
    cols = np.array([True, False, True, True, False])
    Xi = stlsq(T.T @ T, T.T @ Y, 0.0, columns=cols)
    assert np.all(Xi[:, ~cols] == 0)
    ref = np.linalg.lstsq(T[:, cols], Y, rcond=None)[0].T
    np.testing.assert_allclose(Xi[:, cols], ref, rtol=1e-9, atol=1e-10)


def test_observe_weight_is_weighted_least_squares():
    T, _, Y = _data(N=50)
    w = np.linspace(0.1, 2.0, len(T))
    a = OnlineIdentifier(2, 5, Identification(threshold=0.0, min_samples=1, admit_tol=0.0), FifoDatabase(capacity=100))
    for t, y, wi in zip(T, Y, w):
        a.observe(t, y, wi)
    np.testing.assert_allclose(a.db.G, (T * w[:, None]).T @ T, rtol=1e-12)


def test_columns_hold_for_the_whole_run():
    T, _, Y = _data(N=60)
    cols = np.array([True, True, False, False, False])
    ident = Identification(threshold=0.0, min_samples=10, admit_tol=0.0)
    whole = OnlineIdentifier(2, 5, ident, FifoDatabase(capacity=100), columns=cols)
    for t, y in zip(T, Y):
        whole.observe(t, y)
    whole.fit()
    assert np.all(whole.Xi[:, 2:] == 0) and np.all(whole.Xi[:, :2] != 0)
    with pytest.raises(DimensionError, match="columns"):
        OnlineIdentifier(2, 5, ident, FifoDatabase(capacity=100), columns=np.ones(3, bool))


def _dp_problem_all_states():
    """The double pendulum's problem without its invariant cart position (the classes' own masks)."""
    s = dp.system()
    return SOLProblem(dp.make_bases(), 1, s.Q, s.R, s.gamma)


def test_model_class_linear_mask_on_the_double_pendulum():
    pr = _dp_problem_all_states()
    c = SOLController(pr, flat_settings(model_class="linear"))
    mask = c.identifier.columns
    names = pr.bases.names
    chosen = [names[i] if i < pr.p else names[i - pr.p] + "*u" for i in np.flatnonzero(mask)]
    assert chosen == ["x1", "x2", "x3", "x4", "x5", "x6", "1*u"]
    with pytest.raises(ParameterError, match="model_class"):
        flat_settings(model_class="quadratic")


def test_model_class_odd_keeps_the_columns_of_an_odd_model():
    # {1, x, x²} on the double pendulum: x_i in W, 1·u and x_i²·u in W_j (odd in (x, u))
    pr = _dp_problem_all_states()
    mask = SOLController(pr, flat_settings(model_class="odd")).identifier.columns
    names = pr.bases.names
    chosen = [names[i] if i < pr.p else names[i - pr.p] + "*u" for i in np.flatnonzero(mask)]
    assert chosen == ["x1", "x2", "x3", "x4", "x5", "x6", "1*u"] + [f"x{i}^2*u" for i in range(1, 7)]
    # parity is read off the bases numerically: sin and x³ are odd, cos even, x² even
    sc = get_system("cartpole")
    sc.invariant_states = ()            # every state's bases, so that both parities of each appear
    pc = sc.problem()
    mc = SOLController(pc, flat_settings(model_class="odd")).identifier.columns
    nc = pc.bases.names
    w = [nc[i] for i in np.flatnonzero(mc[:pc.p])]
    wu = [nc[i] for i in np.flatnonzero(mc[pc.p:])]
    assert all(nm.startswith(("x", "sin")) and "^2" not in nm for nm in w) and len(w) == 12
    assert "1" in wu and all(not nm.startswith("sin") and "^3" not in nm for nm in wu) and len(wu) == 9
    # the check is numeric, so a model on it is odd: f(-x, -u) = -f(x, u) for random Ξ on the mask
    rng = np.random.default_rng(1)
    Xi = rng.normal(size=(pr.n, pr.K)) * mask
    x, u = rng.normal(size=6), rng.normal(size=1)
    f = lambda x, u: np.asarray(pr.model(x, u, Xi)).ravel()  # noqa: E731
    np.testing.assert_allclose(f(-x, -u), -f(x, u), rtol=1e-12, atol=1e-12)
    with pytest.raises(ParameterError, match="odd.*even"):
        SOLController(SOLProblem(B.linear(2), 1, np.eye(2), [1.0]), flat_settings(model_class="odd"))


def test_model_class_odd_identifies_an_input_gain_that_varies_with_the_state():
    # an odd plant ẋ1 = x2, ẋ2 = -2 x1 - 0.5 x2 + (1 + 0.8 x1²) u on Φ = {1, x, x²}: the odd class
    # holds it exactly (x1²·u is one of its columns), so STLSQ recovers it; the linear class
    # cannot, and its fit of the linear coefficients is biased by the missing term
    bases = B.constant(2) + B.linear(2) + B.monomials(2, [2])
    pr = SOLProblem(bases, 1, np.eye(2), [1.0])
    rng = np.random.default_rng(3)
    X, U = rng.uniform(-1, 1, (400, 2)), rng.uniform(-2, 2, (400, 1))
    Y = np.column_stack([X[:, 1], -2 * X[:, 0] - 0.5 * X[:, 1] + (1 + 0.8 * X[:, 0] ** 2) * U[:, 0]])
    names = list(bases.names) + [nm + "*u" for nm in bases.names]
    fits = {}
    for model in ("odd", "linear"):
        ident = SOLController(pr, flat_settings(model_class=model, threshold=0.01,
                                             admit_tol=0.0, min_samples=50, capacity=1000)).identifier
        for x, u, y in zip(X, U, Y):
            ident.observe(np.asarray(pr.theta(x, u)).ravel(), y, record=np.r_[x, u])
        assert ident.fit()
        fits[model] = {nm: ident.Xi[1, k] for k, nm in enumerate(names)}
        assert np.all(ident.Xi[:, ~ident.columns] == 0)
    odd = fits["odd"]
    want = {"x1": -2.0, "x2": -0.5, "1*u": 1.0, "x1^2*u": 0.8}
    for nm, v in odd.items():
        assert abs(v - want.get(nm, 0.0)) < 1e-8, (nm, v)
    lin = fits["linear"]
    assert abs(lin["1*u"] - 1.0) > 0.1          # the x1²·u term lands on the constant input gain


def test_warm_start_converges_to_the_riccati_solution():
    # linear model ẋ = A x + b u on Φ = {1, x}: the P-ODE's forward limit on the x block is the
    # ARE solution of (A − γ/2 I, b, Q, R); the entries of the constant basis stay 0
    A = np.array([[0.0, 1.0], [2.0, -0.5]])
    b = np.array([0.0, 1.0])
    Q, R, gamma = np.diag([1.0, 0.5]), np.array([[2.0]]), 0.1
    pr = SOLProblem(B.constant(2) + B.linear(2), 1, Q, R, gamma)
    c = SOLController(pr, flat_settings(p_warm_time=30.0, p_warm_step=0.02))
    Xi = np.zeros((2, 6))
    Xi[:, 1:3] = A          # W on x1, x2
    Xi[:, 3] = b            # W_1 on the constant basis: b u
    c.identifier.Xi = Xi
    c._warm_start(np.array([0.3, -0.2]))
    P_are = sla.solve_continuous_are(A - gamma / 2 * np.eye(2), b[:, None], Q, R)
    np.testing.assert_allclose(c.P[1:, 1:], P_are, rtol=1e-6)
    np.testing.assert_allclose(c.P[0], 0.0, atol=1e-12)
    assert c.stats.extra["warm_starts"] == 1


def test_a_warm_start_longer_than_its_chunk_goes_on_at_the_next_control_updates():
    """With warm_chunk updates a control update, the 1 500 updates of the warm start above take
    ceil(1500 / chunk) control updates, each at most chunk updates, and end at the same P."""
    A = np.array([[0.0, 1.0], [2.0, -0.5]])
    b = np.array([0.0, 1.0])
    pr = SOLProblem(B.constant(2) + B.linear(2), 1, np.diag([1.0, 0.5]), np.array([[2.0]]), 0.1)
    Xi = np.zeros((2, 6))
    Xi[:, 1:3], Xi[:, 3] = A, b
    whole = SOLController(pr, flat_settings(p_warm_time=30.0, p_warm_step=0.02))
    whole.identifier.Xi = Xi
    whole._warm_start(np.array([0.3, -0.2]))
    c = SOLController(pr, flat_settings(p_warm_time=30.0, p_warm_step=0.02))
    c.identifier.Xi = Xi
    c._pupdate.warm_chunk = 400
    calls, made = 0, []
    advance = c._pupdate.advance
    c._pupdate.advance = lambda *a, **k: (made.append(1), advance(*a, **k))[1]
    c._warm_pending = True
    while c._warm_pending:
        before = len(made)
        c._warm_start(np.array([0.3, -0.2]))
        calls += 1
        assert len(made) - before <= 400
        assert c.stats.extra.get("warm_starts", 0) == (0 if c._warm_pending else 1)
    assert calls == 4 and len(made) == 1500
    np.testing.assert_allclose(c.P, whole.P, rtol=1e-12, atol=1e-14)


def test_the_cart_position_is_declared_invariant_and_the_plant_ignores_it():
    import casadi as ca
    s = dp.system()
    assert s.invariant_states == (0,) and s.problem().invariant_states == (0,)
    x, u = ca.SX.sym("x", 6), ca.SX.sym("u", 1)
    assert not ca.depends_on(dp.dynamics(x, u), x[0]) and ca.depends_on(dp.dynamics(x, u), x[3])
    mask = SOLController(s.problem(), s.settings).identifier.columns
    names = s.problem().bases.names
    p = len(names)
    assert not mask[names.index("x1")] and not mask[p + names.index("x1^2")]
