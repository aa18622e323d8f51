"""A planar quadrotor hovering: two thrusts, six states.

State [y, z, θ, ẏ, ż, θ̇], inputs the two rotor thrusts minus their hover value
m g/2 (Tedrake, *Underactuated Robotics*, ch. 3, "planar quadrotor", with its
m = 0.486 kg, arm r = 0.25 m, I = 0.00383 kg·m²):

    m ÿ = −(m g + u₁ + u₂) sin θ,  m z̈ = (m g + u₁ + u₂) cos θ − m g,  I θ̈ = r (u₂ − u₁)

Thrusts between 0 and twice the hover value: |u_j| ≤ m g/2.  Bases {1, x, sin θ, cos θ}.

    solcasadi sweep examples/systems/planar_quadrotor.py:system --seeds 20
"""

import casadi as ca
import numpy as np

from solcasadi import bases as B
from solcasadi.systems import System

M, R_ARM, I, G = 0.486, 0.25, 0.00383, 9.81
HOVER = M * G / 2
#: What a wrong prior scales; the hover thrust the rotors add to u is the plant's, so it stays.
PARAMETERS = {"m": M, "r": R_ARM, "I": I, "g": G}


def dynamics(x, u, params=PARAMETERS):
    m, r, inertia, g = params["m"], params["r"], params["I"], params["g"]
    thrust = 2 * HOVER + u[0] + u[1]
    return ca.vertcat(x[3], x[4], x[5],
                      -thrust * ca.sin(x[2]) / m,
                      thrust * ca.cos(x[2]) / m - g,
                      r * (u[1] - u[0]) / inertia)


def make_bases():
    return B.constant(6) + B.linear(6) + B.sin(6, [2]) + B.cos(6, [2])


system = System(
    name="planar_quadrotor", n=6, m=2, dynamics=dynamics, make_bases=make_bases,
    Q=np.diag([10.0, 10.0, 1.0, 1.0, 1.0, 1.0]), R=np.array([1.0, 1.0]), gamma=0.1, x_ref=np.zeros(6),
    initial_low=np.array([-0.5, -0.5, -0.2, 0.0, 0.0, 0.0]), initial_high=np.array([0.5, 0.5, 0.2, 0.0, 0.0, 0.0]),
    domain_low=np.array([-5.0, -5.0, -1.2, -10.0, -10.0, -30.0]),
    domain_high=np.array([5.0, 5.0, 1.2, 10.0, 10.0, 30.0]),
    tolerance=0.05, duration=10.0, u_min=np.array([-HOVER, -HOVER]), u_max=np.array([HOVER, HOVER]),
    parameters=PARAMETERS,
)
