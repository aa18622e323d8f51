"""States the dynamics do not depend on (``SOLProblem(invariant_states=...)``): the model-class mask."""

import numpy as np
import pytest

from solcasadi import bases as B
from solcasadi import io as sio
from solcasadi.controller import SOLController, model_class_columns
from solcasadi.exceptions import ArgumentError, ParameterError
from solcasadi.problem import SOLProblem
from solcasadi.systems import double_pendulum as dp
from conftest import flat_settings


def _chosen(pr, mask):
    names = pr.bases.names
    return [names[i] if i < pr.p else names[i - pr.p] + "*u" for i in np.flatnonzero(mask)]


def _dp_problem(invariant):
    s = dp.system()
    return SOLProblem(dp.make_bases(), 1, s.Q, s.R, s.gamma, invariant_states=invariant)


def test_invariant_states_leave_out_every_column_whose_basis_depends_on_them():
    pr = _dp_problem((0,))
    assert pr.invariant_states == (0,)
    assert _chosen(pr, pr.invariant_bases()) == ["x1", "x1^2"]
    odd = model_class_columns(pr, flat_settings(model_class="odd"))
    assert _chosen(pr, odd) == ["x2", "x3", "x4", "x5", "x6", "1*u"] + [f"x{i}^2*u" for i in range(2, 7)]
    lin = model_class_columns(pr, flat_settings(model_class="linear"))
    assert _chosen(pr, lin) == ["x2", "x3", "x4", "x5", "x6", "1*u"]
    full = model_class_columns(pr, flat_settings(model_class="full"))
    dropped = [nm for nm in _chosen(pr, np.ones(pr.K, bool)) if nm not in _chosen(pr, full)]
    assert dropped == ["x1", "x1^2", "x1*u", "x1^2*u"]
    # without invariant states the masks are the model classes' own (None: every column)
    pr0 = _dp_problem(())
    assert model_class_columns(pr0, flat_settings(model_class="full")) is None
    assert "x1" in _chosen(pr0, model_class_columns(pr0, flat_settings(model_class="odd")))
    # a basis mixing an invariant state with another one goes too
    x = B.state(3)
    pc = SOLProblem(B.constant(3) + B.linear(3) + B.custom([x[0] * x[1], x[1] * x[2]], ["x1 x2", "x2 x3"]),
                    1, np.eye(3), 1.0, invariant_states=[0])
    assert _chosen(pc, pc.invariant_bases()) == ["x1", "x1 x2"]


def test_invariant_states_are_checked():
    with pytest.raises(ParameterError, match="invariant_states must be state indices in 0..5"):
        _dp_problem((6,))
    with pytest.raises(ParameterError, match="invariant_states must not repeat"):
        _dp_problem((1, 1))
    with pytest.raises(ParameterError, match="invariant_states"):
        _dp_problem((True,))
    with pytest.raises(ArgumentError, match="invariant_states must be a sequence"):
        _dp_problem(0)


