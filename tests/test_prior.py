"""A prior model: its projection onto Φ, the fit drawn towards it, control from the first sample."""

import dataclasses
import json
import math
import pathlib

import casadi as ca
import numpy as np
import pytest

from solcasadi import io, load_system, readable
from solcasadi.cli import main
from solcasadi.controller import SOLController, model_class_columns
from solcasadi.exceptions import ArgumentError, DimensionError, ParameterError
from solcasadi.identify import Database, OnlineIdentifier
from solcasadi.lqr import linearize
from solcasadi.prior import ProjectedPrior, project_prior, prior_box, scaled_parameters, scaled_prior
from solcasadi.runs import run_learning, sweep, with_wrong_prior
from solcasadi.settings import Exploration, FifoDatabase, Identification
from solcasadi.systems import cartpole, double_pendulum, get_system, lorenz, pendulum



def _projection(system, prior=None):
    pr = system.problem()
    lo, hi = prior_box(system)
    return pr, project_prior(pr, prior or system.dynamics, lo, hi, model_class_columns(pr, system.settings))


def _model(pr, Xi):
    x, u = ca.SX.sym("x", pr.n), ca.SX.sym("u", pr.m)
    return ca.Function("m", [x, u], [ca.mtimes(ca.DM(Xi), pr.theta(x, u))])


@pytest.mark.parametrize("module, fixed", [
    (pendulum, lambda x, u: ca.vertcat(-x[1], -9.8 / 0.5 * ca.sin(x[0]) - 0.1 / 0.1 * x[1] + u[0] / (0.1 * 0.5 ** 2))),
    (lorenz, lambda x, u: ca.vertcat(10.0 * (x[1] - x[0]) + u[0], -x[1] + x[0] * (28.0 - x[2]),
                                     x[0] * x[1] - 8.0 / 3.0 * x[2])),
])
def test_parameterised_dynamics_are_the_paper_equations(module, fixed):
    x, u = ca.SX.sym("x", 3 if module is lorenz else 2), ca.SX.sym("u", 1)
    f = ca.Function("f", [x, u], [module.dynamics(x, u) - fixed(x, u)])
    for z in np.random.default_rng(0).uniform(-2, 2, (5, x.numel() + 1)):
        assert np.all(np.asarray(f(z[:-1], z[-1:])) == 0.0)


ZOO = sorted((pathlib.Path(__file__).resolve().parents[1] / "examples" / "systems").glob("*.py"))
ZOO = [f for f in ZOO if f.stem != "coupled_pendulums"]           # the scaling chain, not a zoo plant


@pytest.mark.parametrize("path", ZOO, ids=[f.stem for f in ZOO])
def test_every_parameter_of_a_zoo_plant_enters_its_dynamics(path):
    # a wrong prior scales each parameter: one the dynamics ignore would make the prior less wrong than stated
    system = load_system(f"{path}:system")
    assert system.parameters
    rng = np.random.default_rng(0)
    X = rng.uniform(system.initial_low, system.initial_high, (8, system.n)) + 1e-3 * rng.standard_normal((8, system.n))
    U = rng.uniform(-0.1, 0.1, (8, system.m))
    x, u = ca.SX.sym("x", system.n), ca.SX.sym("u", system.m)

    def values(params):
        f = ca.Function("f", [x, u], [system.dynamics(x, u, params)])
        return np.array([np.asarray(f(a, b)).ravel() for a, b in zip(X, U)])

    base = values(system.parameters)
    f0 = ca.Function("f", [x, u], [system.dynamics(x, u)])
    assert np.array_equal(base, np.array([np.asarray(f0(a, b)).ravel() for a, b in zip(X, U)]))
    for name in system.parameters:
        changed = values({**system.parameters, name: 1.1 * system.parameters[name]})
        assert np.max(np.abs(changed - base)) > 1e-9 * max(1.0, np.max(np.abs(base))), name


def test_a_prior_in_the_span_of_phi_is_projected_exactly():
    s = get_system("pendulum")
    pr, pp = _projection(s)
    assert pp.residual < 1e-12 and np.all(pp.row_residuals < 1e-12)
    assert readable.equations(pr.bases, 1, pp.Xi, 3) == ["ẋ1 = -1.000 x2", "ẋ2 = -1.000 x2 - 19.600 sin(x1) + 40.000 u"]


