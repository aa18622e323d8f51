"""Online SINDy: accuracy on the pendulum, derivative pairing, database, pysindy cross-check."""

import numpy as np
import pytest

import solcasadi as sc
from solcasadi.settings import FifoDatabase, Identification
from solcasadi.identify import Database, OnlineIdentifier, derivative_sample, stlsq
from solcasadi.runs import run_learning

# True pendulum in Θ = [1, x1, x2, sin x1, sin x2, (same)·u]
TRUE = np.zeros((2, 10))
TRUE[0, 2] = -1.0
TRUE[1, 2] = -1.0
TRUE[1, 3] = -19.6
TRUE[1, 5] = 40.0


def _pendulum_data(method, N=300, seed=0):
    """Drive the true pendulum with a multisine and collect (Θ, ẋ) samples paired by ``method``."""
    system = sc.get_system("pendulum")
    plant, pr = system.plant(), system.problem()
    ms = sc.exploration.Multisine(1, 0.3, 100.0, seed=seed)
    h = 0.005
    x = np.array([0.5, -0.5])
    T, Y = [], []
    for k in range(N):
        u = ms(k * h)
        xn = plant.step(x, u, 0.0, h)[0].full().ravel()
        xs, yd = derivative_sample(method, x, xn, h, plant.xdot(xn, u))
        T.append(pr.theta(xs, u).full().ravel())
        Y.append(yd)
        x = xn
    return np.array(T), np.array(Y)


def _fit(T, Y, lam=0.05):
    return stlsq(T.T @ T, T.T @ Y, lam)


def _rel_err(Xi):
    mask = TRUE != 0
    return np.abs(Xi[mask] - TRUE[mask]) / np.abs(TRUE[mask]), Xi[~mask]


def test_exact_derivative_identifies_every_coefficient():
    rel, spurious = _rel_err(_fit(*_pendulum_data("exact")))
    assert rel.max() < 1e-3
    assert np.all(spurious == 0)


def test_midpoint_differences_within_one_percent_and_beat_backward():
    rel_mid, spurious = _rel_err(_fit(*_pendulum_data("midpoint")))
    assert rel_mid.max() < 0.01
    assert np.all(spurious == 0)
    rel_back, _ = _rel_err(_fit(*_pendulum_data("backward")))
    # the measured pitfall: pairing with x_{k-1} biases by O(h); midpoint removes it
    assert rel_back.max() > 5 * rel_mid.max()


def test_online_run_with_exact_derivative_identifies_pendulum():
    res, ctrl, _ = run_learning("pendulum", x0=[3.27, 1.92], seed=0, exact_derivative=True)
    rel, spurious = _rel_err(ctrl.Xi)
    assert rel.max() < 1e-3 and np.all(spurious == 0)
    assert res["identified"] == ["ẋ1 = -1.000 x2", "ẋ2 = -1.000 x2 - 19.600 sin(x1) + 40.000 u"]


def test_online_run_with_differences_within_one_percent():
    _, ctrl, _ = run_learning("pendulum", x0=[-0.51, -1.18], seed=3)
    rel, spurious = _rel_err(ctrl.Xi)
    assert rel.max() < 0.01 and np.all(spurious == 0)


def test_matches_pysindy_stlsq():
    ps = pytest.importorskip("pysindy")
    # backward differences leave small spurious coefficients for the threshold to act on
    T, Y = _pendulum_data("backward", N=200, seed=4)
    for lam in (0.05, 0.5):
        ours = _fit(T, Y, lam)
        opt = ps.STLSQ(threshold=lam, alpha=0.0, normalize_columns=False, max_iter=20)
        opt.fit(T, Y)
        theirs = opt.coef_
        np.testing.assert_array_equal(ours != 0, theirs != 0)
        np.testing.assert_allclose(ours, theirs, rtol=1e-6, atol=1e-9)


