"""SOLController: the step API, bad input, exploration and the stiff-P recovery."""

import numpy as np
import pytest

import solcasadi as sc
from solcasadi import bases as B
from conftest import flat_settings


@pytest.fixture
def pendulum():
    return sc.get_system("pendulum")


@pytest.mark.parametrize("x, exc, match", [
    ([np.nan, 0.0], sc.ParameterError, "finite"),
    ([np.inf, 0.0], sc.ParameterError, "finite"),
    ([0.0, 0.0, 0.0], sc.DimensionError, "2 entries"),
    ([[0.0, 1.0]], sc.DimensionError, "shape"),
    ("ab", sc.ArgumentError, "numeric"),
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
    """The measured pitfall: W = 0 ⇒ u = 0 ⇒ Φu columns are zero.  Frozen at W_j = 0 the
    controller never acts; a learning one refuses that setup, and exploration fixes it."""
    plant = pendulum.plant()
    silent = pendulum.controller(settings=pendulum.settings.with_(explore_amplitude=0.0))
    silent.learning = False                     # frozen: the user's choice, run as asked
    tr = sc.simulate(plant, silent, [0.3, 0.0], 0.5, domain=pendulum.domain)
    assert np.all(tr.u == 0.0)
    for field in ("exploration.amplitude", "exploration.time"):
        ctrl = pendulum.controller(settings=pendulum.settings.with_(**{field: 0.0}))
        with pytest.raises(sc.ParameterError, match=f"{field}=0.0.*suggest_settings"):
            ctrl.step([0.3, 0.0])
        assert ctrl.stats.samples == 0
    ctrl = pendulum.controller(settings=pendulum.settings.with_(explore_amplitude=0.5))
    sc.simulate(plant, ctrl, [0.3, 0.0], 2.0, domain=pendulum.domain)
    assert ctrl.Xi[1, 5] == pytest.approx(40.0, rel=1e-2)   # coefficient of u in ẋ2 (true 40)


def test_a_model_with_an_input_gain_needs_no_exploration(pendulum):
    """Not refused when u ≡ 0 is not certain: W_j already nonzero (a loaded model), or bounds without 0."""
    ctrl = pendulum.controller(settings=pendulum.settings.with_(explore_amplitude=0.0))
    Xi = np.zeros_like(ctrl.Xi)
    Xi[1, 5] = 40.0
    ctrl.identifier.Xi = Xi
    assert np.all(np.isfinite(ctrl.step([0.3, 0.0])))
    pr = sc.SOLProblem(B.constant(2) + B.linear(2), 1, np.eye(2), 1.0, u_min=0.5, u_max=1.0)
    assert ctrl.step([0.3, 0.0]) is not None
    assert sc.SOLController(pr, sc.SOLSettings()).step([0.1, 0.0])[0] == 0.5

def test_stiff_model_never_gives_nonfinite_u_and_is_counted():
    pr = sc.SOLProblem(B.linear(2) + B.constant(2), 1, np.eye(2), 1.0)
    ctrl = sc.SOLController(pr, flat_settings(min_samples=5, capacity=10))
    huge = np.zeros((2, pr.K))
    huge[:, :2] = [[1e5, 0.0], [0.0, 1e5]]      # absurd early model: P-ODE blows up at h = 10 ms
    ctrl.identifier.Xi = huge
    ctrl.learning = False
    for k in range(20):
        u = ctrl.step([1.0, -1.0])
        assert np.all(np.isfinite(u))
        assert np.all(np.isfinite(ctrl.P)) and np.abs(ctrl.P).max() <= sc.pupdate.P_LIMIT
    assert ctrl.stats.capped_updates > 0


def test_stiff_p_ode_takes_enough_substeps_for_the_true_fixed_point():
    """RK4 at 10 ms on a fast Riccati ODE overshoots onto a spurious fixed point (4614 here,
    found before the stiffness bound existed); the bound-chosen substeps reach the true one."""
    pr = sc.SOLProblem(B.linear(1) + B.constant(1), 1, np.eye(1), 1.0)
    ctrl = sc.SOLController(pr, flat_settings(min_samples=5, capacity=10, p_substeps=1))
    ctrl.identifier.Xi = np.array([[1000.0, 0.0, 1.0, 0.0]])   # ẋ = 1000 x + x u: at x = 0.5, B = 0.5
    ctrl.learning = False
    for _ in range(50):
        ctrl.step([0.5])
    assert ctrl.stats.stiff_updates > 0 and ctrl.stats.p_resets == 0
    import control
    _, S, _ = control.lqr(np.array([[1000.0]]), np.array([[0.5]]), np.eye(1), np.eye(1))
    assert ctrl.P[0, 0] == pytest.approx(S[0, 0], rel=1e-9)


def test_saturation_respects_bounds():
    pr = sc.SOLProblem(B.linear(2) + B.constant(2), 1, np.eye(2), 1.0, u_min=-0.1, u_max=0.2)
    ctrl = sc.SOLController(pr, flat_settings(explore_amplitude=5.0, explore_time=10.0))
    us = np.array([ctrl.step([0.1, 0.2]) for _ in range(200)])
    assert us.min() >= -0.1 and us.max() <= 0.2 and us.min() < 0 < us.max()


def test_settings_are_validated():
    with pytest.raises(sc.ParameterError, match="derivative"):
        flat_settings(derivative="central")
    with pytest.raises(sc.ParameterError, match="min_samples"):
        flat_settings(min_samples=500, capacity=100)
    with pytest.raises(sc.ParameterError, match="unknown setting 'lamda'"):
        sc.SOLSettings().with_(lamda=0.1)


def test_same_seed_same_run(pendulum):
    plant = pendulum.plant()
    a = sc.simulate(plant, pendulum.controller(seed=5), [1.0, 0.5], 2.0)
    b = sc.simulate(plant, pendulum.controller(seed=5), [1.0, 0.5], 2.0)
    c = sc.simulate(plant, pendulum.controller(seed=6), [1.0, 0.5], 2.0)
    assert np.array_equal(a.x, b.x) and not np.array_equal(a.x, c.x)


def _explore_only(settings):
    """A 1-state controller whose learning is off and model zero, so u is the exploration alone."""
    pr = sc.SOLProblem(B.constant(1) + B.linear(1), 1, np.eye(1), 1.0)
    ctrl = sc.SOLController(pr, settings)
    ctrl.learning = False
    return ctrl


def _episode_inputs(ctrl, steps):
    return np.array([ctrl.step([0.1])[0] for _ in range(steps)])


def test_exploration_is_off_in_later_episodes_unless_explore_episodes():
    base = flat_settings(h=0.01, control_every=1, explore_amplitude=1.0, explore_time=0.5, seed=3)
    old = _explore_only(base)
    first = _episode_inputs(old, 100)
    old.reset_episode()
    assert np.any(first[:50] != 0) and np.all(first[50:] == 0)
    assert np.all(_episode_inputs(old, 100) == 0)            # the old behaviour: one window per controller life
    new = _explore_only(base.with_(explore_episodes=True))
    assert np.array_equal(_episode_inputs(new, 100), first)   # first episode unchanged
    seconds = []
    for _ in range(2):
        new.reset_episode()
        u = _episode_inputs(new, 100)
        assert np.any(u[:50] != 0) and np.all(u[50:] == 0) and np.abs(u).max() <= 1.0
        seconds.append(u)
    assert not np.allclose(seconds[0][:50], first[:50]) and not np.allclose(seconds[0][:50], seconds[1][:50])


def test_row_weight_is_in_the_costs_metric():
    Q = np.diag([4.0, 1.0])
    pr = sc.SOLProblem(B.constant(2) + B.linear(2), 1, Q, 1.0)
    plain = sc.SOLController(pr, flat_settings(h=0.01, min_samples=5, explore_amplitude=1.0, explore_time=1.0))
    weighted = sc.SOLController(pr, flat_settings(h=0.01, min_samples=5, weight_sigma=0.5,
                                                  explore_amplitude=1.0, explore_time=1.0))
    xa, xb = np.array([0.2, -0.1]), np.array([0.22, -0.12])
    for c in (plain, weighted):
        c.step(xa)
        c.step(xb)
    xs = 0.5 * (xa + xb)                                   # the midpoint pair's state
    w = np.exp(-(xs @ Q @ xs) / 0.5 ** 2)
    assert weighted.identifier.db.theta(0) == pytest.approx(np.sqrt(w) * plain.identifier.db.theta(0), rel=1e-12)
    assert weighted.identifier.db.xdot[0] == pytest.approx(np.sqrt(w) * plain.identifier.db.xdot[0], rel=1e-12)


class _RowsController(sc.SOLController):
    """The database layout before records: Θ rows stored as admitted."""

    def _record_layout(self, native):
        return {}


@pytest.mark.parametrize("changes", [{}, {"weight_sigma": 0.8},
                                     {"derivative": "backward"}])
def test_records_rebuild_the_rows_bit_for_bit(pendulum, changes):
    # the database keeps (x, u) per sample and rebuilds Θ·√w for the FIFO downdate and
    # the periodic recomputation: the run is the same as with the stored rows, to the bit
    s = pendulum.settings.with_(capacity=40, admit_tol=0.0, **changes)    # admit all: many downdates
    pr = pendulum.problem()
    a, b = sc.SOLController(pr, s), _RowsController(pr, s)
    assert a.identifier.db.records.shape == (40, pr.n + pr.m) and b.identifier.db.records.shape == (40, pr.K)
    plant, x, t = pendulum.plant(), np.array(pendulum.sample_x0(2), float), 0.0
    for _ in range(1500):
        u = a.step(x)
        np.testing.assert_array_equal(u, b.step(x))
        x, _ = plant.advance(x, u, t, s.h)
        t += s.h
    assert a.identifier.db.total_added > 2 * 40                      # downdates and refreshes happened
    np.testing.assert_array_equal(a.identifier.db.G, b.identifier.db.G)
    np.testing.assert_array_equal(a.Xi, b.Xi)
    np.testing.assert_array_equal(a.identifier.db.rows()[0], b.identifier.db.rows()[0])


@pytest.mark.parametrize("hold", [False, True])
def test_hold_until_model_holds_P_until_the_first_fit(hold):
    from solcasadi.runs import run_closed_loop
    sy = sc.get_system("pendulum")
    st = sy.settings.with_(**{"p_update.hold_until_model": hold})
    x0 = sy.paper_x0[0]
    early = sy.controller(0, st)
    run_closed_loop(sy, early, x0, (st.identification.min_samples - 5) * st.h)     # stops before the first fit
    assert not early.identifier.has_model and early.stats.control_updates > 0
    if hold:
        assert np.abs(early.P).max() == 0.0            # P₀ = 0 held
    else:
        assert np.abs(early.P).max() > 0.0             # the paper's loop: P grew with the zero model
    later = sy.controller(0, st)
    run_closed_loop(sy, later, x0, (st.identification.min_samples + 4 * st.control_every) * st.h)
    assert later.identifier.has_model and np.abs(later.P).max() > 0.0   # and grows once there is one


def test_suggested_settings_hold_P_until_the_first_model():
    from solcasadi.systems import get_system
    pr = get_system("lorenz").problem()
    assert sc.suggest_settings(pr, 0.005).p_update.hold_until_model is True
    assert sc.SOLSettings().p_update.hold_until_model is False
