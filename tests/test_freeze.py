"""SOLController.freeze: the learned policy, run again from any x0, with nothing learning."""

import numpy as np
import pytest

from solcasadi import io as sio
from solcasadi.runs import FrozenRun, run_closed_loop, run_frozen, run_learning
from solcasadi.systems import get_system

PEND = get_system("pendulum")


@pytest.fixture(scope="module")
def learned():
    res, ctrl, _ = run_learning(PEND, seed=0)
    assert res["regulated"]
    return ctrl


def test_freeze_keeps_model_and_p_and_leaves_the_original_alone(learned):
    Xi, P, stats = learned.Xi.copy(), learned.P.copy(), learned.summary()
    policy = learned.freeze()
    assert policy.frozen and not learned.frozen
    assert not policy.learning and not policy.adapt_P and learned.learning and learned.adapt_P
    np.testing.assert_array_equal(policy.Xi, Xi)
    np.testing.assert_array_equal(policy.P, P)
    for x0 in ([1.0, 0.5], [-2.0, 1.0]):
        policy.reset_episode()
        tr = run_closed_loop(PEND, policy, x0)
        assert np.linalg.norm(tr.x[-1]) < PEND.tolerance, x0
        np.testing.assert_array_equal(policy.Xi, Xi)      # nothing was learned on the way
        np.testing.assert_array_equal(policy.P, P)
    assert policy.identifier.db.total_added == learned.identifier.db.total_added
    np.testing.assert_array_equal(learned.Xi, Xi)          # the original is untouched
    np.testing.assert_array_equal(learned.P, P)
    assert learned.summary() == stats


def test_frozen_policy_applies_the_law_without_exploration():
    # 0.5 s of learning: the 1 s exploration window is still open when the controller is frozen
    _, ctrl, _ = run_learning(PEND, [0.3, 0.0], seed=3, duration=0.5)
    policy = ctrl.freeze()
    u = policy.step([0.0, 0.0])
    law = np.asarray(policy.problem.control(np.zeros(2), policy.P, policy.Xi)).ravel()
    np.testing.assert_allclose(u, policy.problem.saturate(law), atol=0)
    still = ctrl.step([0.0, 0.0])       # the learning controller adds its exploration to the law
    assert not np.allclose(still, u)


def test_run_frozen_is_repeatable_and_equals_the_loaded_frozen_file(learned, tmp_path):
    a, b = run_frozen(PEND, learned, [1.0, 0.5]), run_frozen("pendulum", learned, [1.0, 0.5])
    assert isinstance(a, FrozenRun) and a.result["regulated"] and a.result["cost_comparable"]
    np.testing.assert_array_equal(a.trajectory.x, b.trajectory.x)
    loaded = sio.load(sio.save(learned, tmp_path / "pend"), frozen=True)
    c = run_frozen(PEND, loaded, [1.0, 0.5])
    np.testing.assert_array_equal(a.trajectory.x, c.trajectory.x)
