"""solcasadi.pupdate: the bounded RK4 P update (its policy, capping, warm start) and the peer recipe."""

import numpy as np
import pytest

import solcasadi as sc
from solcasadi import bases as B
from solcasadi.fastcall import FastFunction
from solcasadi.pupdate import PUpdate
from solcasadi.settings import RK4
from conftest import flat_settings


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


def _frozen(settings, Xi, pr):
    ctrl = sc.SOLController(pr, settings)
    ctrl.identifier.Xi = np.array(Xi, float)
    ctrl.learning = False
    return ctrl


def _up(pr, substeps=2, max_substeps=8):
    return PUpdate(pr, RK4(substeps=substeps, max_substeps=max_substeps))


def test_rk4_policy_of_the_module_is_the_controllers():
    """PUpdate gives bit for bit the controller's P along a stiff frozen run (default bound)."""
    pr = sc.SOLProblem(B.linear(1) + B.constant(1), 1, np.eye(1), 1.0)   # Φ = {x, 1}: P's x-x entry is Φ = x's
    st = flat_settings(min_samples=5, capacity=10, p_substeps=1)
    ctrl = _frozen(st, [[1000.0, 0.0, 1.0, 0.0]], pr)
    up = PUpdate(pr, st.p_update)
    P, rho = np.zeros((2, 2)), None
    for k in range(20):
        ctrl.step([0.5])
        if k % st.control_every == 0:
            P, _, _, rho = up.advance(np.array([0.5]), P, ctrl.Xi, st.control_every * st.h, rho)
        assert np.array_equal(P, ctrl.P)
    assert ctrl.stats.stiff_updates > 0


def test_absurd_model_resets_and_never_gives_nonfinite_u():
    """ẋ = 10⁵ x with no input gain: P truly grows like e^{2·10⁵ t}; the bounded update cannot follow,
    its results fail the plausibility test, and P is reset to P₀ with u finite."""
    pr = sc.SOLProblem(B.linear(2) + B.constant(2), 1, np.eye(2), 1.0)
    huge = np.zeros((2, pr.K))
    huge[:, :2] = [[1e5, 0.0], [0.0, 1e5]]
    ctrl = _frozen(flat_settings(min_samples=5, capacity=10, p_speed=1e4), huge, pr)
    for _ in range(20):
        u = ctrl.step([1.0, -1.0])
        assert np.all(np.isfinite(u))
        assert np.all(np.isfinite(ctrl.P))
    assert ctrl.stats.capped_updates > 0


def test_peer_baseline_refits_as_stlsq_and_steps_p_as_rk4():
    """The bench's peer recipe (pysindy STLSQ + solve_ivp RK45) computes what ours computes: the same
    sparse model from the same database, and P over one update close to fine-step RK4 (RK45 runs at
    scipy's default rtol 1e-3)."""
    from benchmarks.online import PeerBaseline
    from solcasadi.identify import Database, stlsq
    sy = sc.get_system("lorenz")
    pr, s = sy.problem(), sy.settings
    rng = np.random.default_rng(0)
    K, n = pr.K, pr.n
    Xt = np.zeros((n, K))
    Xt[0, 1], Xt[1, 2], Xt[2, K - 1] = 2.0, -1.5, 0.7
    T = rng.normal(size=(300, K))
    Y = T @ Xt.T + 1e-4 * rng.normal(size=(300, n))
    peer = PeerBaseline(pr, s.identification.threshold, s.identification.ridge)
    Xp = peer.refit(T, Y)
    db = Database(K, n, 300)
    for t, y in zip(T, Y):
        db.add(t, y)
    Xo = stlsq(db.G, db.B, s.identification.threshold, s.identification.ridge)
    Xo = np.asarray(Xo[0] if isinstance(Xo, tuple) else Xo)
    assert np.array_equal(Xp != 0, Xt != 0) and np.array_equal(Xo != 0, Xt != 0)
    np.testing.assert_allclose(Xp, Xo, atol=1e-9)
    x = rng.normal(size=n) * 0.3
    L = rng.normal(size=(pr.p, pr.p)) * 0.1
    P = L @ L.T
    Pp = peer.update(x, P, Xt, 0.01)[0]
    Pr = _fine_rk4(pr, x, P, Xt, 0.01)
    assert np.abs(Pp - Pr).max() <= 1e-3 * np.abs(Pr).max()


