"""Property tests (hypothesis): bad input never hangs and never gives a silent NaN.

Every case ends in one of two ways: a finite result, or a solcasadi exception
(SolcasadiError) with a message; the CLI in an exit code 0 or 2 with at most one
line on stderr.
"""

import contextlib
import io

import casadi as ca
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from solcasadi import SOLController, SOLProblem, SolcasadiError
from solcasadi import bases as B
from solcasadi.identify import Database, stlsq
from solcasadi.pupdate import P_LIMIT
from conftest import flat_settings

FAST = settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])

anything = st.one_of(st.none(), st.booleans(), st.integers(-5, 8), st.floats(allow_nan=True, allow_infinity=True),
                     st.text(max_size=3), st.lists(st.integers(-2, 5), max_size=3))


# --- basis construction ------------------------------------------------------------
@FAST
@given(n=anything, k=anything, which=anything)
def test_basis_builders_raise_solcasadi_errors_only(n, k, which):
    for build in (lambda: B.power(n, k, which), lambda: B.sin(n, which), lambda: B.cos(n, which),
                  lambda: B.cross(n, k), lambda: B.linear(n), lambda: B.constant(n),
                  lambda: B.monomials(n, [k] if not isinstance(k, list) else k)):
        try:
            b = build()
        except SolcasadiError as e:
            assert str(e)
            continue
        assert b.p >= 1 and len(b.names) == b.p
        vals = np.asarray(b.function()(np.linspace(0.1, 1.0, b.n))).ravel()
        assert np.all(np.isfinite(vals))


@FAST
@given(n=st.integers(1, 4), degs=st.lists(st.integers(0, 3), min_size=1, max_size=4, unique=True))
def test_basis_sums_have_no_duplicates_and_a_consistent_jacobian(n, degs):
    b = B.monomials(n, degs) + B.linear(n) + B.sin(n) + B.linear(n)
    assert len(set(b.names)) == b.p
    x0 = np.linspace(-0.7, 0.9, n)
    J = np.asarray(ca.Function("j", [b.x], [b.jacobian])(x0))
    f = b.function()
    eps = 1e-6
    num = np.column_stack([(np.asarray(f(x0 + eps * e)) - np.asarray(f(x0 - eps * e))).ravel() / (2 * eps)
                           for e in np.eye(n)])
    np.testing.assert_allclose(J, num, rtol=1e-6, atol=1e-6)
    SOLProblem(b, 1, np.eye(n), 1.0)     # linear terms present: must build


@FAST
@given(names=st.lists(st.text(max_size=4), min_size=0, max_size=3), extra=st.integers(0, 2))
def test_bases_constructor_rejects_mismatched_or_foreign_input(names, extra):
    x = B.state(2)
    exprs = [x[0] * x[1]] * (len(names) + extra)
    try:
        b = B.Bases(2, exprs, names)
    except SolcasadiError as e:
        assert extra > 0 or not names
        assert str(e)
        return
    assert b.p == len(names)
    with pytest.raises(SolcasadiError):
        B.Bases(2, [ca.SX.sym("y")], ["y"])


# --- Θ ---------------------------------------------------------------------------------
PEND = SOLProblem(B.constant(2) + B.linear(2) + B.sin(2), 1, np.eye(2), 2.0, 0.1)
finite = st.floats(-1e6, 1e6, allow_nan=False)


@FAST
@given(x=st.lists(finite, min_size=2, max_size=2), u=finite)
def test_theta_is_phi_stacked_with_phi_times_u(x, u):
    th = np.asarray(PEND.theta(x, [u])).ravel()
    phi = np.asarray(PEND.phi(x)).ravel()
    assert th.shape == (PEND.K,)
    np.testing.assert_allclose(th, np.r_[phi, phi * u], rtol=1e-12, atol=0)
    assert np.all(np.isfinite(th))


@FAST
@given(x=st.lists(st.floats(allow_nan=True, allow_infinity=True), min_size=0, max_size=4))
def test_controller_step_rejects_bad_measurements_with_a_message(x):
    ctrl = SOLController(PEND, flat_settings(min_samples=5, capacity=10, explore_amplitude=1.0, explore_time=1.0))
    a = np.asarray(x, float)
    if a.shape == (2,) and np.all(np.isfinite(a)):
        u = ctrl.step(a)
        assert np.all(np.isfinite(u))
        return
    with pytest.raises(SolcasadiError, match="x must"):
        ctrl.step(x)


@FAST
@given(scale=st.floats(1e100, 1e300))
def test_overflowing_samples_never_poison_the_database(scale):
    """Θ of a huge state may overflow ΘᵀΘ; such a sample is refused, the model stays finite."""
    ctrl = SOLController(PEND, flat_settings(min_samples=5, capacity=10, explore_amplitude=1.0, explore_time=1.0))
    rng = np.random.default_rng(0)
    for k in range(12):
        ctrl.step(rng.uniform(-1, 1, 2))
    for k in range(4):
        u = ctrl.step([scale, -scale])
        assert np.all(np.isfinite(u))
    for k in range(8):
        ctrl.step(rng.uniform(-1, 1, 2))
    assert np.all(np.isfinite(ctrl.identifier.db.G)) and np.all(np.isfinite(ctrl.Xi))
    if scale >= 1e150:     # beyond the sample limit: refused and counted, not silently stored
        assert ctrl.identifier.rejected_samples >= 1


