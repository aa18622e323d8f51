"""SOLController drives gymnasium's Pendulum-v1 from near upright, within its torque limit.

    PYTHONPATH=. python examples/gym_pendulum.py --seeds 10

The controller only sees the observation [cos θ, sin θ, θ̇] (converted to
[θ, θ̇]) and the reward is ignored; it learns the model online at the env's
dt = 0.05 s, with |u| <= 2 (the env's action space).
"""

import argparse

import gymnasium as gym
import numpy as np

from solcasadi.gym_adapter import pendulum_v1_controller, pendulum_v1_state, run_episodes


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--x-init", type=float, default=0.1, help="reset |θ| bound (rad)")
    ap.add_argument("--y-init", type=float, default=0.1, help="reset |θ̇| bound (rad/s)")
    ap.add_argument("--episodes", type=int, default=3)
    a = ap.parse_args()
    env = gym.make("Pendulum-v1")
    ok = 0
    for seed in range(a.seeds):
        ctrl = pendulum_v1_controller(env, seed)
        r = run_episodes(env, ctrl, pendulum_v1_state, episodes=a.episodes, seed=seed,
                         options={"x_init": a.x_init, "y_init": a.y_init})
        ok += r["success"]
        print(f"seed {seed}: {'upright' if r['success'] else 'NOT upright'} after {r['episodes_used']} episode(s); "
              f"returns {np.round(r['returns'], 1).tolist()}; peak |u| {r['peak_abs_u']:.2f}")
    print(f"{ok}/{a.seeds} seeds held upright (‖x‖ < 0.05 over the last second of an episode)")
    print("identified (last seed):", *ctrl.equations(), sep="\n  ")
    env.close()


if __name__ == "__main__":
    main()