# --- the bounded RK4 policy (max_substeps) -----------------------------------------------------
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_bound_that_does_not_bite_changes_nothing(seed):
    pr, x, P, Xi = _case(seed, 0.1)
    dt = 0.01
    rho = float(pr.stiffness(x, P, Xi))
    assert dt * rho / 2.5 <= 2                            # 2 substeps are stable: the bound is not reached
    a = _up(pr, 2, 4096).advance(x, P, Xi, dt, rho)
    b = _up(pr, 2, 8).advance(x, P, Xi, dt, rho)
    np.testing.assert_array_equal(a[0], b[0])


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_bounded_rk4_caps_cost_and_p_time_on_a_stiff_interval(seed):
    """Over an interval needing 64 stable substeps the unbounded policy takes them; the bounded one
    takes 8 and integrates the P-time τ = 8 · 2.5/ρ: the unbounded policy's update over τ, a P ⪰ 0."""
    pr, x, P, Xi = _case(seed, 0.1)
    rho = float(pr.stiffness(x, P, Xi))
    dt = 64 * 2.5 / rho
    free = _up(pr, 2, 4096)
    free.advance(x, P, Xi, dt, rho)
    assert free.last_work > 8
    st = sc.controller.ControllerStats()
    up = _up(pr, 2, 8)
    Pn = up.advance(x, P, Xi, dt, rho, st)[0]
    assert up.last_work == 8 and st.capped_updates == 1 and st.p_resets == 0
    tau = 8 * 2.5 / rho
    assert up.last_tau == pytest.approx(tau, rel=1e-15) and tau < dt
    np.testing.assert_array_equal(Pn, free.advance(x, P, Xi, tau, rho)[0])
    assert free.last_work == 8
    assert np.linalg.eigvalsh(Pn).min() > 0


def test_bound_below_substeps_is_refused():
    with pytest.raises(sc.ParameterError, match=r"p_update.max_substeps must be >= substeps \(4\)"):
        RK4(substeps=4, max_substeps=2)
    with pytest.raises(sc.ParameterError, match=r"p_update.max_substeps must be >= substeps \(4\)"):
        flat_settings(p_substeps=4, p_max_substeps=2)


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
    up = _up(pr, 2, 8)
    calls = _record_intervals(up)
    st = sc.controller.ControllerStats()
    Pw, _, stopped, left = up.warm_start(x, P, Xi, T, T / 2, st)
    assert not stopped and left is None and st.p_resets == 0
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
    a, b = _up(pr, 2, 8), _up(pr, 2, 4096)
    Pa = a.warm_start(x, P, Xi, T, T / 4)[0]
    Pb = P
    rho_b = None
    for _ in range(4):
        Pb, _, _, rho_b = b.advance(x, Pb, Xi, T / 4, rho_b)
    np.testing.assert_array_equal(Pa, Pb)
    assert a.last_warm_time == pytest.approx(T, rel=1e-12)


@pytest.mark.parametrize("limit", [1, 3])
def test_warm_start_in_chunks_is_the_warm_start_in_one_call(limit):
    """A warm start run ``limit`` updates a call (as the controller does with warm_chunk) passes its
    progress on and ends where one call ends, also where updates are capped."""
    pr, x, P, Xi = _case(2, 0.1)
    rho = float(pr.stiffness(x, P, Xi))
    T = 24 * 2.5 / rho
    one = _up(pr, 2, 8)
    updates = _record_intervals(one)
    Pa, _, stopped, left = one.warm_start(x, P, Xi, T, T / 2)
    assert not stopped and left is None and len(updates) > 2      # capped: more than the nominal 2
    up, progress, Pb, calls = _up(pr, 2, 8), (0.0, 0), P, 0
    while True:
        Pb, _, stopped, progress = up.warm_start(x, Pb, Xi, T, T / 2, None, progress, limit)
        calls += 1
        assert not stopped
        if progress is None:
            break
        assert progress[1] == calls * limit
    assert calls == -(-len(updates) // limit)
    np.testing.assert_allclose(Pb, Pa, rtol=1e-12, atol=1e-12 * np.abs(Pa).max())
    assert up.last_warm_time == pytest.approx(one.last_warm_time, rel=1e-12)


def test_the_warm_chunk_is_the_budget_over_an_updates_flops():
    from solcasadi.codegen.kernels import p_update_flops
    from solcasadi.pupdate import WARM_BUDGET, warm_chunk
    pr = _case(0)[0]
    assert _up(pr, 2, 8).warm_chunk == warm_chunk(pr, 2) == max(1, WARM_BUDGET // p_update_flops(pr, 2))
    assert warm_chunk(pr, 4) <= warm_chunk(pr, 2)


def test_warm_start_stops_at_its_update_limit():
    from solcasadi.pupdate import WARM_UPDATES_FACTOR
    pr, x, P, Xi = _case(1, 0.1)
    rho = float(pr.stiffness(x, P, Xi))
    T = 1000 * 2.5 / rho                                 # far more than the limit's updates can cover
    up = _up(pr, 2, 8)
    calls = _record_intervals(up)
    _, _, stopped, left = up.warm_start(x, P, Xi, T, T / 2)
    assert not stopped and left is None and len(calls) == 2 * WARM_UPDATES_FACTOR
    assert up.last_warm_time < T / 10
