"""solcasadi.pupdate: the exact P update against fine-step RK4 and the ARE; the stiff cases."""

import control
import numpy as np
import pytest
import scipy.linalg as sla

import solcasadi as sc
from solcasadi import bases as B
from solcasadi.fastcall import FastFunction
from solcasadi.pupdate import PUpdate, exact_functions


def _fine_rk4(pr, x, P, Xi, dt, hl=0.01):
    """RK4 with substeps so fine that |λ h| <= hl on the stiffness bound (error ~ hl⁴, far below 1e-6)."""
    rk4 = FastFunction(pr.rk4)
    rho = float(pr.stiffness(x, P, Xi))
    n = max(1, int(np.ceil(dt * max(rho, 1.0) / hl)))
    for _ in range(n):
        P = rk4(x, P, Xi, dt / n)[0].copy()
    return P


def _case(seed, p_scale=1.0):
    rng = np.random.default_rng(seed)
    pr = sc.SOLProblem(B.constant(2) + B.linear(2) + B.sin(2), 1, np.diag([1.0, 2.0]), 0.5, gamma=0.1)
    Xi = rng.normal(size=(2, pr.K))
    x = rng.normal(size=2) * 0.5
    L = rng.normal(size=(pr.p, pr.p))
    return pr, x, p_scale * L @ L.T, Xi


@pytest.mark.parametrize("seed", [0, 1, 2])
@pytest.mark.parametrize("dt", [0.01, 0.1, 1.0])
def test_exact_agrees_with_fine_step_rk4(seed, dt):
    pr, x, P, Xi = _case(seed, 0.1)
    up = PUpdate(pr, "exact")
    Pe, u, V, rho = up.advance(x, P, Xi, dt)
    Pr = _fine_rk4(pr, x, P, Xi, dt)
    assert np.abs(Pe - Pr).max() <= 1e-6 * np.abs(Pr).max()
    # the outputs are those of sol_update at P_next
    np.testing.assert_allclose(u, np.asarray(pr.control(x, Pe, Xi)).ravel(), rtol=1e-12, atol=1e-12)
    assert V == pytest.approx(float(pr.value(x, Pe)), rel=1e-12)
    assert rho == pytest.approx(float(pr.stiffness(x, Pe, Xi)), rel=1e-12)
    if dt == 1.0:
        assert up.last_work > 0              # the doubling path is exercised


@pytest.mark.parametrize("name", ["pendulum", "lorenz"])
def test_exact_agrees_with_rk4_on_a_recorded_benchmark_run(name):
    """Along a learning run of a benchmark (Lorenz's early models make the P-ODE stiff): every 50th
    recorded (x, Ξ, P) advanced by the exact update and by fine-step RK4."""
    sy = sc.get_system(name)
    ctrl = sy.controller()
    plant = sy.plant()
    x = np.array(sy.paper_x0[0] if sy.paper_x0 else sy.sample_x0(0), float)
    pr = ctrl.problem
    up = PUpdate(pr, "exact")
    dt = sy.settings.control_every * sy.settings.h * sy.settings.p_speed
    checked, stiff = 0, 0.0
    for k in range(600):
        u = ctrl.step(x)
        if k % 25 == 24 and ctrl.identifier.has_model:
            xt = x - pr.x_ref
            Pe = up.advance(xt, ctrl.P, ctrl.Xi, dt)[0]
            Pr = _fine_rk4(pr, xt, ctrl.P, ctrl.Xi, dt)
            assert np.abs(Pe - Pr).max() <= 1e-6 * np.abs(Pr).max(), k
            checked += 1
            stiff = max(stiff, dt * float(pr.stiffness(xt, ctrl.P, ctrl.Xi)))
        x = np.asarray(plant.step(x, u, k * sy.settings.h, sy.settings.h)[0]).ravel()
    assert checked >= 10
    if name == "lorenz":         # some checked updates are ones where RK4 needs more than p_substeps
        assert stiff > 2.5 * sy.settings.p_substeps


