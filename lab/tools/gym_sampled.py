"""The runs behind docs/notes/2026-12-16-sampled-data.md: gym.learn variants, the oracle laws, the offline fit.

    PYTHONPATH=. python tools/tuning/gym_sampled.py run InvertedDoublePendulum-v5 0-4 '{"law": "sampled"}'
    PYTHONPATH=. python tools/tuning/gym_sampled.py run Pendulum-v1 0-9 '{"law": "sampled"}' \
        --episodes 5 --reset '{"x_init": 0.3, "y_init": 0.3}'
    PYTHONPATH=. python tools/tuning/gym_sampled.py oracle
    PYTHONPATH=. python tools/tuning/gym_sampled.py offline

``run``: ``solcasadi.gym.learn(env, episodes, seed, settings=JSON, stop_on_success=True)``
per seed, one line each, and the total.  ``oracle``: InvertedDoublePendulum-v5
with the simulator's own linearisation (central differences of MuJoCo's step,
the matrix logarithm for the continuous model) as the frozen model, under the
continuous and the sampled law, P at its fixed point.  ``offline``: least
squares of the linear model class on fin-difference samples of falls under a
random input, unweighted and with the row weight exp(−‖x‖²/σ²), against that
linearisation.  They read the simulator directly: diagnostics, not examples.
"""

import argparse
import json
import time
import warnings

import gymnasium as gym
import numpy as np
import scipy.linalg as sla

import solcasadi as sc
from solcasadi.gym import default_problem, default_settings, learn, mujoco_state
from solcasadi.pupdate import PUpdate
from solcasadi.sampled import SampledUpdate, riccati_step


def _seeds(text):
    if "-" in text:
        a, b = text.split("-")
        return list(range(int(a), int(b) + 1))
    return [int(s) for s in text.split(",")]


def run(a):
    over = json.loads(a.settings)
    ok = 0
    seeds = _seeds(a.seeds)
    for s in seeds:
        env = gym.make(a.env)
        t0 = time.time()
        r = learn(env, episodes=a.episodes, seed=s, settings=dict(over), stop_on_success=True,
                  reset_options=json.loads(a.reset) if a.reset else None)
        ok += r.success
        med, worst = r.step_time_ratio("cpu")
        print(f"seed {s}: success={r.success} first={r.first_success} steps={[e['steps'] for e in r.episodes]} "
              f"resets={sum(e['p_resets'] for e in r.episodes)} cpu_med={med:.3f} cpu_worst={worst:.2f} "
              f"wall={time.time() - t0:.1f}s", flush=True)
        env.close()
    print(f"TOTAL {ok}/{len(seeds)} {over}", flush=True)


def linearisation(env):
    """(A, B) of the continuous model whose ZOH over env dt is MuJoCo's step linearised at rest."""
    u_ = env.unwrapped
    nq = u_.data.qpos.size

    def f(x, a):
        u_.set_state(x[:nq].copy(), x[nq:].copy())
        u_.do_simulation(np.array([a]), u_.frame_skip)
        return np.concatenate([u_.data.qpos, u_.data.qvel]).copy()
    n, eps = 2 * nq, 1e-5
    x0 = np.zeros(n)
    Ad = np.column_stack([(f(x0 + eps * e, 0) - f(x0 - eps * e, 0)) / (2 * eps) for e in np.eye(n)])
    Bd = ((f(x0, eps) - f(x0, -eps)) / (2 * eps)).reshape(n, 1)
    M = sla.logm(np.block([[Ad, Bd], [np.zeros((1, n)), np.eye(1)]])).real / u_.dt
    return M[:n, :n], M[:n, n:]


