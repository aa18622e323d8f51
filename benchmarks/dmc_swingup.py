"""dm_control cartpole swing-up: SOL against stable-baselines3 SAC and PPO.

The task is dm_control's ``cartpole`` ``swingup`` (through Farama's shimmy,
``dm_control/cartpole-swingup-v0``): 1000 steps of 0.01 s per episode, one
action in [−1, 1] (a motor of gear 10 on the cart: at most 10 N), the pole
starting near hanging, a reward in [0, 1] per step (upright × centred × small
control × small angular velocity), so a return of at most 1000.

SOL runs through :func:`solcasadi.gym.learn` on the state read from the
physics, x = [θ, θ̇, x_c, ẋ_c]: θ is ``qpos['hinge_1']`` (0 upright, π hanging,
not wrapped, positive tipping the pole toward +x), x_c is ``qpos['slider']``,
their rates from ``qvel``.  The problem is that of
:mod:`solcasadi.systems.cartpole` (Φ = {1, x, x², x³, sin x, cos x}, Q =
diag(60, 1.5, 180, 45), γ = 0.1, P reset to 0 at every episode) with the input
being the action itself (R = 1 on the action), the cart's two weights in Q
divided by 10 (``SOL_Q``: the swing must use the 10 N motor and the ±1.8 m rail
together; on tuning seeds 100–102 this doubled the mean return), the cart
position declared invariant, and that system's settings at the env's sample
period (:func:`sol_settings`).  SOL ignores the reward; its return is the
env's.

SAC and PPO see dm_control's observation flattened (cart position, cos θ,
sin θ, ẋ_c, θ̇) and run with stable-baselines3's default hyperparameters;
each is evaluated with its deterministic policy over 5 episodes of a separate
env at the given numbers of training steps.

Usage::

    python benchmarks/dmc_swingup.py --seeds 0 1 2 3 4              # SOL only
    python benchmarks/dmc_swingup.py --seeds 0 1 2 --rl --json out.json   # and SAC, PPO
    python benchmarks/dmc_swingup.py --from-json out.json                 # the table again
"""

from __future__ import annotations

import argparse
import json
import time
import warnings

import numpy as np

ENV_ID = "dm_control/cartpole-swingup-v0"
SOL_Q = (60.0, 1.5, 18.0, 4.5)
"""Q on [θ, θ̇, x_c, ẋ_c]: the cartpole system's, with the cart's two weights divided by 10."""
SOL_R = 1.0
"""R on the action a ∈ [−1, 1]; the force is 10 a newtons."""
RL_STEPS = (10_000, 100_000)
EVAL_EPISODES = 5


def make_env():
    """The swing-up as a gymnasium env with dm_control's observation flattened to 5 numbers."""
    import gymnasium as gym
    import shimmy  # noqa: F401  (registers the dm_control/* ids)

    return gym.wrappers.FlattenObservation(gym.make(ENV_ID))


def physics_state(env) -> np.ndarray:
    """[θ, θ̇, x_c, ẋ_c] from the MuJoCo physics: θ from upright, not wrapped."""
    d = env.unwrapped.physics.named.data
    return np.array([d.qpos["hinge_1"][0], d.qvel["hinge_1"][0], d.qpos["slider"][0], d.qvel["slider"][0]])


def sol_settings(seed: int, **changes):
    """The cartpole system's settings at h = 0.01 s, one law update per env step.

    The cartpole benchmark samples at 5 ms and updates the law every second sample
    (100 Hz); here the env steps at 100 Hz, so ``control_every=1``.  Its exploration
    peak of 10 N is a third of its 30 N bound; here that is ``explore_amplitude``
    in action units (default 1/3 of the half-range, as there).
    """
    from solcasadi.systems.cartpole import SETTINGS

    base = SETTINGS.with_(h=0.01, control_every=1, explore_amplitude=1.0 / 3.0, seed=seed)
    return base.with_(**changes) if changes else base


