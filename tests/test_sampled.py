"""solcasadi.sampled: the ZOH problem against python-control and scipy, the law, the setting."""

import control
import numpy as np
import pytest
import scipy.linalg as sla
from scipy.integrate import quad_vec

import solcasadi as sc
from solcasadi import bases as B
from solcasadi.sampled import SampledUpdate, riccati_step, sampled_gain, zoh_problem
from conftest import flat_settings

A = np.array([[0.0, 1.0], [3.0, -0.4]])      # an unstable plant (eigenvalues ≈ 1.54, −1.94)
Bu = np.array([[0.0], [2.0]])
Q = np.diag([1.0, 0.1])
R = 0.5


def _linear_case(gamma=0.0):
    """Bases {1, x}: Φ = (1, x), so A₀ = G W = blkdiag(0, A) and g = G W₁ Φ = (0, B)."""
    pr = sc.SOLProblem(B.constant(2) + B.linear(2), 1, Q, R, gamma=gamma)
    assert pr.bases.names == ["1", "x1", "x2"]
    Xi = np.zeros((2, pr.K))
    Xi[:, 1:3] = A              # W on x
    Xi[:, 3] = Bu[:, 0]         # W₁ on the constant basis
    return pr, Xi


def _van_loan_by_quadrature(F, Wc, T):
    return quad_vec(lambda t: sla.expm(F.T * t) @ Wc @ sla.expm(F * t), 0.0, T, epsabs=1e-13, epsrel=1e-12)[0]


@pytest.mark.parametrize("gamma", [0.0, 0.3])
@pytest.mark.parametrize("T", [0.01, 0.05, 0.3])
def test_zoh_problem_is_c2d_and_the_cost_integral(gamma, T):
    Ad, Bd, Qd, Rd, Md = zoh_problem(A, Bu, Q, np.array([[R]]), gamma, T)
    # the transition: python-control's ZOH at γ = 0; with a discount, exp((A − γ/2 I)T)
    if gamma == 0:
        sysd = control.c2d(control.ss(A, Bu, np.eye(2), 0), T, method="zoh")
        np.testing.assert_allclose(Ad, sysd.A, rtol=1e-12, atol=1e-14)
        np.testing.assert_allclose(Bd, sysd.B, rtol=1e-12, atol=1e-14)
    else:
        np.testing.assert_allclose(Ad, sla.expm((A - gamma / 2 * np.eye(2)) * T), rtol=1e-12)
    F = np.block([[A - gamma / 2 * np.eye(2), Bu], [np.zeros((1, 2)), -gamma / 2 * np.ones((1, 1))]])
    Wd = _van_loan_by_quadrature(F, sla.block_diag(Q, R), T)
    np.testing.assert_allclose(np.block([[Qd, Md], [Md.T, Rd]]), Wd, rtol=1e-9, atol=1e-14)
    assert np.abs(Md).max() > 0               # the held input's cross weight is there


@pytest.mark.parametrize("T", [0.02, 0.05, 0.2])
def test_sampled_update_converges_to_dlqr_of_the_zoh_plant(T):
    """For a linear plant the sampled law at convergence is dlqr on control.c2d's ZOH plant
    with the ZOH cost, and P the fixed point of solve_discrete_are."""
    pr, Xi = _linear_case()
    up = SampledUpdate(pr, T)
    x = np.array([0.3, -0.2])
    P = np.zeros((pr.p, pr.p))
    for _ in range(200):
        P, u, V, _ = up.advance(x, P, Xi, 10 * T)          # p_speed 10: ten iterations a call
    assert up.last_work == 10
    sysd = control.c2d(control.ss(A, Bu, np.eye(2), 0), T, method="zoh")
    _, _, Qd, Rd, Md = zoh_problem(A, Bu, Q, np.array([[R]]), 0.0, T)
    K, S, _ = control.dlqr(sysd.A, sysd.B, Qd, Rd, Md)
    np.testing.assert_allclose(P[1:, 1:], S, rtol=1e-8)
    np.testing.assert_allclose(P[0], 0.0, atol=1e-12)     # the constant basis costs nothing
    np.testing.assert_allclose(u, -K @ x, rtol=1e-8)
    X = sla.solve_discrete_are(sysd.A, sysd.B, Qd, Rd, s=Md)
    np.testing.assert_allclose(P[1:, 1:], X, rtol=1e-8)
    np.testing.assert_allclose(up.control(x, P, Xi), u, rtol=1e-12)
    # and it differs from the continuous LQR of the same Q, R (what the hold costs)
    Kc, _, _ = control.lqr(A, Bu, Q, R)
    assert np.abs(K - Kc).max() > 1e-3 * np.abs(Kc).max()


