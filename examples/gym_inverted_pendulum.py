"""SOL learns to balance gymnasium's InvertedPendulum-v5 (MuJoCo) online, from the env's steps alone.

    PYTHONPATH=. python examples/gym_inverted_pendulum.py --seeds 10

Install the environment with ``pip install solcasadi[gym]`` (gymnasium with MuJoCo).

The state is the simulator's ``concatenate(qpos, qvel)`` = [cart, pole angle,
cart velocity, pole rate], the sample period is the env's dt = 0.04 s and
the bounds |u| <= 3 come from its action space; the reward is ignored.  An
episode ends (terminated) when |pole angle| > 0.2 rad, or is truncated at
1000 steps; a seed succeeds with its first 1000-step episode.  Nothing is
tuned for this env: these are ``solcasadi.gym.learn``'s defaults.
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
    a = ap.parse_args()
    env = gym.make("InvertedPendulum-v5")
    ok, to_success, ratios = 0, [], []
    for seed in range(a.first_seed, a.first_seed + a.seeds):
        r = solcasadi.gym.learn(env, episodes=a.episodes, seed=seed, stop_on_success=True)
        ok += r.success
        if r.success:
            to_success.append(r.steps_to_success)
        med, worst = r.step_time_ratio()
        cpu_med, cpu_worst = r.step_time_ratio("cpu")
        ratios.append((med, worst, cpu_worst))
        print(f"seed {seed}: episode lengths {[e.steps for e in r.episodes]} "
              f"(terminated {[e.terminated for e in r.episodes]}); "
              f"{'1000 steps' if r.success else 'never 1000 steps'}; env steps to it {r.steps_to_success}; "
              f"step/dt {med:.3f} median, {worst:.2f} worst (CPU {cpu_worst:.2f})")
    print(f"{ok}/{a.seeds} seeds reached 1000 steps within {a.episodes} episodes; "
          f"median env steps to the first 1000-step episode {np.median(to_success) if to_success else '-'}")
    rt = np.array(ratios)
    print(f"time per step / dt: wall median {np.median(rt[:, 0]):.3f}, wall worst {rt[:, 1].max():.2f}, "
          f"CPU worst {rt[:, 2].max():.2f}")
    print("identified (last seed):", *r.controller.equations(), sep="\n  ")
    env.close()


if __name__ == "__main__":
    main()
