"""The Van der Pol oscillator with a force input, regulated to its unstable origin.

ẋ₁ = x₂,  ẋ₂ = μ (1 − x₁²) x₂ − x₁ + u, μ = 1 (Khalil, *Nonlinear Systems*,
§1.2.4).  Open loop every trajectory but the origin goes to the limit cycle of
amplitude 2.  Bases {1, x, x₁³, x₂³}: μx₁²x₂ is not among them, so no model in
their span is exact (the learned law is the best this class holds).
Runs of 20 s (about three periods 2π/ω): with Q = I, R = 1 even the LQR needs
4.3 s to bring |x₀| = 1.4 inside the tolerance (closed-loop decay 0.77/s).

    solcasadi sweep examples/systems/van_der_pol.py:system --seeds 20
"""

import casadi as ca
import numpy as np

from solcasadi import bases as B
from solcasadi.systems import System

MU = 1.0
PARAMETERS = {"mu": MU}     # what a wrong prior scales


def dynamics(x, u, params=PARAMETERS):
    return ca.vertcat(x[1], params["mu"] * (1 - x[0] ** 2) * x[1] - x[0] + u[0])


def make_bases():
    return B.constant(2) + B.linear(2) + B.monomials(2, [3])


system = System(
    name="van_der_pol", n=2, m=1, dynamics=dynamics, make_bases=make_bases,
    Q=np.diag([1.0, 1.0]), R=np.array([1.0]), gamma=0.1, x_ref=np.zeros(2),
    initial_low=np.array([-1.5, -1.5]), initial_high=np.array([1.5, 1.5]),
    domain_low=np.array([-5.0, -10.0]), domain_high=np.array([5.0, 10.0]),
    tolerance=0.05, duration=20.0, parameters=PARAMETERS,
)