def run_sol(seed: int, episodes: int = 10, R: float = SOL_R, invariant: bool = True, Q=SOL_Q,
            **changes) -> dict:
    """SOL's episodes from a fresh controller: the env return, steps and times of each."""
    import solcasadi
    from solcasadi import SOLController
    from solcasadi.problem import SOLProblem
    from solcasadi.systems.cartpole import make_bases

    env = make_env()
    problem = SOLProblem(make_bases(), 1, Q=np.diag(Q), R=np.array([R]), gamma=0.1,
                         u_min=np.array([-1.0]), u_max=np.array([1.0]),
                         invariant_states=(2,) if invariant else ())
    ctrl = SOLController(problem, sol_settings(seed, **changes))
    w0, c0 = time.perf_counter(), time.process_time()
    res = solcasadi.gym.learn(env, episodes=episodes, seed=seed, state=physics_state, controller=ctrl,
                              reset_P=True)
    wall, cpu = time.perf_counter() - w0, time.process_time() - c0
    eps = [dict(episode=r.episode + 1, steps=int(r.steps), ret=float(r["return"]),
                max_abs_theta=float(np.max(np.abs(r.x[:, 0]))),
                final_theta=float(r.x[-1, 0]), max_abs_cart=float(np.max(np.abs(r.x[:, 2]))),
                upright_last_s=bool(np.all(np.cos(r.x[-100:, 0]) > np.cos(0.2))))
           for r in res.episodes]
    env.close()
    return dict(method="SOL", seed=seed, episodes=eps, env_steps=int(sum(e["steps"] for e in eps)),
                wall_s=wall, cpu_s=cpu, settings=ctrl.settings.as_dict(), Q=list(Q), R=R, invariant=invariant)


def _evaluate(model, seed: int) -> list[float]:
    """Returns of the deterministic policy over EVAL_EPISODES episodes of a separate env."""
    env = make_env()
    out = []
    obs, _ = env.reset(seed=10_000 + seed)
    for _ in range(EVAL_EPISODES):
        ret, done = 0.0, False
        while not done:
            a, _ = model.predict(obs, deterministic=True)
            obs, r, term, trunc, _ = env.step(a)
            ret += float(r)
            done = term or trunc
        out.append(ret)
        obs, _ = env.reset()
    env.close()
    return out


def run_rl(algo: str, seed: int, steps=RL_STEPS) -> dict:
    """Train SAC or PPO (stable-baselines3 defaults) and evaluate it at each of ``steps``."""
    import torch
    from stable_baselines3 import PPO, SAC
    from stable_baselines3.common.monitor import Monitor

    torch.set_num_threads(1)
    env = Monitor(make_env())
    env.reset(seed=seed)
    model = {"SAC": SAC, "PPO": PPO}[algo]("MlpPolicy", env, seed=seed, verbose=0, device="cpu")
    points, done = [], 0
    w0, c0 = time.perf_counter(), time.process_time()
    for target in sorted(steps):
        model.learn(total_timesteps=target - done, reset_num_timesteps=done == 0)
        done = target
        train_wall, train_cpu = time.perf_counter() - w0, time.process_time() - c0
        rets = _evaluate(model, seed)
        points.append(dict(steps=target, trained_steps=int(model.num_timesteps), eval_mean=float(np.mean(rets)), eval_returns=rets,
                           train_wall_s=train_wall, train_cpu_s=train_cpu,
                           train_episode_returns=[float(x) for x in env.get_episode_rewards()]))
    env.close()
    return dict(method=algo, seed=seed, points=points, wall_s=time.perf_counter() - w0,
                cpu_s=time.process_time() - c0)


