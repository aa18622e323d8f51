"""A steel ball held under an electromagnet (magnetic levitation), open-loop unstable.

State [z, ż] (the ball's displacement from the 10 mm gap, positive away from the
magnet, and its rate), input the coil current's deviation u from its equilibrium
i₀ = 1 A, |u| ≤ 1 A.  The magnet pulls with k i²/(z₀ + z)², here with i² taken
to first order in u (the magnetic suspension of Khalil, *Nonlinear Systems*,
3rd ed., Exercise 1.18, without friction), m = 50 g, z₀ = 10 mm:

    m z̈ = m g − k (i₀² + 2 i₀ u)/(z₀ + z)²,  k = m g z₀²/i₀²

Open loop the ball leaves the gap with the time constant √(z₀/(2g)) = 23 ms.
Bases {1, x, (z₀/(z₀ + z))²}: the force law's shape is in them.  x₀ within 2 mm,
at rest; Q weighs 1 mm and 0.1 m/s like 1 A (Bryson's rule).

    solcasadi sweep examples/systems/magnetic_levitation.py:system --seeds 20
"""

import casadi as ca
import numpy as np

from solcasadi import bases as B
from solcasadi.systems import System

M, Z0, I0, G = 0.05, 0.01, 1.0, 9.81
K = M * G * Z0 ** 2 / I0 ** 2
#: What a wrong prior scales; the operating point (z₀, i₀) is measured, so it stays.
PARAMETERS = {"m": M, "k": K, "g": G}


def dynamics(x, u, params=PARAMETERS):
    m, k, g = params["m"], params["k"], params["g"]
    return ca.vertcat(x[1], g - k * (I0 ** 2 + 2 * I0 * u[0]) / (m * (Z0 + x[0]) ** 2))


def make_bases():
    x = B.state(2)
    return B.constant(2) + B.linear(2) + B.custom([(Z0 / (Z0 + x[0])) ** 2], ["(z0/(z0+x1))^2"])


system = System(
    name="magnetic_levitation", n=2, m=1, dynamics=dynamics, make_bases=make_bases,
    Q=np.diag([1e6, 100.0]), R=np.array([1.0]), gamma=0.1, x_ref=np.zeros(2),
    initial_low=np.array([-0.002, 0.0]), initial_high=np.array([0.002, 0.0]),
    domain_low=np.array([-0.008, -1.0]), domain_high=np.array([0.008, 1.0]),
    tolerance=2e-4, duration=1.5, u_min=np.array([-1.0]), u_max=np.array([1.0]),
    parameters=PARAMETERS,
)
