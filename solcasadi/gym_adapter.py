"""Drive gymnasium's Pendulum-v1 with SOLController through its public ``reset``/``step`` API.

For any env with a Box action space, use :func:`solcasadi.gym.learn`; this
module stays for code written against it.

The controller sees only what the environment returns: an observation is
turned into a state by a user function (``obs_to_state``), the sample period
is the environment's ``dt``, and the input bounds are its action space.

Pendulum-v1 (:func:`pendulum_v1_controller`)
--------------------------------------------

Observation [cos θ, sin θ, θ̇] (θ = 0 upright) → state x = [θ, θ̇] with
θ = atan2(sin θ, cos θ) (:func:`pendulum_v1_state`).  The controller's problem:
Φ = {1, x, sin x} (the paper's pendulum bases), Q = diag(1, 0.1) and R = 0.01
(the proportions of the environment's reward θ² + 0.1θ̇² + 0.001u², with R
raised ×10 so the law stays inside the torque limit near upright), γ = 0.1,
|u| ≤ the env's max torque (2), h = env dt (0.05 s), control every sample.
Nothing of the env's equations is given to the controller.

Episodes (:func:`run_episodes`): each starts with ``env.reset(seed, options)``;
the controller keeps its model, database and P across them (the learning
carries over).  An episode succeeds when ‖x‖ < ``tol`` over its last second.
"""

from __future__ import annotations

import numpy as np

from . import bases as B
from .controller import SOLController, SOLSettings
from .exceptions import ParameterError
from .problem import SOLProblem

__all__ = ["pendulum_v1_state", "pendulum_v1_controller", "run_episode", "run_episodes"]


def pendulum_v1_state(obs) -> np.ndarray:
    """[cos θ, sin θ, θ̇] → [θ, θ̇], θ in (−π, π]."""
    obs = np.asarray(obs, dtype=float).reshape(-1)
    if obs.shape != (3,):
        raise ParameterError(f"a Pendulum-v1 observation has 3 entries [cos, sin, thetadot], got {obs.shape}")
    return np.array([np.arctan2(obs[1], obs[0]), obs[2]])


def pendulum_v1_controller(env, seed: int = 0, settings: SOLSettings | None = None) -> SOLController:
    """A fresh SOLController for Pendulum-v1 (problem and settings in the module docstring)."""
    u_max = float(np.asarray(env.action_space.high).reshape(-1)[0])
    dt = float(env.unwrapped.dt)
    problem = SOLProblem(B.constant(2) + B.linear(2) + B.sin(2), 1, Q=np.diag([1.0, 0.1]), R=0.01,
                         gamma=0.1, u_min=-u_max, u_max=u_max)
    s = settings or SOLSettings(h=dt, control_every=1, threshold=0.05, capacity=200, min_samples=20,
                                derivative="midpoint", explore_amplitude=0.5, explore_time=2.0,
                                p_substeps=4)
    return SOLController(problem, s.with_(seed=seed))


def run_episode(env, ctrl: SOLController, obs_to_state, steps: int, seed: int | None = None,
                options: dict | None = None, wrap=(0,)) -> dict:
    """One episode: reset the env, then ``steps`` times u = ctrl.step(x); env.step(u).

    ``wrap``: indices of angle states in (−π, π]; when one jumps by more than π
    between samples the controller is told not to difference across it
    (:meth:`SOLController.break_derivative`).  None: no angle states.

    Returns the states (steps+1 × n), inputs, rewards and whether the env ended it.
    """
    obs, _ = env.reset(seed=seed, options=options)
    ctrl.reset_episode()
    xs, us, rs = [obs_to_state(obs)], [], []
    ended = False
    for _ in range(steps):
        if len(xs) > 1 and wrap is not None and np.any(np.abs(xs[-1][wrap] - xs[-2][wrap]) > np.pi):
            ctrl.break_derivative()          # the angle wrapped at ±π: no difference across it
        u = ctrl.step(xs[-1])
        obs, r, term, trunc, _ = env.step(np.asarray(u, dtype=np.float32))
        xs.append(obs_to_state(obs))
        us.append(np.asarray(u, float))
        rs.append(float(r))
        if term or trunc:
            ended = True
            break
    return {"x": np.array(xs), "u": np.array(us), "reward": np.array(rs), "ended": ended}


def run_episodes(env, ctrl: SOLController, obs_to_state, episodes: int = 3, steps: int = 200,
                 seed: int = 0, options: dict | None = None, tol: float = 0.05) -> dict:
    """Up to ``episodes`` episodes (env seeds seed, seed+1, ...); stops at the first that ends within ``tol``.

    Returns a dict with ``success``, ``episodes_used``, per-episode ``returns``,
    ``final_state`` and ``peak_abs_u``, and the last episode under ``last``.
    """
    dt = ctrl.settings.h
    last_second = max(1, int(round(1.0 / dt)))
    returns, ok, ep = [], False, 0
    for ep in range(1, episodes + 1):
        out = run_episode(env, ctrl, obs_to_state, steps, seed=seed + ep - 1, options=options)
        returns.append(float(out["reward"].sum()))
        err = np.linalg.norm(out["x"][-last_second:], axis=1)
        ok = bool(len(out["x"]) > last_second and err.max() < tol)
        if ok:
            break
    return {"success": ok, "episodes_used": ep, "returns": returns, "final_state": out["x"][-1].tolist(),
            "peak_abs_u": float(np.abs(out["u"]).max(initial=0.0)), "last": out}
