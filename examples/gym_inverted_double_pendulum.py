"""SOL learns to balance gymnasium's InvertedDoublePendulum-v5 (MuJoCo) online, from the env's steps alone.

    PYTHONPATH=. python examples/gym_inverted_double_pendulum.py --seeds 10

Install the environment with ``pip install solcasadi[gym]`` (gymnasium with MuJoCo).

The state is the simulator's ``concatenate(qpos, qvel)`` = [cart, hinge 1,
hinge 2, their rates] (n = 6), the sample period the env's dt = 0.05 s, the
bounds |u| <= 1 its action space's; the reward is ignored.  An episode ends
(terminated) when the tip falls below y = 1, or is truncated at 1000 steps; a
seed succeeds with its first 1000-step episode.  The pole falls in about nine
steps without control, so the first episodes only gather data.

No settings are passed: these are ``solcasadi.gym.learn``'s defaults for a
MuJoCo env.  Two of them were added for this env (chosen on its seeds 0–4,
checked on InvertedPendulum-v5 too; docs/notes/2026-12-16-sampled-data.md):

* ``law='sampled'``: at 50 ms the law must be designed for the hold
  (:mod:`solcasadi.sampled`); the continuous law held over 50 ms is unstable
  on this plant even with its exact linearisation as the model;
* ``weight_sigma=0.5``: the falls reach 1.3 rad and 6 rad/s before the episode
  ends, where a linear model fitted to all samples alike is far from the
  plant's linearisation; the row weight exp(−x̃ᵀQx̃/0.25) fits the samples near
  upright.
"""

import argparse

import gymnasium as gym
import numpy as np

import solcasadi


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--first-seed", type=int, default=0)
    ap.add_argument("--episodes", type=int, default=10)
    a = ap.parse_args()
    env = gym.make("InvertedDoublePendulum-v5")
    ok, to_success, ratios = 0, [], []
    for seed in range(a.first_seed, a.first_seed + a.seeds):
        r = solcasadi.gym.learn(env, episodes=a.episodes, seed=seed, stop_on_success=True)
        ok += r.success
        if r.success:
            to_success.append(r.steps_to_success)
        med, worst = r.step_time_ratio()
        cpu_med, cpu_worst = r.step_time_ratio("cpu")
        ratios.append((med, worst, cpu_med, cpu_worst))
        print(f"seed {seed}: episode lengths {[e.steps for e in r.episodes]}; "
              f"{'1000 steps' if r.success else 'never 1000 steps'} (episode {r.first_success}); "
              f"env steps to it {r.steps_to_success}; P resets {sum(e.p_resets for e in r.episodes)}; "
              f"step/dt {med:.3f} median, {worst:.2f} worst (CPU {cpu_med:.3f}, {cpu_worst:.2f})", flush=True)
    print(f"{ok}/{a.seeds} seeds reached 1000 steps within {a.episodes} episodes; "
          f"median env steps to the first 1000-step episode {np.median(to_success) if to_success else '-'}")
    rt = np.array(ratios)
    print(f"time per step / dt: wall median {np.median(rt[:, 0]):.3f}, wall worst {rt[:, 1].max():.2f}, "
          f"CPU median {np.median(rt[:, 2]):.3f}, CPU worst {rt[:, 3].max():.2f}")
    env.close()


if __name__ == "__main__":
    main()
