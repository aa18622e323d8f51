"""The paper's pendulum with solcasadi, written out: bases, problem, controller, loop.

Run:  python examples/pendulum.py
"""

import numpy as np

import solcasadi as sc
from solcasadi import bases as B
from solcasadi import settings as S

# The plant is only used to move the state; the controller never sees it.
system = sc.get_system("pendulum")
plant = system.plant()

# Φ = {1, x, sin x}; Q = I, R = 2 (the paper's Example 1), discount γ = 0.1.
phi = B.constant(2) + B.linear(2) + B.sin(2)
problem = sc.SOLProblem(phi, m=1, Q=np.eye(2), R=2.0, gamma=0.1)
settings = S.SOLSettings(h=0.005, control_every=2, seed=0,
                         identification=S.Identification(threshold=0.05, min_samples=20),
                         database=S.FifoDatabase(capacity=200),
                         exploration=S.Exploration(amplitude=0.5, time=1.0))
ctrl = sc.SOLController(problem, settings)

x = np.array([3.27, 1.92])
for k in range(2000):                      # 10 s at 200 Hz
    u = ctrl.step(x)                       # measure → learn → act
    x = plant.step(x, u, k * settings.h, settings.h)[0].full().ravel()

print("final state:", x)
print("identified model:")
for eq in ctrl.equations():
    print("  ", eq)
print(ctrl.value_function())
print(ctrl.summary())