def test_discount_is_the_fixed_point_of_the_scaled_problem():
    pr, Xi = _linear_case(gamma=0.4)
    T = 0.05
    up = SampledUpdate(pr, T)
    Ad, Bd, Qd, Rd, Md, phi = up.matrices(np.zeros(2), Xi)
    P = np.zeros((pr.p, pr.p))
    for _ in range(3000):
        P = riccati_step(P, Ad, Bd, Qd, Rd, Md)
    X = sla.solve_discrete_are(Ad[1:, 1:], Bd[1:], Qd[1:, 1:], Rd, s=Md[1:])
    np.testing.assert_allclose(P[1:, 1:], X, rtol=1e-8)
    np.testing.assert_allclose(Ad[1:, 1:], sla.expm((A - 0.2 * np.eye(2)) * T), rtol=1e-12)
    assert Ad[0, 0] == pytest.approx(np.exp(-0.2 * T), rel=1e-12)


def test_fractional_p_speed_iterates_every_other_interval():
    pr, Xi = _linear_case()
    up = SampledUpdate(pr, 0.05)
    P = np.zeros((pr.p, pr.p))
    work = []
    for _ in range(4):
        P, *_ = up.advance(np.zeros(2), P, Xi, 0.025)
        work.append(up.last_work)
    assert work == [0, 1, 0, 1]


def test_controller_with_sampled_law_regulates_a_learned_linear_plant():
    """SOLController(law='sampled') learns the unstable plant from its samples at h = 0.05
    and regulates it, and its law is −K(P)Φ with the learned model."""
    pr = sc.SOLProblem(B.constant(2) + B.linear(2), 1, Q, R, gamma=0.1)
    s = flat_settings(h=0.05, control_every=1, min_samples=10, explore_amplitude=0.3, explore_time=1.0,
                       p_speed=10.0, law="sampled", derivative="midpoint", threshold=0.01)
    ctrl = sc.SOLController(pr, s)
    sysd = control.c2d(control.ss(A, Bu, np.eye(2), 0), s.h, method="zoh")
    x = np.array([0.2, 0.0])
    for _ in range(400):
        u = ctrl.step(x)
        x = sysd.A @ x + sysd.B @ u
    assert np.linalg.norm(x) < 1e-3
    xt = np.array([0.1, 0.05])
    np.testing.assert_allclose(ctrl._law(xt, ctrl.P, ctrl.Xi), ctrl._pupdate.control(xt, ctrl.P, ctrl.Xi))
    assert not np.allclose(ctrl._law(xt, ctrl.P, ctrl.Xi), np.asarray(pr.control(xt, ctrl.P, ctrl.Xi)).ravel())


def test_default_law_is_continuous_and_unchanged():
    assert sc.SOLSettings().p_update.kind == "continuous"
    pr, _ = _linear_case()
    ctrl = sc.SOLController(pr, flat_settings(explore_amplitude=0.1, explore_time=1.0))
    assert type(ctrl._pupdate).__name__ == "PUpdate"


@pytest.mark.parametrize("bad, exc", [("discrete", sc.ParameterError), (1, sc.ArgumentError), (None, sc.ArgumentError)])
def test_bad_law_is_refused_naming_the_field(bad, exc):
    with pytest.raises(exc, match="law must be"):
        flat_settings(law=bad)


def test_codegen_implements_the_sampled_law():
    from solcasadi.codegen.support import unsupported_settings
    assert unsupported_settings(flat_settings(law="sampled")) == []


