"""The ball and beam: a ball rolling on a beam whose angle the input accelerates.

State [r, ṙ, θ, θ̇] (ball position, its rate, beam angle, its rate), input the
beam's angular acceleration (Hauser, Sastry & Kokotović, IEEE TAC 37(3), 1992):

    r̈ = (5/7)(r θ̇² − g sin θ),  θ̈ = u

Bases {1, x, sin θ}; the centripetal r θ̇² is left out, as a user would near rest.

    solcasadi sweep examples/systems/ball_and_beam.py:system --seeds 20
"""

import casadi as ca
import numpy as np

from solcasadi import bases as B
from solcasadi.systems import System

G = 9.81
PARAMETERS = {"g": G}     # what a wrong prior scales (solcasadi.prior.scaled_prior)


def dynamics(x, u, params=PARAMETERS):
    return ca.vertcat(x[1], 5.0 / 7.0 * (x[0] * x[3] ** 2 - params["g"] * ca.sin(x[2])), x[3], u[0])


def make_bases():
    return B.constant(4) + B.linear(4) + B.sin(4, [2])


system = System(
    name="ball_and_beam", n=4, m=1, dynamics=dynamics, make_bases=make_bases,
    Q=np.diag([10.0, 1.0, 1.0, 1.0]), R=np.array([1.0]), gamma=0.1, x_ref=np.zeros(4),
    initial_low=np.array([-0.3, 0.0, 0.0, 0.0]), initial_high=np.array([0.3, 0.0, 0.0, 0.0]),
    domain_low=np.array([-2.0, -5.0, -1.0, -10.0]), domain_high=np.array([2.0, 5.0, 1.0, 10.0]),
    tolerance=0.05, duration=15.0, parameters=PARAMETERS,
)