# --- the regression ---------------------------------------------------------------------
@FAST
@given(N=st.integers(0, 40), K=st.integers(1, 8), n=st.integers(1, 3), rank=st.integers(0, 8),
       dup=st.booleans(), zero=st.booleans(), lam=st.floats(0, 1), ridge=st.sampled_from([0.0, 1e-6, 1e-2]),
       seed=st.integers(0, 2 ** 16))
def test_stlsq_is_finite_on_degenerate_data(N, K, n, rank, dup, zero, lam, ridge, seed):
    rng = np.random.default_rng(seed)
    r = min(rank, K)
    T = rng.normal(size=(N, r)) @ rng.normal(size=(r, K)) if r else np.zeros((N, K))
    if dup and K >= 2:
        T[:, -1] = T[:, 0]
    if zero:
        T[:] = 0.0
    Xtrue = rng.normal(size=(n, K))
    Y = T @ Xtrue.T
    Xi = stlsq(T.T @ T, T.T @ Y, lam, ridge)
    assert Xi.shape == (n, K)
    assert np.all(np.isfinite(Xi))
    if zero or N == 0:
        assert not Xi.any()
    # whatever the rank, the fit reproduces the data it saw when nothing is thresholded
    if lam == 0 and ridge == 0 and N:
        np.testing.assert_allclose(T @ Xi.T, Y, atol=1e-6 * (1 + np.abs(Y).max()))


@FAST
@given(bad=st.sampled_from([np.nan, np.inf, -np.inf]), where=st.sampled_from(["G", "B"]))
def test_stlsq_refuses_nonfinite_normal_equations(bad, where):
    G, Bm = np.eye(3), np.ones((3, 2))
    (G if where == "G" else Bm)[0, 0] = bad
    with pytest.raises(SolcasadiError, match="non-finite"):
        stlsq(G, Bm, 0.05)


def test_stlsq_rejects_shapes_and_thresholds_with_messages():
    with pytest.raises(SolcasadiError, match="shape"):
        stlsq(np.eye(3), np.ones((2, 1)), 0.1)
    with pytest.raises(SolcasadiError, match="threshold"):
        stlsq(np.eye(2), np.ones((2, 1)), float("nan"))
    with pytest.raises(SolcasadiError, match=r"ridge must be a number or have shape \(2,\)"):
        stlsq(np.eye(2), np.ones((2, 1)), 0.1, np.ones(3))
    with pytest.raises(SolcasadiError, match="ridge must be finite and >= 0"):
        stlsq(np.eye(2), np.ones((2, 1)), 0.1, [1e-3, -1e-3])


@FAST
@given(K=st.integers(2, 8), n=st.integers(1, 3), ridge=st.sampled_from([1e-6, 1e-3, 1e-1]),
       lam=st.sampled_from([0.0, 0.05]), seed=st.integers(0, 2 ** 16))
def test_stlsq_per_column_ridge(K, n, ridge, lam, seed):
    rng = np.random.default_rng(seed)
    T = rng.normal(size=(60, K)) * rng.uniform(0.1, 3.0, K)
    Y = T @ rng.normal(size=(K, n))
    # weights on some columns only: the solve of the normalised normal equations plus diag(r)
    # (well-conditioned data, so that any other solver is a reference to 1e-8)
    G, Bm = T.T @ T, T.T @ Y
    r = np.where(np.arange(K) % 2 == 0, ridge, 0.0)
    d = np.sqrt(np.diag(G))
    ref = (np.linalg.solve(G / np.outer(d, d) + np.diag(r), Bm / d[:, None]) / d[:, None]).T
    if lam == 0:
        np.testing.assert_allclose(stlsq(G, Bm, 0.0, r), ref, rtol=1e-8, atol=1e-10 * np.abs(ref).max())
    T[:, 1] = T[:, 0] + 1e-3 * rng.normal(size=60)          # a nearly collinear pair
    G, Bm = T.T @ T, T.T @ Y
    # the same weight on every column is the scalar ridge, bit for bit
    assert np.array_equal(stlsq(G, Bm, lam, np.full(K, ridge)), stlsq(G, Bm, lam, ridge))
    # a zero weight everywhere is plain least squares
    assert np.array_equal(stlsq(G, Bm, lam, np.zeros(K)), stlsq(G, Bm, lam, 0.0))