def test_law_function_equals_the_update_law_over_different_squarings():
    """The one-function export of the sampled-data law (its squarings chosen per x by if_else)
    gives SampledUpdate.control at states that need different numbers of squarings."""
    from solcasadi.sampled import law_function, sampled_functions
    pr = sc.SOLProblem(B.constant(2) + B.linear(2) + B.sin(2), 1, Q, R, gamma=0.1)
    Xi = np.zeros((2, pr.K))
    names = pr.bases.names
    Xi[0, names.index("x2")] = 1.0
    Xi[1, names.index("sin(x1)")] = 30.0                   # the sin(x2) row of ∂Φ/∂x W grows with cos x2
    Xi[1, names.index("x2")] = -0.5
    Xi[1, pr.p + names.index("1")] = 2.0
    T = 0.2
    P = np.random.default_rng(0).normal(size=(pr.p, pr.p))
    P = P @ P.T
    k = law_function(pr, T, P, Xi)
    up = SampledUpdate(pr, T)
    base = sampled_functions(pr, T)["sd_base"]
    squarings = set()
    for x in ([0.0, 0.0], [1.2, 1.5], [3.0, 1.4], [-2.0, 3.0]):
        x = np.array(x)
        squarings.add(int(base(x, Xi)[2]))
        np.testing.assert_allclose(np.asarray(k(x)).ravel(), up.control(x, P, Xi), rtol=1e-12, atol=1e-12)
    assert min(squarings) >= 1 and len(squarings) >= 2      # the if_else chain is exercised


def test_control_function_exports_the_sampled_law(learned_sampled):
    from solcasadi.interop import closed_loop_iosys, control_function
    ctrl = learned_sampled
    k = control_function(ctrl)
    pr = ctrl.problem
    for x in ([0.4, -0.3], [2.5, 1.0], [-3.0, 4.0]):
        x = np.array(x)
        want = ctrl._saturate(ctrl._pupdate.control(x - pr.x_ref, ctrl.P, ctrl.Xi))
        np.testing.assert_allclose(np.asarray(k(x)).ravel(), want, rtol=1e-12)
    cl = closed_loop_iosys(ctrl, plant=sc.get_system("pendulum").f())
    assert np.all(np.linalg.eigvals(control.linearize(cl, [0, 0], [0]).A).real < 0)


@pytest.fixture(scope="module")
def learned_sampled():
    from solcasadi.runs import run_learning
    res, ctrl, _ = run_learning("pendulum", [1.0, 0.5], 0, settings=sc.get_system("pendulum").settings.with_(
        law="sampled"))
    assert res["regulated"]
    return ctrl


def test_implausible_update_resets_P(monkeypatch):
    pr, Xi = _linear_case()
    monkeypatch.setattr("solcasadi.pupdate.P_LIMIT", 1.0)    # P* exceeds 1: the update is refused
    up = SampledUpdate(pr, 0.05)
    P = np.zeros((pr.p, pr.p))

    class Stats:
        p_resets = 0
    st = Stats()
    for _ in range(50):
        P, *_ = up.advance(np.zeros(2), P, Xi, 0.5, stats=st)
    assert st.p_resets > 0 and up.last_reset


# --- the CasADi functions (what the controller and the generated C call) against the references ---
def _dp_case(seed=0, scale=1.0):
    """The double pendulum's problem with a random model Ξ and a random held state."""
    from solcasadi.systems import get_system
    pr = get_system("double_pendulum").problem()
    rng = np.random.default_rng(seed)
    Xi = scale * rng.normal(size=(pr.n, pr.K)) * (rng.random((pr.n, pr.K)) < 0.3)
    return pr, Xi, 0.1 * rng.normal(size=pr.n)


@pytest.mark.parametrize("T, scale, seed", [(0.01, 1.0, 0), (0.05, 1.0, 1), (0.01, 30.0, 2), (0.2, 3.0, 3)])
def test_casadi_zoh_equals_scipy_expm(T, scale, seed):
    """sd_base, the squarings and sd_triple give zoh_problem's (scipy.linalg.expm) matrices to 1e-11
    relative, on the double pendulum's bases with random models (scale 30: ‖F T‖₁ ≈ 10², 8 squarings)."""
    pr, Xi, x = _dp_case(seed, scale)
    up = SampledUpdate(pr, T)
    mine = up.matrices(x, Xi)[:5]
    G, W, g, _ = (np.array(a, float) for a in pr.terms(x, Xi))
    ref = zoh_problem(G @ W, g.reshape(pr.p, pr.m), pr.Qbar, pr.R, pr.gamma, T)
    for name, a, b in zip(("Ad", "Bd", "Qd", "Rd", "Md"), mine, ref):
        np.testing.assert_allclose(a, b, rtol=0, atol=1e-11 * np.abs(b).max(), err_msg=name)


