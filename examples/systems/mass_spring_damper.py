"""A cart on a lightly damped, hardening spring (a forced Duffing oscillator).

m ẍ = −k x − k₃ x³ − c ẋ + u with m = 1 kg, k = 2 N/m, k₃ = 1 N/m³, c = 0.1 N·s/m
(the hardening-spring oscillator of Khalil, *Nonlinear Systems*, §1.2.3).
Open loop the cart rings for a minute (decay rate c/2m = 0.05/s); the
controller has 10 s.  Bases {1, x, x³}: the spring's cubic term is in them.

    solcasadi sweep examples/systems/mass_spring_damper.py:system --seeds 20
"""

import casadi as ca
import numpy as np

from solcasadi import bases as B
from solcasadi.systems import System

M, K, K3, C = 1.0, 2.0, 1.0, 0.1
PARAMETERS = {"m": M, "k": K, "k3": K3, "c": C}     # what a wrong prior scales


def dynamics(x, u, params=PARAMETERS):
    p = params
    return ca.vertcat(x[1], (-p["k"] * x[0] - p["k3"] * x[0] ** 3 - p["c"] * x[1] + u[0]) / p["m"])


def make_bases():
    return B.constant(2) + B.linear(2) + B.power(2, 3)


system = System(
    name="mass_spring_damper", n=2, m=1, dynamics=dynamics, make_bases=make_bases,
    Q=np.diag([1.0, 1.0]), R=np.array([1.0]), gamma=0.1, x_ref=np.zeros(2),
    initial_low=np.array([-1.0, -1.0]), initial_high=np.array([1.0, 1.0]),
    domain_low=np.array([-5.0, -10.0]), domain_high=np.array([5.0, 10.0]),
    tolerance=0.05, duration=10.0, parameters=PARAMETERS,
)