def table(runs: list[dict]) -> str:
    """Markdown table: SOL per episode (env steps so far), SAC/PPO per evaluation point."""
    lines = ["| method | env steps | " + " | ".join(f"seed {s}" for s in sorted({r['seed'] for r in runs}))
             + " | mean |", "|---|---|" + "---|" * (len({r['seed'] for r in runs}) + 1)]
    seeds = sorted({r["seed"] for r in runs})
    for method in ("SOL", "SAC", "PPO"):
        rs = {r["seed"]: r for r in runs if r["method"] == method}
        if not rs:
            continue
        if method == "SOL":
            n = max(len(r["episodes"]) for r in rs.values())
            rows = [(f"SOL episode {k + 1}", (k + 1) * 1000,
                     [rs[s]["episodes"][k]["ret"] if s in rs and k < len(rs[s]["episodes"]) else None
                      for s in seeds]) for k in range(n)]
        else:
            pts = sorted({p["steps"] for r in rs.values() for p in r["points"]})
            rows = [(f"{method} (eval)", p, [next((q["eval_mean"] for q in rs[s]["points"] if q["steps"] == p), None)
                                             if s in rs else None for s in seeds]) for p in pts]
        for name, steps, vals in rows:
            got = [v for v in vals if v is not None]
            cells = ["" if v is None else f"{v:.0f}" for v in vals]
            lines.append(f"| {name} | {steps} | " + " | ".join(cells) + f" | {np.mean(got):.0f} |")
    return "\n".join(lines)


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2, 3, 4])
    ap.add_argument("--episodes", type=int, default=10, help="SOL episodes per seed")
    ap.add_argument("--rl", action="store_true", help="also train SAC and PPO on the same seeds")
    ap.add_argument("--rl-only", action="store_true", help="SAC and PPO, not SOL")
    ap.add_argument("--algos", nargs="+", default=["SAC", "PPO"])
    ap.add_argument("--rl-steps", type=int, nargs="+", default=list(RL_STEPS))
    ap.add_argument("--Q", type=float, nargs=4, default=list(SOL_Q), help="SOL's Q on [θ, θ̇, x_c, ẋ_c]")
    ap.add_argument("--from-json", nargs="+", metavar="FILE", help="print the table of saved results and stop")
    ap.add_argument("--R", type=float, default=SOL_R, help="SOL's input weight on the action")
    ap.add_argument("--no-invariant", action="store_true", help="do not declare the cart position invariant")
    ap.add_argument("--set", action="append", default=[], metavar="FIELD=VALUE",
                    help="change one SOL setting (a number, true or false, or a word)")
    ap.add_argument("--json", help="write the raw results here")
    a = ap.parse_args(argv)
    warnings.filterwarnings("ignore")
    changes = {}
    for kv in a.set:
        k, v = kv.split("=", 1)
        if v.lower() in ("true", "false"):
            changes[k] = v.lower() == "true"
            continue
        try:
            changes[k] = int(v) if v.lstrip("-").isdigit() else float(v)
        except ValueError:
            changes[k] = v
    if a.from_json:
        print(table([r for f in a.from_json for r in json.load(open(f))["runs"]]))
        return
    runs = []
    if not a.rl_only:
        for s in a.seeds:
            r = run_sol(s, a.episodes, R=a.R, invariant=not a.no_invariant, Q=tuple(a.Q), **changes)
            runs.append(r)
            if a.json:
                _dump(a.json, runs)
            print(f"SOL seed {s}: " + " ".join(f"{e['ret']:.0f}" for e in r["episodes"])
                  + f"  ({r['env_steps']} steps, wall {r['wall_s']:.0f} s, cpu {r['cpu_s']:.0f} s)", flush=True)
    if a.rl or a.rl_only:
        for algo in a.algos:
            for s in a.seeds:
                r = run_rl(algo, s, a.rl_steps)
                runs.append(r)
                print(f"{algo} seed {s}: " + " ".join(f"{p['steps']}: {p['eval_mean']:.0f}" for p in r["points"])
                      + f"  (wall {r['wall_s']:.0f} s, cpu {r['cpu_s']:.0f} s)", flush=True)
                if a.json:
                    _dump(a.json, runs)
    if a.json:
        _dump(a.json, runs)
    print(table(runs))


def _dump(path, runs):
    import platform

    import solcasadi
    with open(path, "w") as f:
        json.dump(dict(env=ENV_ID, solcasadi=solcasadi.__version__, python=platform.python_version(),
                       runs=runs), f, indent=1)


if __name__ == "__main__":
    main()
