"""solcasadi.gym.learn on gymnasium envs (Pendulum-v1, InvertedPendulum-v5), and the older Pendulum-v1 adapter."""

import numpy as np
import pytest

gym = pytest.importorskip("gymnasium")

from gymnasium.wrappers import RescaleAction  # noqa: E402

import solcasadi  # noqa: E402
from solcasadi import ArgumentError, DimensionError, ParameterError  # noqa: E402
from solcasadi.gym import EpisodeRecord, learn, mujoco_state, wrap_angles  # noqa: E402

NEAR_UP = {"x_init": 0.3, "y_init": 0.3}


def _mujoco(name):
    pytest.importorskip("mujoco")
    return gym.make(name)


@pytest.fixture
def pendulum():
    env = gym.make("Pendulum-v1")
    yield env
    env.close()


@pytest.fixture
def inverted():
    env = _mujoco("InvertedPendulum-v5")
    yield env
    env.close()


# --- Pendulum-v1 -----------------------------------------------------------------------------------
def test_learn_holds_pendulum_v1_upright_and_identifies_its_equation(pendulum):
    r = solcasadi.gym.learn(pendulum, episodes=2, seed=0, reset_options=NEAR_UP)
    assert r.h == pytest.approx(0.05) and r.settings.h == pytest.approx(0.05)
    assert r.angles == [0]
    assert len(r.episodes) == 2
    for rec in r.episodes:
        assert rec.steps == 200 and rec.truncated and not rec.terminated    # the time limit, not a failure
        assert np.all(np.abs(rec.u) <= 2.0 + 1e-9)
    assert r.success and r.episodes[-1].success, [np.abs(e.x[-20:, 0]).max() for e in r.episodes]
    assert np.all(np.abs(r.episodes[-1].x[-20:, 0]) < 0.1)
    assert r.steps_to_success == 200 * (r.first_success + 1)
    # the env's θ̈ = 15 sin θ + 3u (g = 10, m = l = 1), learned from the steps alone; within
    # |θ| <= 0.3, x1 and sin(x1) are nearly collinear, so their sum (the slope at upright) is what is pinned
    eq, names = r.controller.Xi[1], r.problem.bases.names
    assert eq[names.index("x1")] + eq[names.index("sin(x1)")] == pytest.approx(15.0, rel=0.1)
    assert eq[r.problem.p + names.index("1")] == pytest.approx(3.0, rel=0.3)


def test_records_have_the_fields_by_key_and_attribute(pendulum):
    r = learn(pendulum, episodes=1, seed=3, reset_options=NEAR_UP, max_steps=25)
    rec = r.episodes[0]
    assert isinstance(rec, EpisodeRecord)
    for key in ("steps", "terminated", "truncated", "return", "success", "x", "u", "rewards", "step_time"):
        assert key in rec
    assert rec.steps == rec["steps"] == 25
    assert getattr(rec, "return") == rec["return"] == rec.return_ == pytest.approx(rec.rewards.sum())
    assert rec.truncated and not rec.terminated          # cut by max_steps
    assert rec.x.shape == (26, 2) and rec.u.shape == (25, 1)
    with pytest.raises(AttributeError):
        rec.no_such_field


def test_angles_are_wrapped_only_where_declared(pendulum):
    def spin(env, rng):                  # start beyond π, spinning fast: θ crosses ±π again
        env.unwrapped.state = np.array([3.0, 7.0])

    wrapped = learn(pendulum, episodes=1, seed=0, reset_state=spin, max_steps=15).episodes[0].x
    assert np.all(np.abs(wrapped[:, 0]) <= np.pi)
    assert np.any(np.diff(wrapped[:, 0]) < -np.pi)       # it did wrap
    raw = learn(pendulum, episodes=1, seed=0, reset_state=spin, max_steps=15, angles=[]).episodes[0].x
    assert raw[0, 0] == pytest.approx(3.0) and raw[:, 0].max() > np.pi   # not declared: left alone
    assert wrapped[:, 1].max() > np.pi                        # θ̇ is not an angle: never wrapped
    np.testing.assert_allclose(wrap_angles([7.0, 7.0], [1]), [7.0, 7.0 - 2 * np.pi])


def test_asymmetric_bounds_of_a_rescaled_pendulum(pendulum):
    env = RescaleAction(pendulum, min_action=np.float32(0.0), max_action=np.float32(4.0))    # action 2 is zero torque
    r = learn(env, episodes=2, seed=0, reset_options=NEAR_UP)
    np.testing.assert_allclose(r.u_rest, [2.0])
    np.testing.assert_allclose([r.problem.u_min[0], r.problem.u_max[0]], [-2.0, 2.0])
    u = np.concatenate([rec.u.ravel() for rec in r.episodes])
    assert u.min() >= 0.0 and u.max() <= 4.0
    assert r.success
    # with the rest given as 0 the controller's own bounds are [0, 4], and the constant basis learns the offset
    r0 = learn(env, episodes=2, seed=0, reset_options=NEAR_UP, u_rest=0.0)
    np.testing.assert_allclose([r0.problem.u_min[0], r0.problem.u_max[0]], [0.0, 4.0])
    assert r0.success