def test_the_projection_keeps_the_prior_linearisation_at_the_reference():
    s = double_pendulum.system(0.3)
    prior, _ = scaled_prior(s, 7, 0.3)
    pr, pp = _projection(s, prior)
    assert 0 < pp.residual < 0.2              # the double pendulum's M(y)⁻¹ is not in Φ
    x, u = ca.SX.sym("x", 6), ca.SX.sym("u", 1)
    A0, B0 = linearize(ca.Function("f", [x, u], [prior(x, u)]), np.zeros(6))
    A, B = linearize(_model(pr, pp.Xi), np.zeros(6))
    assert np.allclose(A, A0, atol=1e-9) and np.allclose(B, B0, atol=1e-12)


def test_samples_are_evaluated_in_chunks_with_the_values_of_one_map(monkeypatch):
    import solcasadi.prior as prior_module
    pr = get_system("double_pendulum").problem()
    rng = np.random.default_rng(1)
    X, U = rng.uniform(-1, 1, (23, pr.n)), rng.uniform(-1, 1, (23, pr.m))
    monkeypatch.setattr(prior_module, "_CHUNK", 5)              # four full chunks and a padded one
    got = prior_module._on_samples(pr.theta, X, U)
    assert np.array_equal(got, np.asarray(pr.theta.map(23)(X.T, U.T), dtype=float).T)


def test_projection_errors_name_the_argument():
    s = get_system("pendulum")
    pr = s.problem()
    with pytest.raises(ArgumentError, match="callable"):
        project_prior(pr, 3.0, -np.ones(2), np.ones(2))
    with pytest.raises(DimensionError, match="must return 2 entries"):
        project_prior(pr, lambda x, u: x[0], -np.ones(2), np.ones(2))
    with pytest.raises(ParameterError, match="low <= high"):
        project_prior(pr, s.dynamics, np.ones(2), -np.ones(2))
    with pytest.raises(ParameterError, match="weight"):
        project_prior(pr, s.dynamics, -np.ones(2), np.ones(2), weight=0.0)
    with pytest.raises(ArgumentError, match="prior of system"):
        dataclasses.replace(s, prior="not a model")


def test_scaled_parameters_are_seeded_independent_and_within_the_spread():
    p = pendulum.PARAMETERS
    a, b = scaled_parameters(p, 3, 0.3), scaled_parameters(p, 3, 0.3)
    assert a == b and a != scaled_parameters(p, 4, 0.3)
    assert all(0.7 <= a[k] / p[k] <= 1.3 for k in p)
    assert scaled_parameters(p, 3, 0.0) == p
    with pytest.raises(ParameterError, match="spread"):
        scaled_parameters(p, 3, 1.0)


@pytest.mark.parametrize("memory", [None, 50])
def test_database_residual_matches_the_rows(memory):
    rng = np.random.default_rng(1)
    db = Database(4, 2, 30, memory=memory)
    rows = []
    for _ in range(75):                          # past two FIFO refreshes
        t, y = rng.normal(size=4), rng.normal(size=2)
        db.add(t, y)
        rows.append((t, y))
    Xi = rng.normal(size=(2, 4))
    if memory:
        beta = 1 - 1 / memory
        direct = sum(beta ** (74 - k) * np.sum((y - Xi @ t) ** 2) for k, (t, y) in enumerate(rows))
    else:
        direct = sum(np.sum((y - Xi @ t) ** 2) for t, y in rows[-30:])
    assert math.isclose(db.residual(Xi), direct, rel_tol=1e-9)


def _identifier(prior_Xi, weight=10.0):
    pp = ProjectedPrior(np.array(prior_Xi, dtype=float), 0.0, np.zeros(1), np.eye(4), -np.ones(1), np.ones(1),
                        100, weight)
    return OnlineIdentifier(1, 4, Identification(threshold=0.05, min_samples=5), FifoDatabase(capacity=100),
                            prior=pp)


def test_exact_data_overrule_a_wrong_prior():
    rng = np.random.default_rng(0)               # ẋ = 2x + 3u sampled exactly; the prior says x + u
    idf = _identifier([[0.0, 1.0, 1.0, 0.0]])    # Θ = [1, x, u, x·u]
    assert np.array_equal(idf.Xi, [[0.0, 1.0, 1.0, 0.0]])
    for _ in range(60):
        x, u = rng.normal(), rng.normal()
        idf.observe(np.array([1.0, x, u, x * u]), np.array([2 * x + 3 * u]))
        idf.fit()
    assert np.allclose(idf.Xi, [[0.0, 2.0, 3.0, 0.0]], atol=1e-6)
    assert idf.prior_weight < 1e-4               # faded: the model explains the data, the prior does not


