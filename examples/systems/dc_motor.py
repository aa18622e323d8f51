"""Speed control of a DC motor driving a fan, with the armature's electrical dynamics.

State [ω, i] (shaft speed and armature current, as deviations from the
operating point ω₀ = 100 rad/s, i₀), input the armature voltage's deviation u
from its value V₀ = 6.02 V there, within a 0–12 V supply.  The armature-controlled
motor of Franklin, Powell & Emami-Naeini, *Feedback Control of Dynamic Systems*,
§2.3, with a fan's quadratic drag c ω² as its load:

    J ω̇ = K i − b ω − c ω²,  L i̇ = V − R i − K ω

R = 1 Ω, L = 1 mH, K = 0.05 N·m/A, J = 2.5·10⁻⁵ kg·m², b = 10⁻⁵ N·m·s,
c = 5·10⁻⁶ N·m·s² (0.05 N·m at ω₀).  Stable, with modes of 1.1 ms (electrical)
and 9 ms (mechanical).  Bases {1, x, ω²}; x₀ a speed step of up to 50 rad/s.

    solcasadi sweep examples/systems/dc_motor.py:system --seeds 20
"""

import casadi as ca
import numpy as np

from solcasadi import bases as B
from solcasadi.systems import System

R_A, L_A, K_M, J, B_F, C_F = 1.0, 1e-3, 0.05, 2.5e-5, 1e-5, 5e-6
W0 = 100.0
I0 = (B_F * W0 + C_F * W0 ** 2) / K_M
V0 = R_A * I0 + K_M * W0
#: What a wrong prior scales; the operating point (W0, I0, V0) is measured, so it stays.
PARAMETERS = {"R": R_A, "L": L_A, "K": K_M, "J": J, "b": B_F, "c": C_F}


def dynamics(x, u, params=PARAMETERS):
    p = params
    w, i = W0 + x[0], I0 + x[1]
    return ca.vertcat((p["K"] * i - p["b"] * w - p["c"] * w ** 2) / p["J"],
                      (V0 + u[0] - p["R"] * i - p["K"] * w) / p["L"])


def make_bases():
    return B.constant(2) + B.linear(2) + B.power(2, 2, [0])


system = System(
    name="dc_motor", n=2, m=1, dynamics=dynamics, make_bases=make_bases,
    Q=np.diag([0.01, 1.0]), R=np.array([1.0 / 36.0]), gamma=0.1, x_ref=np.zeros(2),
    initial_low=np.array([-50.0, 0.0]), initial_high=np.array([50.0, 0.0]),
    domain_low=np.array([-100.0, -20.0]), domain_high=np.array([100.0, 20.0]),
    tolerance=0.5, duration=1.2, u_min=np.array([-V0]), u_max=np.array([12.0 - V0]),
    parameters=PARAMETERS,
)