@pytest.mark.parametrize("gamma", [0.0, 0.1])
def test_exact_reaches_the_are_solution_of_a_linear_system(gamma):
    """Φ = x, ẋ = A x + B u: the forward Riccati flow from P = 0 tends to the stabilising ARE solution of
    (A − γ/2 I, B, Q, R); one exact update over a long interval gets there (many doublings), and so do
    many short ones."""
    A = np.array([[0.0, 1.0, 0.0], [3.0, -0.2, 1.0], [0.0, 0.0, -1.0]])
    b = np.array([0.0, 1.0, 0.5])
    Q, R = np.diag([1.0, 0.5, 2.0]), 2.0
    pr = sc.SOLProblem(B.linear(3), 1, Q, R, gamma)
    Xi = np.hstack([A, np.diag(b)])          # W = A (on x), W_1 = diag(b): g = G W_1 Φ = b ⊙ x
    x = np.array([1.0, 1.0, 1.0])            # so that g = b
    S = control.care(A - gamma / 2 * np.eye(3), b[:, None], Q, np.array([[R]]))[0]
    up = PUpdate(pr, "exact")
    P = up.advance(x, np.zeros((3, 3)), Xi, 200.0)[0]
    assert up.last_work >= 8
    np.testing.assert_allclose(P, S, rtol=1e-9, atol=1e-9 * np.abs(S).max())
    P = np.zeros((3, 3))
    for _ in range(3000):
        P = up.advance(x, P, Xi, 0.01)[0]
    np.testing.assert_allclose(P, S, rtol=1e-8, atol=1e-8 * np.abs(S).max())
    np.testing.assert_allclose(P, sla.solve_continuous_are(A - gamma / 2 * np.eye(3), b[:, None], Q, [[R]]),
                               rtol=1e-8)


def test_exact_functions_match_a_scipy_matrix_exponential():
    """Base + doublings + apply against P(dt) = (E21 + E22 P0)(E11 + E12 P0)⁻¹, E = scipy expm(H dt)."""
    pr, x, P, Xi = _case(4, 0.1)
    fs = exact_functions(pr)
    G, W, g, _ = (np.asarray(a) for a in pr.terms(x, Xi))
    A = G @ W - pr.gamma / 2 * np.eye(pr.p)
    N = g @ np.diag(1 / pr.r) @ g.T
    H = np.block([[-A, N], [pr.Qbar, A.T]])
    dt = 0.7
    E = sla.expm(H * dt)
    p = pr.p
    want = (E[p:, :p] + E[p:, p:] @ P) @ np.linalg.inv(E[:p, :p] + E[:p, p:] @ P)
    Phi, Nh, Qh, s = fs["p_exact_base"](x, Xi, dt)
    assert int(s) > 0
    for _ in range(int(s)):
        Phi, Nh, Qh = fs["p_double"](Phi, Nh, Qh)
    got = np.asarray(fs["p_exact_apply"](x, P, Xi, Phi, Nh, Qh)[0])
    np.testing.assert_allclose(got, want, rtol=1e-10, atol=1e-10 * np.abs(want).max())


def _frozen(settings, Xi, pr):
    ctrl = sc.SOLController(pr, settings)
    ctrl.identifier.Xi = np.array(Xi, float)
    ctrl.learning = False
    return ctrl


def test_exact_stiff_fixed_point_in_one_step_per_update():
    """The stiff case of tests/test_controller.py (ẋ = 1000 x + x u): the exact update reaches the true
    fixed point with no stiff substeps, retries or resets."""
    pr = sc.SOLProblem(B.linear(1) + B.constant(1), 1, np.eye(1), 1.0)   # Φ = {x, 1}: P's x-x entry is Φ = x's
    ctrl = _frozen(sc.SOLSettings(min_samples=5, capacity=10, p_substeps=1, p_method="exact"),
                   [[1000.0, 0.0, 1.0, 0.0]], pr)
    for _ in range(50):
        ctrl.step([0.5])
    st = ctrl.stats
    assert (st.stiff_updates, st.stiff_retries, st.p_resets) == (0, 0, 0)
    _, S, _ = control.lqr(np.array([[1000.0]]), np.array([[0.5]]), np.eye(1), np.eye(1))
    assert ctrl.P[0, 0] == pytest.approx(S[0, 0], rel=1e-9)


def test_exact_negative_diagonal_case_needs_no_retry():
    """ẋ = 1000 x u: RK4's first step from P = 0 overshoots to a negative diagonal; the exact flow
    keeps P ⪰ 0 and lands on the ARE solution."""
    pr = sc.SOLProblem(B.linear(1) + B.constant(1), 1, np.eye(1), 1.0)   # Φ = {x, 1}: P's x-x entry is Φ = x's
    ctrl = _frozen(sc.SOLSettings(min_samples=5, capacity=10, p_substeps=1, p_method="exact"),
                   [[0.0, 0.0, 1000.0, 0.0]], pr)
    for _ in range(50):
        ctrl.step([0.5])
        assert ctrl.P[0, 0] >= 0
    assert ctrl.stats.stiff_retries == 0 and ctrl.stats.p_resets == 0
    _, S, _ = control.lqr(np.array([[0.0]]), np.array([[500.0]]), np.eye(1), np.eye(1))
    assert ctrl.P[0, 0] == pytest.approx(S[0, 0], rel=1e-9)


