"""Example 1 of the paper: the pendulum.

ẋ₁ = −x₂,  ẋ₂ = −(g/l) sin x₁ − (k/m) x₂ + u/(m l²), with m = 0.1, l = 0.5,
k = 0.1, g = 9.8 (so −19.6 sin x₁ − x₂ + 40 u), Φ = {1, x, sin x},
Q = diag(1, 1), R = 2.  x = 0 is the upright (unstable, eigenvalue +3.95/s).

Choices the paper leaves open: γ = 0.1; initial set [−π, π] × [−4, 4]; D = |x₁| ≤ 4π,
|x₂| ≤ 30; tolerance ‖x‖ < 0.05 held for the last second; runs of 10 s, one episode.

Settings: N_d = 200, the first fit after 20 samples, λ = 0.05, and a multisine of peak 0.5
for 1 s (the input gain is 40 rad/s² per unit).  From x₀ = [−0.51, −1.18] a peak of 0.2
leaves a spurious cancelling pair x₂, sin x₂ in ẋ₁ on 2 of 20 seeds; 0.5 on none.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from .. import bases as B
from ..settings import Exploration, FifoDatabase, Identification, SOLSettings
from .base import System

M, L, KF, G = 0.1, 0.5, 0.1, 9.8

#: The physical parameters of :func:`dynamics`: mass m, length l, friction k, gravity g.
PARAMETERS = {"m": M, "l": L, "k": KF, "g": G}


def dynamics(x, u, params=PARAMETERS):
    """The pendulum, paper eq. (pend); ``params`` (default :data:`PARAMETERS`) gives m, l, k, g."""
    m, ln, k, g = params["m"], params["l"], params["k"], params["g"]
    return ca.vertcat(-x[1], -g / ln * ca.sin(x[0]) - k / m * x[1] + u[0] / (m * ln ** 2))


def make_bases():
    """Φ = {1, x, sin x}."""
    return B.constant(2) + B.linear(2) + B.sin(2)


#: The settings of the pendulum (module docstring).
SETTINGS = SOLSettings(h=0.005, control_every=2,
                       identification=Identification(threshold=0.05, min_samples=20),
                       database=FifoDatabase(capacity=200),
                       exploration=Exploration(amplitude=0.5, time=1.0))


def system() -> System:
    return System(
        name="pendulum", n=2, m=1, dynamics=dynamics, make_bases=make_bases,
        Q=np.diag([1.0, 1.0]), R=np.array([2.0]), gamma=0.1, x_ref=np.zeros(2),
        initial_low=np.array([-np.pi, -4.0]), initial_high=np.array([np.pi, 4.0]),
        domain_low=np.array([-4 * np.pi, -30.0]), domain_high=np.array([4 * np.pi, 30.0]),
        tolerance=0.05, duration=10.0, episodes=1,
        settings=SETTINGS,
        notes=__doc__, paper_x0=[[-0.51, -1.18], [3.27, 1.92]], parameters=PARAMETERS,
        state_names=(r"$\theta$", r"$-\dot\theta$"), state_units=("rad", "rad/s"), input_names=("torque",), input_units=("N·m",),
    )
