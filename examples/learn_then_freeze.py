"""Learn on a system, freeze the learned controller, run it again from other starts, save it.

Run:  python examples/learn_then_freeze.py

The same steps work for any :class:`solcasadi.System`, a benchmark name or a
user's file (``run_learning("my_plant.py:plant")``).
"""

import numpy as np

import solcasadi as sc
from solcasadi import io
from solcasadi.runs import run_closed_loop, run_learning

system = sc.get_system("pendulum")
result, ctrl, trajectory = run_learning(system, seed=0)        # learning from P0 = 0 and W = 0
print(f"learning run: regulated {result['regulated']}, J = {result['cost']:.3f}")

policy = ctrl.freeze()               # model and P fixed, no exploration; ctrl could go on learning
for x0 in ([1.0, 0.5], [-2.5, 1.0], [3.0, -2.0]):
    policy.reset_episode()
    tr = run_closed_loop(system, policy, x0)
    ok, t_reg = sc.regulation(tr, system.x_ref, system.tolerance)
    print(f"frozen from {x0}: regulated {ok}" + (f" at t = {t_reg:.2f} s" if ok else "") + f", J = {tr.cost:.3f}")

path = io.save(policy, "pendulum_policy.npz")        # reload with io.load(path, frozen=True)
print("saved", path)
print(np.round(policy.P, 3))