def test_exact_absurd_model_resets_and_never_gives_nonfinite_u():
    """The absurd model of tests/test_controller.py (ẋ = 10⁵ x, no input gain): P truly grows like
    e^{2·10⁵ t}; the exact update overflows past p_limit and resets P₀ (no retry: the flow is exact)."""
    pr = sc.SOLProblem(B.linear(2) + B.constant(2), 1, np.eye(2), 1.0)
    huge = np.zeros((2, pr.K))
    huge[:, :2] = [[1e5, 0.0], [0.0, 1e5]]
    ctrl = _frozen(sc.SOLSettings(min_samples=5, capacity=10, p_limit=1e6, p_method="exact"), huge, pr)
    for _ in range(20):
        u = ctrl.step([1.0, -1.0])
        assert np.all(np.isfinite(u))
        assert np.all(np.isfinite(ctrl.P)) and np.abs(ctrl.P).max() <= 1e6
    assert ctrl.stats.p_resets > 0 and ctrl.stats.stiff_retries == 0


def test_rk4_policy_of_the_module_is_the_controllers():
    """PUpdate('rk4') gives bit for bit the controller's P along a stiff frozen run (default bound)."""
    pr = sc.SOLProblem(B.linear(1) + B.constant(1), 1, np.eye(1), 1.0)   # Φ = {x, 1}: P's x-x entry is Φ = x's
    st = sc.SOLSettings(min_samples=5, capacity=10, p_substeps=1)
    ctrl = _frozen(st, [[1000.0, 0.0, 1.0, 0.0]], pr)
    up = PUpdate(pr, "rk4", substeps=1, limit=st.p_limit, max_substeps=st.p_max_substeps)
    P, rho = np.zeros((2, 2)), None
    for k in range(20):
        ctrl.step([0.5])
        if k % st.control_every == 0:
            P, _, _, rho = up.advance(np.array([0.5]), P, ctrl.Xi, st.control_every * st.h, rho)
        assert np.array_equal(P, ctrl.P)
    assert ctrl.stats.stiff_updates > 0


def test_bad_method_is_refused():
    pr = sc.SOLProblem(B.linear(1) + B.constant(1), 1, np.eye(1), 1.0)   # Φ = {x, 1}: P's x-x entry is Φ = x's
    with pytest.raises(sc.ParameterError, match="p_method"):
        PUpdate(pr, "euler")
    with pytest.raises(sc.ParameterError, match="p_method"):
        sc.SOLSettings(p_method="euler")


def test_peer_baseline_refits_as_stlsq_and_steps_p_as_rk4():
    """The bench's peer recipe (pysindy STLSQ + solve_ivp RK45) computes what ours computes: the same
    sparse model from the same database, and P over one update close to fine-step RK4 (RK45 runs at
    scipy's default rtol 1e-3)."""
    from solcasadi.experiments.bench import PeerBaseline
    from solcasadi.identify import Database, stlsq
    sy = sc.get_system("lorenz")
    pr, s = sy.problem(), sy.settings
    rng = np.random.default_rng(0)
    K, n = pr.K, pr.n
    Xt = np.zeros((n, K))
    Xt[0, 1], Xt[1, 2], Xt[2, K - 1] = 2.0, -1.5, 0.7
    T = rng.normal(size=(300, K))
    Y = T @ Xt.T + 1e-4 * rng.normal(size=(300, n))
    peer = PeerBaseline(pr, s.threshold, s.ridge)
    Xp = peer.refit(T, Y)
    db = Database(K, n, 300)
    for t, y in zip(T, Y):
        db.add(t, y)
    Xo = stlsq(db.G, db.B, s.threshold, s.ridge)
    Xo = np.asarray(Xo[0] if isinstance(Xo, tuple) else Xo)
    assert np.array_equal(Xp != 0, Xt != 0) and np.array_equal(Xo != 0, Xt != 0)
    np.testing.assert_allclose(Xp, Xo, atol=1e-9)
    x = rng.normal(size=n) * 0.3
    L = rng.normal(size=(pr.p, pr.p)) * 0.1
    P = L @ L.T
    Pp = peer.update(x, P, Xt, 0.01)[0]
    Pr = _fine_rk4(pr, x, P, Xt, 0.01)
    assert np.abs(Pp - Pr).max() <= 1e-3 * np.abs(Pr).max()