@FAST
@given(cap=st.integers(1, 20), adds=st.integers(0, 60), seed=st.integers(0, 999))
def test_database_normal_equations_match_its_rows(cap, adds, seed):
    rng = np.random.default_rng(seed)
    db = Database(4, 2, cap)
    for _ in range(adds):
        db.add(rng.normal(size=4), rng.normal(size=2))
    T, Y = db.rows()
    assert db.size == min(cap, adds) == len(T)
    np.testing.assert_allclose(db.G, T.T @ T, atol=1e-9)
    np.testing.assert_allclose(db.B, T.T @ Y, atol=1e-9)


# --- P integration with huge model coefficients -------------------------------------------
@FAST
@given(mag=st.floats(1e3, 1e150), seed=st.integers(0, 999), steps=st.integers(1, 6))
def test_p_integration_with_huge_model_stays_finite_and_counted(mag, seed, steps):
    ctrl = SOLController(PEND, flat_settings(min_samples=5, capacity=10, explore_amplitude=1.0, explore_time=1.0))
    rng = np.random.default_rng(seed)
    ctrl.identifier.Xi = mag * rng.normal(size=(2, PEND.K))
    ctrl.identifier.fits = 1
    ctrl.learning = False
    for _ in range(steps):
        u = ctrl.step(rng.uniform(-1, 1, 2))
        assert np.all(np.isfinite(u))
        assert np.all(np.isfinite(ctrl.P)) and np.abs(ctrl.P).max(initial=0) <= P_LIMIT
        assert np.isfinite(ctrl.V)
    # a rejected update is never silent: either it integrated, or it is counted
    st_ = ctrl.stats
    assert st_.control_updates >= 1
    if np.abs(ctrl.P).max(initial=0) == 0 and mag > 1e10:
        assert st_.p_resets >= 1


@FAST
@given(mag=st.floats(1e3, 1e300), dt=st.floats(1e-4, 1.0))
def test_p_rk4_on_huge_coefficients_gives_inf_not_silent_garbage(mag, dt):
    """The raw RK4 may overflow (inf/NaN) — that is what the controller's retry/reset catches;
    it must not return finite values that are wrong in sign structure (P stays symmetric)."""
    Xi = np.full((2, PEND.K), mag)
    P = np.asarray(PEND.rk4([0.3, -0.2], np.zeros((5, 5)), Xi, dt))
    if np.all(np.isfinite(P)):
        np.testing.assert_allclose(P, P.T, rtol=1e-12, atol=0)


# --- the CLI with fuzzed arguments ---------------------------------------------------------
TOKENS = st.sampled_from(["run", "sweep", "compare-lqr", "pendulum", "lorenz", "cartpole", "nope", "--x0",
                          "--seed", "--episodes", "--duration", "--seeds", "--first-seed", "--workers", "--json",
                          "--no-lqr", "--exact-derivative", "--bogus", "-h", "nan", "inf", "-inf", "1e400", "0",
                          "-1", "1", "2", "0.01", "0.02", "abc", "", "1,2", "3.5", "--plot"])


@pytest.fixture(scope="module")
def short_runs():
    """Cap every simulated run at 0.02 s so fuzzed valid commands finish fast."""
    import solcasadi.runs as R
    real_sim, real_inner = R._simulate, R.simulate
    R._simulate = lambda system, ctrl, x0, duration, *a, **k: real_sim(system, ctrl, x0, min(duration, 0.02), *a, **k)
    R.simulate = lambda plant, ctrl, x0, duration, *a, **k: real_inner(plant, ctrl, x0, min(duration, 0.02), *a, **k)
    yield
    R._simulate, R.simulate = real_sim, real_inner


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow,
                                                                 HealthCheck.function_scoped_fixture])
@given(argv=st.lists(TOKENS, max_size=7), seeds=st.integers(1, 2))
def test_cli_fuzzed_arguments_exit_cleanly(short_runs, tmp_path_factory, argv, seeds):
    from solcasadi.cli import main
    argv = list(argv)
    if "--seeds" in argv:          # a valid huge --seeds is a long run, not bad input
        i = argv.index("--seeds")
        if i + 1 < len(argv) and argv[i + 1].isdigit():
            argv[i + 1] = str(seeds)
    if "--plot" in argv:
        i = argv.index("--plot")
        argv.insert(i + 1, str(tmp_path_factory.mktemp("plots")))
    if "--workers" in argv:
        i = argv.index("--workers")
        if i + 1 < len(argv) and argv[i + 1].isdigit():
            argv[i + 1] = "1"
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            code = main(argv)
        except SystemExit as e:
            code = e.code
    code = 0 if code is None else code
    assert code in (0, 2), (argv, code, err.getvalue())
    lines = [ln for ln in err.getvalue().splitlines() if ln.strip()]
    if code == 2:
        assert len(lines) == 1 and lines[0].startswith("solcasadi: error: "), (argv, err.getvalue())
    else:
        assert "Traceback" not in err.getvalue()
        assert "nan" not in out.getvalue().lower().replace("nan_", ""), (argv, out.getvalue()[:400])
