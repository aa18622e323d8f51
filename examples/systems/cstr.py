"""An exothermic stirred-tank reactor held at its open-loop unstable steady state.

The dimensionless first-order, irreversible, exothermic CSTR of Uppal, Ray &
Poore (Chem. Eng. Sci. 29, 1974) with a cooling jacket, in time units of a
residence time θ = 60 s:

    θ ẋ₁ = −x₁ + Da (1 − x₁) e(x₂),  θ ẋ₂ = −x₂ + B Da (1 − x₁) e(x₂) − β (x₂ − u),
    e(x₂) = exp(x₂ / (1 + x₂/γ))

x₁ the conversion, x₂ the reactor temperature, u the coolant temperature (both
dimensionless), Da = 0.072, γ = 20, B = 8, β = 0.3.  At u = 0 it has three
steady states; the middle one, x = (0.447, 2.752), is a saddle (eigenvalues
+0.49/θ and −0.84/θ: the temperature runs away with the time constant 2 min).
State and bases in deviations from it; |u| ≤ 2.  Bases {1, x, (1 − x₁) e(x₂)}:
the reaction rate is in them.

    solcasadi sweep examples/systems/cstr.py:system --seeds 20
"""

import casadi as ca
import numpy as np

from solcasadi import bases as B
from solcasadi.systems import System

DA, GAMMA, BH, BETA, THETA = 0.072, 20.0, 8.0, 0.3, 60.0
X0 = np.array([0.44715890772611, 2.75174712446837])     # the middle steady state at u = 0
#: What a wrong prior scales; the operating point X0 is measured, so it stays.
PARAMETERS = {"Da": DA, "gamma": GAMMA, "B": BH, "beta": BETA, "theta": THETA}


def rate(c, T, gamma=GAMMA):
    return (1 - c) * ca.exp(T / (1 + T / gamma))


def dynamics(x, u, params=PARAMETERS):
    p = params
    c, T = X0[0] + x[0], X0[1] + x[1]
    r = p["Da"] * rate(c, T, p["gamma"])
    return ca.vertcat(-c + r, -T + p["B"] * r - p["beta"] * (T - u[0])) / p["theta"]


def make_bases():
    x = B.state(2)
    return B.constant(2) + B.linear(2) + B.custom([rate(X0[0] + x[0], X0[1] + x[1])], ["r(x)"])


system = System(
    name="cstr", n=2, m=1, dynamics=dynamics, make_bases=make_bases,
    Q=np.diag([10.0, 1.0]), R=np.array([1.0]), gamma=0.001, x_ref=np.zeros(2),
    initial_low=np.array([-0.05, -0.3]), initial_high=np.array([0.05, 0.3]),
    domain_low=np.array([-0.4, -2.0]), domain_high=np.array([0.5, 2.0]),
    tolerance=0.01, duration=1800.0, u_min=np.array([-2.0]), u_max=np.array([2.0]),
    parameters=PARAMETERS,
)
