"""An inverted pendulum on a cart, balanced near upright, with a force bound.

State [p, θ, ṗ, θ̇] (cart position, pole angle from upright, rates), input the
force on the cart, |u| ≤ 10 N.  Point mass m on a massless rod of length l on
a cart of mass M (Åström & Murray, *Feedback Systems*, §2.1 and Exercise 2.9,
without friction), M = 0.5 kg, m = 0.2 kg, l = 0.3 m:

    (M + m) p̈ + m l (θ̈ cos θ − θ̇² sin θ) = u
    l θ̈ + p̈ cos θ = g sin θ

Bases {1, x, sin θ, cos θ}; x₀ with |p| ≤ 0.2 m, |θ| ≤ 0.2 rad, at rest.

    solcasadi sweep examples/systems/cart_pendulum_balance.py:system --seeds 20
"""

import casadi as ca
import numpy as np

from solcasadi import bases as B
from solcasadi.systems import System

MC, MP, L, G = 0.5, 0.2, 0.3, 9.81
PARAMETERS = {"mc": MC, "mp": MP, "l": L, "g": G}     # what a wrong prior scales


def dynamics(x, u, params=PARAMETERS):
    mc, mp, l, g = params["mc"], params["mp"], params["l"], params["g"]
    s, c = ca.sin(x[1]), ca.cos(x[1])
    d = mc + mp * s ** 2
    pdd = (u[0] + mp * s * (l * x[3] ** 2 - g * c)) / d
    tdd = (g * s - pdd * c) / l
    return ca.vertcat(x[2], x[3], pdd, tdd)


def make_bases():
    return B.constant(4) + B.linear(4) + B.sin(4, [1]) + B.cos(4, [1])


system = System(
    name="cart_pendulum_balance", n=4, m=1, dynamics=dynamics, make_bases=make_bases,
    Q=np.diag([1.0, 10.0, 1.0, 1.0]), R=np.array([1.0]), gamma=0.1, x_ref=np.zeros(4),
    initial_low=np.array([-0.2, -0.2, 0.0, 0.0]), initial_high=np.array([0.2, 0.2, 0.0, 0.0]),
    domain_low=np.array([-3.0, -1.0, -10.0, -20.0]), domain_high=np.array([3.0, 1.0, 10.0, 20.0]),
    tolerance=0.05, duration=10.0, u_min=np.array([-10.0]), u_max=np.array([10.0]),
    parameters=PARAMETERS,
)