# --- the bounded RK4 policy (p_max_substeps) ---------------------------------------------------
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_bounded_rk4_equals_the_unbounded_one_where_no_bound_bites(seed):
    pr, x, P, Xi = _case(seed, 0.1)
    dt = 0.01
    rho = float(pr.stiffness(x, P, Xi))
    assert dt * rho / 2.5 <= 2                            # 2 substeps are stable: the bound is not reached
    a = PUpdate(pr, "rk4", 2).advance(x, P, Xi, dt, rho)
    b = PUpdate(pr, "rk4", 2, max_substeps=8).advance(x, P, Xi, dt, rho)
    np.testing.assert_array_equal(a[0], b[0])


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_bounded_rk4_caps_cost_and_p_time_on_a_stiff_interval(seed):
    """Over an interval needing 64 stable substeps the unbounded policy takes them; the bounded one
    takes 8 and integrates the P-time τ = 8 · 2.5/ρ: the unbounded policy's update over τ, a P ⪰ 0."""
    pr, x, P, Xi = _case(seed, 0.1)
    rho = float(pr.stiffness(x, P, Xi))
    dt = 64 * 2.5 / rho
    free = PUpdate(pr, "rk4", 2)
    free.advance(x, P, Xi, dt, rho)
    assert free.last_work > 8
    st = sc.controller.ControllerStats()
    up = PUpdate(pr, "rk4", 2, max_substeps=8)
    Pn = up.advance(x, P, Xi, dt, rho, st)[0]
    assert up.last_work == 8 and st.capped_updates == 1 and st.p_resets == 0
    tau = 8 * 2.5 / rho
    assert up.last_tau == pytest.approx(tau, rel=1e-15) and tau < dt
    np.testing.assert_array_equal(Pn, free.advance(x, P, Xi, tau, rho)[0])
    assert free.last_work == 8
    assert np.linalg.eigvalsh(Pn).min() > 0


def test_bounded_rk4_below_p_substeps_is_refused():
    pr, x, P, Xi = _case(0)
    with pytest.raises(sc.ParameterError, match="max_substeps"):
        PUpdate(pr, "rk4", 4, max_substeps=2)
    with pytest.raises(ValueError, match=r"p_max_substeps must be >= p_substeps \(4\)"):
        sc.SOLSettings(p_substeps=4, p_max_substeps=2)


def _record_intervals(up):
    """The dt of every ``up.advance`` call from now on (the list fills as the calls are made)."""
    calls, advance = [], up.advance
    up.advance = lambda *a, **k: (calls.append(a[3]), advance(*a, **k))[1]
    return calls


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_warm_start_covers_its_p_time_where_updates_are_capped(seed):
    """A warm start of T in updates of T/2 on a stiff case: each bounded update covers τ < T/2, and
    further updates make up the rest, so the warm start ends where one unbounded flow over T does."""
    pr, x, P, Xi = _case(seed, 0.1)
    rho = float(pr.stiffness(x, P, Xi))
    T = 24 * 2.5 / rho                                   # 8 capped substeps cover 8 · 2.5/ρ = T/3
    up = PUpdate(pr, "rk4", 2, max_substeps=8)
    calls = _record_intervals(up)
    st = sc.controller.ControllerStats()
    Pw, _, stopped = up.warm_start(x, P, Xi, T, T / 2, st)
    assert not stopped and st.p_resets == 0
    assert len(calls) > 2 and st.capped_updates >= 1        # more than ceil(T / (T/2)) = 2 updates
    assert up.last_warm_time == pytest.approx(T, rel=1e-6)
    assert sum(calls) >= T and max(calls) <= T / 2 * (1 + 1e-12)
    Pf = _fine_rk4(pr, x, P, Xi, T)                      # the flow over T
    scale = np.abs(Pf).max()
    assert np.abs(Pw - Pf).max() < 2e-3 * scale          # (the RK4 error of stable, coarse substeps)
    assert np.abs(_fine_rk4(pr, x, P, Xi, 2 * T / 3) - Pf).max() > 0.1 * scale   # what 2 capped updates reach


def test_warm_start_without_capping_is_the_nominal_updates():
    pr, x, P, Xi = _case(0, 0.1)
    rho = float(pr.stiffness(x, P, Xi))
    T = 1.0 / rho                                        # every update well inside 2 stable substeps
    a, b = PUpdate(pr, "rk4", 2, max_substeps=8), PUpdate(pr, "rk4", 2)
    Pa = a.warm_start(x, P, Xi, T, T / 4)[0]
    Pb = P
    rho_b = None
    for _ in range(4):
        Pb, _, _, rho_b = b.advance(x, Pb, Xi, T / 4, rho_b)
    np.testing.assert_array_equal(Pa, Pb)
    assert a.last_warm_time == pytest.approx(T, rel=1e-12)


def test_warm_start_stops_at_its_update_limit():
    from solcasadi.pupdate import WARM_UPDATES_FACTOR
    pr, x, P, Xi = _case(1, 0.1)
    rho = float(pr.stiffness(x, P, Xi))
    T = 1000 * 2.5 / rho                                 # far more than the limit's updates can cover
    up = PUpdate(pr, "rk4", 2, max_substeps=8)
    calls = _record_intervals(up)
    _, _, stopped = up.warm_start(x, P, Xi, T, T / 2)
    assert not stopped and len(calls) == 2 * WARM_UPDATES_FACTOR
    assert up.last_warm_time < T / 10
