"""The dynamics of gymnasium's Pendulum-v1, with its torque bound ±2, balanced near upright.

θ̈ = 3g/(2l) sin θ + 3/(m l²) u with g = 10, m = l = 1 and |u| ≤ 2, θ = 0
upright (gymnasium/envs/classic_control/pendulum.py), sampled at the env's
dt = 0.05 s.  Q and R are the env's reward, θ² + 0.1 θ̇² + 0.001 u².  The bound
can hold the pole only for |θ| < asin(0.4) = 0.41 rad; x₀ has |θ| ≤ 0.3, at
rest.  Bases {1, x, sin x}; up to 3 episodes (the database carries over).

    solcasadi sweep examples/systems/gym_pendulum.py:system --seeds 20
"""

import casadi as ca
import numpy as np

from solcasadi import bases as B
from solcasadi.systems import System

G, M, L = 10.0, 1.0, 1.0
PARAMETERS = {"g": G, "m": M, "l": L}     # what a wrong prior scales


def dynamics(x, u, params=PARAMETERS):
    g, m, l = params["g"], params["m"], params["l"]
    return ca.vertcat(x[1], 3 * g / (2 * l) * ca.sin(x[0]) + 3.0 / (m * l ** 2) * u[0])


def make_bases():
    return B.constant(2) + B.linear(2) + B.sin(2)


system = System(
    name="gym_pendulum", n=2, m=1, dynamics=dynamics, make_bases=make_bases,
    Q=np.diag([1.0, 0.1]), R=np.array([0.001]), gamma=0.1, x_ref=np.zeros(2),
    initial_low=np.array([-0.3, 0.0]), initial_high=np.array([0.3, 0.0]),
    domain_low=np.array([-np.pi, -8.0]), domain_high=np.array([np.pi, 8.0]),
    tolerance=0.05, duration=10.0, episodes=3, h=0.05,
    u_min=np.array([-2.0]), u_max=np.array([2.0]), parameters=PARAMETERS,
)
