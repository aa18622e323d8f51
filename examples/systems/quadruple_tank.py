"""The quadruple-tank process: four water tanks, two pumps, levels of two tanks regulated.

State [h₁, h₂, h₃, h₄] (levels in cm, as deviations from the operating point),
inputs the two pump voltages' deviations from 3 V, within 0–10 V.  Pump 1
feeds tanks 1 and 4, pump 2 tanks 2 and 3; tanks 3 and 4 drain into 1 and 2
(Johansson, IEEE Trans. Control Syst. Technol. 8(3), 2000, with its
minimum-phase parameters P₋):

    A₁ ḣ₁ = −a₁√(2g h₁) + a₃√(2g h₃) + γ₁k₁v₁,   A₃ ḣ₃ = −a₃√(2g h₃) + (1 − γ₂)k₂v₂
    A₂ ḣ₂ = −a₂√(2g h₂) + a₄√(2g h₄) + γ₂k₂v₂,   A₄ ḣ₄ = −a₄√(2g h₄) + (1 − γ₁)k₁v₁

A = (28, 32, 28, 32) cm², a = (0.071, 0.057, 0.071, 0.057) cm², k = (3.33,
3.35) cm³/(V·s), γ = (0.70, 0.60), g = 981 cm/s².  The operating point is the
equilibrium at v = (3, 3) V, h ≈ (12.3, 12.8, 1.6, 1.4) cm; its time constants
are 62, 91, 23 and 30 s.  Bases {1, x, √h_i} (the outflows' law).  x₀ within
3 cm in the lower tanks and 1 cm in the upper ones.

    solcasadi sweep examples/systems/quadruple_tank.py:system --seeds 20
"""

import casadi as ca
import numpy as np

from solcasadi import bases as B
from solcasadi.systems import System

AREA = np.array([28.0, 32.0, 28.0, 32.0])
HOLE = np.array([0.071, 0.057, 0.071, 0.057])
KP, GAM, G = np.array([3.33, 3.35]), np.array([0.70, 0.60]), 981.0
V0 = np.array([3.0, 3.0])
# the equilibrium at V0: the upper tanks drain what their pump gives them, the lower ones both inflows
_q = np.array([GAM[0] * KP[0] * V0[0], GAM[1] * KP[1] * V0[1],
               (1 - GAM[1]) * KP[1] * V0[1], (1 - GAM[0]) * KP[0] * V0[0]])
_q[:2] += _q[2:]
H0 = (_q / HOLE) ** 2 / (2 * G)


#: What a wrong prior scales, one factor each; the operating point (H0, V0) is measured, so it stays.
PARAMETERS = {**{f"A{i + 1}": float(AREA[i]) for i in range(4)}, **{f"a{i + 1}": float(HOLE[i]) for i in range(4)},
              "k1": float(KP[0]), "k2": float(KP[1]), "gamma1": float(GAM[0]), "gamma2": float(GAM[1]), "g": G}


def dynamics(x, u, params=PARAMETERS):
    p = params
    area, hole = [p[f"A{i + 1}"] for i in range(4)], [p[f"a{i + 1}"] for i in range(4)]
    k, gam = (p["k1"], p["k2"]), (p["gamma1"], p["gamma2"])
    h = [H0[i] + x[i] for i in range(4)]
    v = [V0[j] + u[j] for j in range(2)]
    out = [hole[i] * ca.sqrt(2 * p["g"] * h[i]) for i in range(4)]
    return ca.vertcat((-out[0] + out[2] + gam[0] * k[0] * v[0]) / area[0],
                      (-out[1] + out[3] + gam[1] * k[1] * v[1]) / area[1],
                      (-out[2] + (1 - gam[1]) * k[1] * v[1]) / area[2],
                      (-out[3] + (1 - gam[0]) * k[0] * v[0]) / area[3])


def make_bases():
    x = B.state(4)
    return B.constant(4) + B.linear(4) + B.custom([ca.sqrt(H0[i] + x[i]) for i in range(4)],
                                                  [f"sqrt(h{i + 1})" for i in range(4)])


system = System(
    name="quadruple_tank", n=4, m=2, dynamics=dynamics, make_bases=make_bases,
    Q=np.eye(4), R=np.array([1.0, 1.0]), gamma=0.001, x_ref=np.zeros(4),
    initial_low=np.array([-3.0, -3.0, -1.0, -1.0]), initial_high=np.array([3.0, 3.0, 1.0, 1.0]),
    domain_low=-0.9 * H0, domain_high=20.0 - H0,
    tolerance=0.1, duration=1200.0, u_min=-V0, u_max=10.0 - V0, parameters=PARAMETERS,
)