def test_reset_P_starts_an_episode_from_P0(pendulum):
    def one_step_after(reset_P):
        first = learn(pendulum, episodes=2, seed=0, reset_options=NEAR_UP)      # same seed: same controller
        ctrl = first.controller
        learned = ctrl.P.copy()
        learn(pendulum, episodes=1, seed=1, reset_options=NEAR_UP, controller=ctrl, reset_P=reset_P, max_steps=1)
        return np.linalg.norm(ctrl.P - ctrl.P0), np.linalg.norm(learned - ctrl.P0)

    kept, learned = one_step_after(False)
    reset, _ = one_step_after(True)
    assert learned > 1.0
    assert kept == pytest.approx(learned, rel=0.2)       # one more step of the P-ODE from where it was
    assert reset < 0.2 * learned                         # one step of the P-ODE from P0


# --- InvertedPendulum-v5 (MuJoCo) ---------------------------------------------------------------------
def test_learn_balances_inverted_pendulum_in_its_first_episode(inverted):
    r = learn(inverted, episodes=1, seed=0, max_steps=300)
    rec = r.episodes[0]
    assert r.h == pytest.approx(0.04) and r.angles == []
    assert rec.steps == 300 and not rec.terminated and rec.truncated
    assert np.abs(rec.x[:, 1]).max() < 0.2                   # the pole never reached the env's limit
    assert np.all(np.abs(rec.u) <= 3.0 + 1e-6)
    assert not rec.success                                  # the default predicate wants the full 1000 steps
    assert r.controller.identifier.has_model
    s = r.settings                                          # the linear model class first, under either name
    assert s.identification.model_class == "linear"
    assert s.identification.min_samples == 10 and s.exploration.amplitude == pytest.approx(0.15)


def test_mujoco_state_is_qpos_then_qvel(inverted):
    seen = []

    def state(env):
        x = mujoco_state(env)
        d = env.unwrapped.data
        np.testing.assert_array_equal(x, np.r_[d.qpos, d.qvel])
        seen.append(x)
        return x

    r = learn(inverted, episodes=1, seed=1, max_steps=5, state=state)
    assert r.problem.n == 4
    np.testing.assert_array_equal(r.episodes[0].x, np.array(seen[-6:]))   # after the call that sizes n
    # a user's own state: the pole first; the record follows it
    r2 = learn(inverted, episodes=1, seed=1, max_steps=5,
               state=lambda env: mujoco_state(env)[[1, 3, 0, 2]])
    np.testing.assert_array_equal(r2.episodes[0].x[0], r.episodes[0].x[0][[1, 3, 0, 2]])


def test_termination_is_reported_apart_from_truncation(inverted):
    def falling(env, rng):                   # the pole at 0.19 rad falling at 3 rad/s: over 0.2 within a step
        env.unwrapped.set_state(np.array([0.0, 0.19]), np.array([0.0, 3.0]))

    r = learn(inverted, episodes=2, seed=0, reset_state=falling)
    for rec in r.episodes:
        assert rec.terminated and not rec.truncated and not rec.success
        assert rec.steps < 5 and rec["return"] == rec.steps - 1     # reward 1 per step until the fall
        assert rec.x[0, 1] == pytest.approx(0.19)                   # the hook set the initial state


def test_asymmetric_bounds_of_a_rescaled_inverted_pendulum(inverted):
    env = RescaleAction(inverted, min_action=np.float32(-1.0), max_action=np.float32(2.0))
    r = learn(env, episodes=1, seed=0, max_steps=200)
    rec = r.episodes[0]
    np.testing.assert_allclose(r.u_rest, [0.5])               # the env's zero force
    assert rec.steps == 200 and not rec.terminated
    assert rec.u.min() >= -1.0 - 1e-6 and rec.u.max() <= 2.0 + 1e-6


# --- an env with neither dt nor MuJoCo data ----------------------------------------------------------
def test_an_env_without_dt_uses_render_fps_and_its_observation_as_the_state():
    env = gym.make("MountainCarContinuous-v0")
    with pytest.warns(UserWarning, match="no dt"):
        r = learn(env, episodes=1, seed=0, max_steps=3)
    assert r.h == pytest.approx(1.0 / env.metadata["render_fps"])
    obs, _ = env.reset(seed=0)                    # the same first observation
    np.testing.assert_allclose(r.episodes[0].x[0], obs)
    assert r.angles == [] and r.problem.n == 2
    r2 = learn(env, episodes=1, seed=0, max_steps=3, h=0.1)
    assert r2.h == 0.1
    env.close()


# --- bad input ------------------------------------------------------------------------------------
def test_a_discrete_action_space_is_refused_naming_it():
    env = gym.make("CartPole-v1")
    with pytest.raises(ArgumentError, match="env.action_space") as e:
        learn(env)
    assert isinstance(e.value, TypeError)
    env.close()


def test_bad_options_name_the_argument(pendulum):
    with pytest.raises(ParameterError, match="episodes"):
        learn(pendulum, episodes=0)
    with pytest.raises(ParameterError, match="settings.h"):
        learn(pendulum, settings=solcasadi.SOLSettings(h=0.01))
    with pytest.raises(ParameterError, match="settings"):
        learn(pendulum, settings={"no_such_field": 1})
    with pytest.raises(DimensionError, match="angles"):
        learn(pendulum, angles=[5], max_steps=1)
    with pytest.raises(ArgumentError, match="state"):
        learn(pendulum, state="theta")
    with pytest.raises(ParameterError, match="u_rest"):
        learn(pendulum, u_rest=9.0)
    with pytest.raises(ParameterError, match="h"):
        learn(pendulum, h=0.0)