def test_cost_weights_do_not_add_squarings():
    """The power-of-two scaling of the cost block: without a model (F = 0) and with Q̄ ~ 1e6, the
    base needs no squaring, and the integral is still Q̄T, RT up to rounding."""
    pr = sc.SOLProblem(B.constant(2) + B.linear(2), 1, 1e6 * np.eye(2), 1e3)
    up = SampledUpdate(pr, 0.05)
    _, _, s = up._f["sd_base"](np.zeros(2), np.zeros((2, pr.K)))
    assert s[0, 0] == 0
    Ad, Bd, Qd, Rd, Md, _ = up.matrices(np.zeros(2), np.zeros((2, pr.K)))
    np.testing.assert_allclose(Qd, pr.Qbar * 0.05, rtol=1e-14)
    np.testing.assert_allclose(Rd, pr.R * 0.05, rtol=1e-14)
    assert np.abs(Md).max() == 0 and np.array_equal(Ad, np.eye(pr.p))


@pytest.mark.parametrize("k", [1, 2, 3, 10, 16, 17, 37, 500])
def test_power_by_doubling_equals_sequential_riccati_steps(k):
    """k iterations as advance takes them (one by one up to STEPWISE_MAX = 16, else by the triple's
    binary powers) against k steps of riccati_step on the same matrices, to 1e-9 relative to max|P|, from P = 0 and from a P ⪰ 0."""
    pr, Xi, x = _dp_case(4)
    up = SampledUpdate(pr, 0.01)
    Ad, Bd, Qd, Rd, Md, _ = up.matrices(x, Xi)
    rng = np.random.default_rng(5)
    R0 = rng.normal(size=(pr.p, pr.p))
    for P0 in (np.zeros((pr.p, pr.p)), R0 @ R0.T):
        ref = P0.copy()
        for _ in range(k):
            ref = riccati_step(ref, Ad, Bd, Qd, Rd, Md)
        P, u, V, _ = SampledUpdate(pr, 0.01).advance(x, P0, Xi, k * 0.01)
        np.testing.assert_allclose(P, ref, rtol=0, atol=1e-9 * np.abs(ref).max())
        phi = np.asarray(pr.phi(x), float).ravel()
        np.testing.assert_allclose(u, -sampled_gain(ref, Ad, Bd, Rd, Md) @ phi, rtol=1e-8)
        assert V == pytest.approx(phi @ ref @ phi, rel=1e-9)


def test_power_bits():
    from solcasadi.sampled import power_bits
    assert power_bits(0) == [] and power_bits(1) == [1] and power_bits(10) == [0, 1, 0, 1]
    assert sum(b << i for i, b in enumerate(power_bits(500))) == 500


def test_sampled_update_cost_counts_every_update_in_python_and_c():
    """bench's study of the sampled-data law's cost on the double pendulum's run of seed 0: every
    recorded update is replayed, the C is counted per (squarings, iterations) class, and the two
    warm starts (500 iterations) cost more than a control update (10 iterations) but, in
    instructions, less than 5x its median (instruction counts do not depend on the machine)."""
    import shutil
    from benchmarks.online import sampled_update_cost
    if not (shutil.which("valgrind") and shutil.which("gcc")):
        pytest.skip("needs valgrind and gcc")
    r = sampled_update_cost(("double_pendulum",), seed=0, repeat=1)["double_pendulum"]
    c = r["c_instructions"]
    assert r["warm_starts"] == 2 and r["updates"] > 1000
    assert c["warm"]["median"] > c["control"]["worst"] > 0
    assert c["worst_over_median"] <= 5.0