def test_database_fifo_and_normal_equations():
    rng = np.random.default_rng(0)
    db = Database(K=4, n=2, capacity=5)
    rows = [(rng.normal(size=4), rng.normal(size=2)) for _ in range(13)]
    for k, (t, y) in enumerate(rows):
        db.add(t, y)
        T, Y = db.rows()
        keep = rows[max(0, k - 4):k + 1]
        np.testing.assert_array_equal(T, np.array([r[0] for r in keep]))
        np.testing.assert_array_equal(Y, np.array([r[1] for r in keep]))
        np.testing.assert_allclose(db.G, T.T @ T, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(db.B, T.T @ Y, rtol=1e-12, atol=1e-12)
    assert db.size == 5 and db.total_added == 13


@pytest.mark.parametrize("K", [4, 300])
def test_normal_equations_are_the_sums_of_the_whole_squares_bit_for_bit(K):
    """G (also where it is summed in blocks, K > GRAM_BLOCK), B and the sums a FIFO refreshes them
    from (also while they are G and B themselves, before the first refresh) are, bit for bit, the
    whole outer products summed in order: added, the oldest subtracted, and at each refresh the
    samples since."""
    rng = np.random.default_rng(1)
    db = Database(K=K, n=2, capacity=5)
    rows = [(rng.normal(size=K), rng.normal(size=2)) for _ in range(13)]
    G, B = np.zeros((K, K)), np.zeros((K, 2))
    for k, (t, y) in enumerate(rows):
        db.add(t, y)
        if k >= 5:
            G -= np.multiply.outer(rows[k - 5][0], rows[k - 5][0])
            B -= np.multiply.outer(rows[k - 5][0], rows[k - 5][1])
        G += np.multiply.outer(t, t)
        B += np.multiply.outer(t, y)
        since = rows[k + 1 - (k + 1) % 5 if (k + 1) % 5 else k + 1:k + 1]
        G2, B2 = np.zeros((K, K)), np.zeros((K, 2))
        for tt, yy in since:
            G2 += np.multiply.outer(tt, tt)
            B2 += np.multiply.outer(tt, yy)
        if (k + 1) % 5 == 0:                       # a refresh: G and B are the stored samples' sums
            G, B = np.zeros((K, K)), np.zeros((K, 2))
            for tt, yy in rows[k - 4:k + 1]:
                G += np.multiply.outer(tt, tt)
                B += np.multiply.outer(tt, yy)
        np.testing.assert_array_equal(db.G, G)
        np.testing.assert_array_equal(db.B, B)
        np.testing.assert_array_equal(db.refresh_sums[0], G2)
        np.testing.assert_array_equal(db.refresh_sums[1], B2)
    Xi = stlsq(db.gram_upper, db.B, 0.05)          # the fit reads the upper triangle of the sums
    np.testing.assert_array_equal(Xi, stlsq(G, B, 0.05))


def test_exponentially_weighted_normal_equations_in_blocks_are_the_whole_squares():
    rng = np.random.default_rng(3)
    db = Database(K=300, n=2, capacity=50, memory=10)
    G = np.zeros((300, 300))
    for _ in range(12):
        t = rng.normal(size=300)
        db.add(t, rng.normal(size=2))
        G *= db._beta
        G += np.multiply.outer(t, t)
    np.testing.assert_array_equal(db.G, G)


def test_stlsq_refuses_non_finite_normal_equations_in_the_columns_it_fits():
    rng = np.random.default_rng(2)
    T = rng.normal(size=(30, 4))
    G, Bm = T.T @ T, T.T @ rng.normal(size=(30, 2))
    for bad in ("diagonal", "block", "B"):
        g, b = G.copy(), Bm.copy()
        if bad == "diagonal":
            g[3, 3] = np.inf
        elif bad == "block":
            g[0, 2] = g[2, 0] = np.nan
        else:
            b[1, 0] = np.nan
        with pytest.raises(sc.NumericalError, match="non-finite normal equations"):
            stlsq(g, b, 0.01)


def test_admission_keeps_only_surprising_samples():
    ident = OnlineIdentifier(n=1, K=2, identification=Identification(threshold=0.0, min_samples=5, admit_tol=0.01),
                             database=FifoDatabase(capacity=100))
    rng = np.random.default_rng(1)
    for _ in range(5):
        th = rng.normal(size=2)
        ident.observe(th, np.array([2.0 * th[0] - th[1]]))
    assert ident.fit()
    np.testing.assert_allclose(ident.Xi, [[2.0, -1.0]], atol=1e-12)
    th = rng.normal(size=2)
    admitted, err = ident.observe(th, np.array([2.0 * th[0] - th[1]]))
    assert not admitted and err < 1e-12
    admitted, err = ident.observe(th, np.array([5.0]))
    assert admitted and err > 0.1


def test_degenerate_data_gives_finite_sparse_model():
    G = np.zeros((3, 3))
    B = np.zeros((3, 2))
    assert np.all(stlsq(G, B, 0.1) == 0)
    rng = np.random.default_rng(2)
    t = rng.normal(size=(50, 1))
    T = np.hstack([t, t, np.zeros((50, 1))])        # duplicate and zero columns
    Y = 3.0 * t
    Xi = stlsq(T.T @ T, T.T @ Y, 0.1)
    assert np.all(np.isfinite(Xi))
    np.testing.assert_allclose(T @ Xi.T, Y, atol=1e-9)


def test_exact_needs_xdot():
    with pytest.raises(sc.ParameterError, match="xdot"):
        derivative_sample("exact", np.zeros(2), np.zeros(2), 0.005, None)
    with pytest.raises(sc.ParameterError, match="derivative must be one of"):
        derivative_sample("central", np.zeros(2), np.zeros(2), 0.005)


def test_database_with_a_regressor_keeps_records_and_rebuilds_rows():
    # records z = (x, u) of width 2, row Θ(z) = [1, x, u, x·u]: the same FIFO and normal
    # equations as storing the rows, with 3 reals a sample kept instead of 6
    def row(z):
        return np.array([1.0, z[0], z[1], z[0] * z[1]])

    rng = np.random.default_rng(1)
    plain, rebuilt = Database(4, 2, 5), Database(4, 2, 5, row=row, width=2)
    assert rebuilt.records.shape == (5, 2)
    for _ in range(23):                               # > 4 capacities: downdates and refreshes
        z, y = rng.normal(size=2), rng.normal(size=2)
        plain.add(row(z), y)
        rebuilt.add(row(z), y, z)
        np.testing.assert_array_equal(rebuilt.G, plain.G)
        np.testing.assert_array_equal(rebuilt.B, plain.B)
    np.testing.assert_array_equal(rebuilt.rows()[0], plain.rows()[0])
    with pytest.raises(sc.ParameterError, match="record"):
        rebuilt.add(row(z), y)
    with pytest.raises(sc.ParameterError, match="width"):
        Database(4, 2, 5, row=row)


def test_exponentially_weighted_database_stores_nothing():
    # memory N: G = Σ β^age θθᵀ with β = 1 − 1/N, and no rows are kept
    rng = np.random.default_rng(2)
    db = Database(3, 2, 10, memory=4)
    T, Y = rng.normal(size=(25, 3)), rng.normal(size=(25, 2))
    for t, y in zip(T, Y):
        db.add(t, y)
    w = (1 - 1 / 4) ** np.arange(24, -1, -1)
    np.testing.assert_allclose(db.G, (T * w[:, None]).T @ T, rtol=1e-12)
    np.testing.assert_allclose(db.B, (T * w[:, None]).T @ Y, rtol=1e-12)
    assert db.records.size == db.xdot.size == 0 and db.size == 10 and db.total_added == 25
    assert db.rows()[0].shape == (0, 3)
    with pytest.raises(sc.ParameterError, match="memory"):
        Database(3, 2, 10, memory=0)