def test_fit_without_the_invariant_state_recovers_a_plant_whose_data_confound_it():
    # ẋ1 = x2, ẋ2 = -3 x2 + u + 0.3 x2³ does not depend on x1; the model class {x, u} cannot hold
    # the cubic term.  On data where x1 moves with x2 (x1 = 2 x2 + a small offset) least squares
    # puts that residual on the weak direction x1 - 2 x2, with large cancelling coefficients;
    # leaving x1 out (invariant_states=[0]) gives the best linear fit in x2 alone
    pr = SOLProblem(B.constant(2) + B.linear(2), 1, np.eye(2), 1.0, invariant_states=[0])
    pr0 = SOLProblem(B.constant(2) + B.linear(2), 1, np.eye(2), 1.0)
    rng = np.random.default_rng(4)
    x2 = rng.uniform(-1, 1, 300)
    X = np.column_stack([2 * x2 + 1e-3 * rng.normal(size=300), x2])
    U = rng.uniform(-1, 1, (300, 1))
    Y = np.column_stack([X[:, 1], -3 * X[:, 1] + U[:, 0] + 0.3 * X[:, 1] ** 3])
    fits = {}
    for name, p in (("invariant", pr), ("plain", pr0)):
        ident = SOLController(p, flat_settings(model_class="linear", threshold=0.0, admit_tol=0.0,
                                             min_samples=50, capacity=1000)).identifier
        for x, u, y in zip(X, U, Y):
            ident.observe(np.asarray(p.theta(x, u)).ravel(), y, record=np.r_[x, u])
        assert ident.fit()
        fits[name] = ident.Xi
    names = pr.bases.names
    i1, i2 = names.index("x1"), names.index("x2")
    inv, plain = fits["invariant"], fits["plain"]
    np.testing.assert_allclose(inv[:, i1], 0.0, atol=0.0)
    np.testing.assert_allclose(inv[:, i2], [1.0, -3.0], atol=0.25)    # -3 + the cubic's secant
    assert abs(plain[1, i1]) > 0.5 and abs(plain[1, i2] + 3.0) > 1.0  # confounded: weight on x1


def test_saved_controller_keeps_its_invariant_states(tmp_path):
    pr = _dp_problem((0,))
    ctrl = SOLController(pr, dp.SETTINGS)
    loaded = sio.load(sio.save(ctrl, tmp_path / "dp"))
    assert loaded.problem.invariant_states == (0,)
    np.testing.assert_array_equal(loaded.identifier.columns, ctrl.identifier.columns)


@pytest.mark.parametrize("name", ["cartpole", "double_pendulum"])
def test_shipped_invariant_states_are_true_of_the_plant(name):
    # a declaration the plant does not satisfy would silently drop columns the true model needs
    import casadi as ca
    from solcasadi.systems import get_system
    s = get_system(name)
    assert s.invariant_states
    x, u = ca.SX.sym("x", s.n), ca.SX.sym("u", s.m)
    f = s.dynamics(x, u)
    for k in range(s.n):
        assert ca.depends_on(f, x[k]) == (k not in s.invariant_states), (name, k)


def test_cartpole_model_leaves_out_the_cart_position():
    from solcasadi.systems import get_system
    pr = get_system("cartpole").problem()
    assert _chosen(pr, pr.invariant_bases()) == ["x3", "x3^2", "x3^3", "sin(x3)", "cos(x3)"]


def test_the_linear_class_until_n_samples_then_the_full_class_less_invariant_columns():
    # ẋ2 has a cubic term the linear class cannot hold: fitted only once model_class_until samples are in
    pr = SOLProblem(B.constant(2) + B.linear(2) + B.monomials(2, [3]), 1, np.eye(2), 1.0, invariant_states=[0])
    rng = np.random.default_rng(5)
    X = rng.uniform(-1, 1, (200, 2))
    U = rng.uniform(-1, 1, (200, 1))
    Y = np.column_stack([X[:, 1], -3 * X[:, 1] + U[:, 0] + 0.5 * X[:, 1] ** 3])
    ctrl = SOLController(pr, flat_settings(model_class="linear", model_class_until=100, threshold=0.0,
                                           admit_tol=0.0, min_samples=40, capacity=1000))
    ident = ctrl.identifier
    names = pr.bases.names
    cube = names.index("x2^3")
    for k, (x, u, y) in enumerate(zip(X, U, Y)):
        ident.observe(np.asarray(pr.theta(x, u)).ravel(), y, record=np.r_[x, u])
        if k + 1 in (60, 150):
            assert ident.fit()
            if k + 1 == 60:          # the linear class: no cubic column
                assert ident.Xi[1, cube] == 0.0
            else:                    # the full class: the cubic term, and still nothing on the invariant x1
                assert ident.Xi[1, cube] == pytest.approx(0.5, abs=1e-8)
                assert not np.any(ident.Xi[:, np.tile(pr.invariant_bases(), 1 + pr.m)])