def test_where_the_data_are_silent_the_prior_holds():
    idf = _identifier([[0.0, 1.0, 1.0, 0.0]])
    for _ in range(10):                          # data that excite only the constant column
        idf.observe(np.array([1.0, 0.0, 0.0, 0.0]), np.array([0.0]))
        idf.fit()
    assert idf.fits > 0 and np.allclose(idf.Xi, [[0.0, 1.0, 1.0, 0.0]])
    assert idf.prior_weight == 10.0              # the prior explains these data as well as the model


def test_the_controller_acts_on_the_prior_from_the_first_sample():
    s = get_system("pendulum")
    prior, _ = scaled_prior(s, 0, 0.3)
    st = s.settings.with_(exploration=Exploration(amplitude=0.0, time=0.0))
    ctrl = SOLController(s.problem(), st, prior=prior, prior_box=s.prior_box())
    u = ctrl.step(np.array([0.3, 0.0]))
    assert ctrl.has_model and not ctrl.identifier.has_model
    assert u[0] > 0 and np.any(ctrl.P != 0)      # against gravity (ẋ2 = −19.6 sin x1 + 40u), no data needed
    with pytest.raises(ParameterError, match="exploration"):       # no prior, no exploration: never acts
        SOLController(s.problem(), st).step(np.array([0.3, 0.0]))


def test_the_warm_start_is_taken_on_the_prior_at_the_first_step():
    s = double_pendulum.system(0.1)
    ctrl = with_wrong_prior(s, 1, 0.3).controller(0, native=False)
    ctrl.step(np.zeros(6))
    assert ctrl.stats.extra.get("warm_starts") == 1


def test_lqr_on_a_model_differs_from_lqr_on_the_truth():
    s = cartpole.system()
    prior, _ = scaled_prior(s, 2, 0.3)
    K_true, K_prior = s.lqr().K, s.lqr(prior).K
    assert K_true.shape == K_prior.shape and not np.allclose(K_true, K_prior)
    assert np.allclose(s.lqr(s.dynamics).K, K_true)


def test_a_wrong_prior_on_the_pendulum_still_learns_the_truth():
    s = get_system("pendulum")
    res, ctrl, _ = run_learning(with_wrong_prior(s, 0, 0.3), [3.27, 1.92], 0)
    assert res["regulated"] and res["prior_used"] and res["prior_residual"] < 1e-12
    assert ctrl.equations() == ["ẋ1 = -1.000 x2", "ẋ2 = -1.000 x2 - 19.601 sin(x1) + 40.002 u"]
    bare, _, _ = run_learning(s, [3.27, 1.92], 0)
    assert not bare["prior_used"] and bare["prior_residual"] is None


def test_save_load_resumes_a_run_with_a_prior_exactly(tmp_path):
    s = with_wrong_prior(get_system("pendulum"), 0, 0.3)
    a = s.controller(0, native=False)
    f = s.f()
    x = np.array([0.5, 0.0])
    for _ in range(150):
        u = a.step(x)
        x = x + s.settings.h * np.asarray(f(x, u)).ravel()
    b = io.load(io.save(a, tmp_path / "c.npz"), native=False)
    assert np.array_equal(b.prior.Xi, a.prior.Xi) and np.array_equal(b.prior.gram, a.prior.gram)
    assert b.prior.weight == a.prior.weight
    assert np.array_equal(b.identifier.db.yy, a.identifier.db.yy)
    a.reset_episode()                            # load starts the next episode; so does the original
    for _ in range(150):
        assert np.array_equal(a.step(x), b.step(x))
        x = x + s.settings.h * np.asarray(f(x, a._u)).ravel()
    assert np.array_equal(a.Xi, b.Xi) and np.array_equal(a.P, b.P)


def test_sweep_with_a_wrong_prior_runs_the_baselines():
    res = sweep("pendulum", seeds=2, first_seed=0, workers=1, prior_spread=0.3)
    assert res["prior_spread"] == 0.3 and res["median_prior_residual"] < 1e-12
    for r in res["runs"]:
        assert r["prior_used"] and {"lqr_prior_regulated", "no_prior_regulated", "no_prior_cost"} <= set(r)
    assert res["lqr_regulated"] == sum(r["lqr_regulated"] for r in res["runs"])
    with pytest.raises(ParameterError, match="prior_spread"):
        sweep("pendulum", seeds=1, workers=1, prior_spread=1.5)


def test_cli_reports_the_prior(capsys):
    assert main(["run", "pendulum", "--x0", "1.0", "0.0", "--prior-spread", "0.3", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["prior_used"] is True and out["prior_residual"] < 1e-12
    assert main(["run", "pendulum", "--x0", "1.0", "0.0", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["prior_used"] is False and out["prior_residual"] is None
