"""SOLController on gymnasium's Pendulum-v1 through reset/step."""

import numpy as np
import pytest

gym = pytest.importorskip("gymnasium")

from solcasadi import SolcasadiError  # noqa: E402
from solcasadi.gym_adapter import pendulum_v1_controller, pendulum_v1_state, run_episodes  # noqa: E402


def test_observation_to_state():
    th = np.array([-3.0, -0.4, 0.0, 0.7, 3.1])
    for t in th:
        np.testing.assert_allclose(pendulum_v1_state([np.cos(t), np.sin(t), 1.5]), [t, 1.5])
    with pytest.raises(SolcasadiError, match="3 entries"):
        pendulum_v1_state([1.0, 0.0])


def test_sol_holds_pendulum_v1_upright_within_the_torque_limit():
    env = gym.make("Pendulum-v1")
    try:
        ctrl = pendulum_v1_controller(env, seed=0)
        assert ctrl.settings.h == pytest.approx(env.unwrapped.dt)
        r = run_episodes(env, ctrl, pendulum_v1_state, episodes=3, seed=0, options={"x_init": 0.1, "y_init": 0.1})
    finally:
        env.close()
    assert r["success"], r["final_state"]
    assert r["peak_abs_u"] <= 2.0 + 1e-9
    x = r["last"]["x"]
    assert np.linalg.norm(x[-20:], axis=1).max() < 0.05
    # what it learned is the env's θ̈ = 15 sin θ + 3u (g = 10, m = l = 1)
    eq = ctrl.Xi[1]
    names = ctrl.problem.bases.names
    assert eq[names.index("sin(x1)")] == pytest.approx(15.0, rel=0.1)
    assert eq[ctrl.problem.p + names.index("1")] == pytest.approx(3.0, rel=0.3)
