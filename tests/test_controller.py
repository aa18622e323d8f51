"""SOLController: the step API, bad input, exploration and the stiff-P recovery."""

import numpy as np
import pytest

import solcasadi as sc
from solcasadi import bases as B


@pytest.fixture
def pendulum():
    return sc.get_system("pendulum")


@pytest.mark.parametrize("x, exc, match", [
    ([np.nan, 0.0], sc.ParameterError, "finite"),
    ([np.inf, 0.0], sc.ParameterError, "finite"),
    ([0.0, 0.0, 0.0], sc.DimensionError, r"shape \(2,\)"),
    ([[0.0, 1.0]], sc.DimensionError, "shape"),
    ("ab", sc.ParameterError, "numeric"),
])
def test_bad_state_is_refused_and_state_unchanged(pendulum, x, exc, match):
    ctrl = pendulum.controller()
    u0 = ctrl.step([0.1, 0.0])
    before = (ctrl.P.copy(), ctrl.identifier.db.size, ctrl.stats.samples)
    with pytest.raises(exc, match=match):
        ctrl.step(x)
    assert np.array_equal(before[0], ctrl.P) and before[1:] == (ctrl.identifier.db.size, ctrl.stats.samples)
    assert np.all(np.isfinite(u0))


def test_without_exploration_the_input_gain_is_never_learned(pendulum):
    """The measured pitfall: W = 0 ⇒ u = 0 ⇒ Φu columns are zero; exploration fixes it."""
    plant = pendulum.plant()
    for amp, learned in ((0.0, False), (0.5, True)):
        ctrl = pendulum.controller(settings=pendulum.settings.with_(explore_amplitude=amp))
        tr = sc.simulate(plant, ctrl, [0.3, 0.0], 2.0, domain=pendulum.domain)
        gain = ctrl.Xi[1, 5]            # coefficient of u in ẋ2 (true 40)
        if learned:
            assert gain == pytest.approx(40.0, rel=1e-2)
        else:
            assert gain == 0.0 and np.all(tr.u == 0.0)


def test_stiff_model_never_gives_nonfinite_u_and_is_counted():
    pr = sc.SOLProblem(B.linear(2) + B.constant(2), 1, np.eye(2), 1.0)
    ctrl = sc.SOLController(pr, sc.SOLSettings(min_samples=5, capacity=10, p_limit=1e6))
    huge = np.zeros((2, pr.K))
    huge[:, :2] = [[1e5, 0.0], [0.0, 1e5]]      # absurd early model: P-ODE blows up at h = 10 ms
    ctrl.identifier.Xi = huge
    ctrl.learning = False
    for k in range(20):
        u = ctrl.step([1.0, -1.0])
        assert np.all(np.isfinite(u))
        assert np.all(np.isfinite(ctrl.P)) and np.abs(ctrl.P).max() <= 1e6
    assert ctrl.stats.stiff_retries > 0


def test_stiff_p_ode_takes_enough_substeps_for_the_true_fixed_point():
    """RK4 at 10 ms on a fast Riccati ODE overshoots onto a spurious fixed point (4614 here,
    found before the stiffness bound existed); the bound-chosen substeps reach the true one."""
    pr = sc.SOLProblem(B.linear(1), 1, np.eye(1), 1.0)
    ctrl = sc.SOLController(pr, sc.SOLSettings(min_samples=5, capacity=10, p_substeps=1))
    ctrl.identifier.Xi = np.array([[1000.0, 1.0]])   # ẋ = 1000 x + x u: at x = 0.5, B = 0.5
    ctrl.learning = False
    for _ in range(50):
        ctrl.step([0.5])
    assert ctrl.stats.stiff_updates > 0 and ctrl.stats.p_resets == 0
    import control
    _, S, _ = control.lqr(np.array([[1000.0]]), np.array([[0.5]]), np.eye(1), np.eye(1))
    assert ctrl.P[0, 0] == pytest.approx(S[0, 0], rel=1e-9)


def test_saturation_respects_bounds():
    pr = sc.SOLProblem(B.linear(2) + B.constant(2), 1, np.eye(2), 1.0, u_min=-0.1, u_max=0.2)
    ctrl = sc.SOLController(pr, sc.SOLSettings(explore_amplitude=5.0, explore_time=10.0))
    us = np.array([ctrl.step([0.1, 0.2]) for _ in range(200)])
    assert us.min() >= -0.1 and us.max() <= 0.2 and us.min() < 0 < us.max()


def test_settings_are_validated():
    with pytest.raises(sc.ParameterError, match="derivative"):
        sc.SOLSettings(derivative="central")
    with pytest.raises(sc.ParameterError, match="min_samples"):
        sc.SOLSettings(min_samples=500, capacity=100)
    with pytest.raises(sc.ParameterError, match="unknown SOLSettings"):
        sc.SOLSettings().with_(lamda=0.1)


def test_same_seed_same_run(pendulum):
    plant = pendulum.plant()
    a = sc.simulate(plant, pendulum.controller(seed=5), [1.0, 0.5], 2.0)
    b = sc.simulate(plant, pendulum.controller(seed=5), [1.0, 0.5], 2.0)
    c = sc.simulate(plant, pendulum.controller(seed=6), [1.0, 0.5], 2.0)
    assert np.array_equal(a.x, b.x) and not np.array_equal(a.x, c.x)
