"""SOL learns to hold gymnasium's Pendulum-v1 upright, from near upright, within its torque limit.

    PYTHONPATH=. python examples/gym_pendulum.py --seeds 10

Everything comes from the env: the state [θ, θ̇] (``env.unwrapped.state``, θ
wrapped to (−π, π]), the sample period dt = 0.05 s and the bounds |u| <= 2 of
the action space.  The reward is ignored.  Each seed runs up to ``--episodes``
episodes of 200 steps started at |θ|, |θ̇| <= ``--x-init``, ``--y-init``;
the model, database and P carry over between episodes.  An episode counts as
regulated when |θ| < 0.1 over its last second.
"""

import argparse

import gymnasium as gym
import numpy as np

import solcasadi


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--first-seed", type=int, default=0)
    ap.add_argument("--episodes", type=int, default=5)
    ap.add_argument("--x-init", type=float, default=0.3, help="reset |θ| bound (rad)")
    ap.add_argument("--y-init", type=float, default=0.3, help="reset |θ̇| bound (rad/s)")
    ap.add_argument("--all-episodes", action="store_true", help="run every episode, not only up to the first success")
    ap.add_argument("--evaluate", type=int, default=0,
                    help="then freeze the learned model and report the mean return of this many new episodes")
    a = ap.parse_args()
    reset = {"x_init": a.x_init, "y_init": a.y_init}
    env = gym.make("Pendulum-v1")
    ok, to_success, ratios, evals = 0, [], [], []
    for seed in range(a.first_seed, a.first_seed + a.seeds):
        r = solcasadi.gym.learn(env, episodes=a.episodes, seed=seed, stop_on_success=not a.all_episodes,
                                reset_options=reset)
        ok += r.success
        if r.success:
            to_success.append(r.steps_to_success)
        med, worst = r.step_time_ratio()
        ratios.append((med, worst))
        print(f"seed {seed}: {'regulated' if r.success else 'NOT regulated'} in episode "
              f"{'-' if r.first_success is None else r.first_success + 1} "
              f"({r.steps_to_success} env steps); returns {[round(e['return'], 1) for e in r.episodes]}; "
              f"peak |u| {max(np.abs(e.u).max() for e in r.episodes):.2f}; step/dt {med:.3f} median, {worst:.2f} worst")
        if a.evaluate:
            r.controller.learning = False            # the model is frozen; P still follows it
            ev = solcasadi.gym.learn(env, episodes=a.evaluate, seed=10_000 + seed, reset_options=reset,
                                     controller=r.controller)
            evals.append(np.mean([e["return"] for e in ev.episodes]))
            print(f"  frozen: returns {[round(e['return'], 1) for e in ev.episodes]}, "
                  f"regulated {sum(e.success for e in ev.episodes)}/{a.evaluate}")
    print(f"{ok}/{a.seeds} seeds regulated (|θ| < 0.1 over the last second) within {a.episodes} episodes; "
          f"median env steps to the first regulated episode {np.median(to_success) if to_success else '-'}")
    if evals:
        print(f"frozen model, {a.evaluate} episodes per seed: mean return {np.mean(evals):.1f} "
              f"(per seed {np.round(evals, 1).tolist()})")
    rt = np.array(ratios)
    print(f"wall time per step / dt: median {np.median(rt[:, 0]):.3f}, worst {rt[:, 1].max():.2f}")
    print("identified (last seed):", *r.controller.equations(), sep="\n  ")
    env.close()


if __name__ == "__main__":
    main()