def oracle(a):
    env = gym.make("InvertedDoublePendulum-v5")
    env.reset(seed=0)
    A, B = linearisation(env)
    print("continuous poles", np.round(np.linalg.eigvals(A), 2), "B", np.round(B.ravel(), 1))
    pr = default_problem(env, 6)
    names = pr.bases.names
    Xi = np.zeros((6, pr.K))
    Xi[:, [names.index(f"x{i + 1}") for i in range(6)]] = A
    Xi[:, pr.p + names.index("1")] = B.ravel()
    x0 = np.zeros(6)
    for law in ("continuous", "sampled"):
        s = default_settings(env, pr, 0.05, 0, 10).with_(law=law, explore_amplitude=0.01, explore_time=0.0,
                                                         p_warm_time=0.0)
        if law == "sampled":
            Ad, Bd, Qd, Rd, Md, _ = SampledUpdate(pr, 0.05).matrices(x0, Xi)
            P = np.zeros((pr.p, pr.p))
            for _ in range(5000):
                P = riccati_step(P, Ad, Bd, Qd, Rd, Md)
        else:
            P = PUpdate(pr, "exact").advance(x0, np.zeros((pr.p, pr.p)), Xi, 100.0)[0]
        ok, lens = 0, []
        for seed in range(10):
            ctrl = sc.SOLController(pr, s, P0=P)
            ctrl.identifier.Xi = Xi.copy()
            ctrl.learning = False
            env.reset(seed=seed)
            for k in range(1000):
                u = ctrl.step(mujoco_state(env))
                _, _, term, _, _ = env.step(u.astype(np.float32))
                if term:
                    break
            lens.append(k + 1)
            ok += (k == 999 and not term)
        print(law, f"{ok}/10 reach 1000 steps; episode lengths {lens}", flush=True)


def offline(a):
    env = gym.make("InvertedDoublePendulum-v5")
    env.reset(seed=0)
    A, B = linearisation(env)
    rng = np.random.default_rng(0)
    X, U, Y = [], [], []
    h = env.unwrapped.dt
    env.reset(seed=0)
    for ep in range(12):
        if ep:
            env.reset()
        x = mujoco_state(env)
        for _ in range(50):
            u = rng.uniform(-0.3, 0.3, 1)
            _, _, term, _, _ = env.step(u.astype(np.float32))
            xn = mujoco_state(env)
            X.append((x + xn) / 2)
            U.append(u)
            Y.append((xn - x) / h)
            x = xn
            if term:
                break
    X, Th, Y = np.array(X), np.hstack([np.array(X), np.array(U)]), np.array(Y)
    print(f"{len(X)} samples from 12 falls; max |x| per state {np.round(np.abs(X).max(0), 2)}")
    for sig in (None, 0.3, 0.5, 1.0):
        w = np.ones(len(X)) if sig is None else np.exp(-np.sum(X ** 2, 1) / sig ** 2)
        sw = np.sqrt(w)[:, None]
        C = np.linalg.lstsq(Th * sw, Y * sw, rcond=None)[0].T
        print(f"sigma {sig}: sum of weights {w.sum():.1f}, max error of the A rows 4-6 "
              f"{np.abs(C[3:, :6] - A[3:]).max():.1f} (max |A| {np.abs(A[3:]).max():.0f}), of B "
              f"{np.abs(C[3:, 6] - B[3:, 0]).max():.1f} (max |B| {np.abs(B).max():.0f})")


def main():
    warnings.filterwarnings("ignore")
    ap = argparse.ArgumentParser()
    sub = ap.add_subparsers(dest="cmd", required=True)
    r = sub.add_parser("run")
    r.add_argument("env")
    r.add_argument("seeds", help="a-b or a,b,c")
    r.add_argument("settings", nargs="?", default="{}")
    r.add_argument("--episodes", type=int, default=10)
    r.add_argument("--reset", default=None, help="reset_options as JSON")
    sub.add_parser("oracle")
    sub.add_parser("offline")
    a = ap.parse_args()
    {"run": run, "oracle": oracle, "offline": offline}[a.cmd](a)


if __name__ == "__main__":
    main()
