"""Example 1 of the paper: the pendulum.

ẋ₁ = −x₂,  ẋ₂ = −(g/l) sin x₁ − (k/m) x₂ + u/(m l²), with m = 0.1, l = 0.5,
k = 0.1, g = 9.8 (so −19.6 sin x₁ − x₂ + 40 u), Φ = {1, x, sin x},
Q = diag(1, 1), R = 2.  x = 0 is the upright (unstable, eigenvalue +3.95/s).

Choices the paper leaves open, documented here:

* γ = 0.1 (a small discount; the LQR baseline uses A − γ/2 I).
* initial set [−π, π] × [−4, 4]; domain D = |x₁| ≤ 4π, |x₂| ≤ 30.
* tolerance ‖x‖ < 0.05, held for the last second; runs of 10 s; one episode.
* exploration: a multisine of peak 0.5 for 1 s (the input gain is 40 rad/s² per
  unit), first fit after 20 samples, N_d = 200, λ = 0.05, midpoint-paired differences.
  Measured (x₀ = [−0.51, −1.18], seeds 0–19): with peak 0.2 the first fit, from
  0.1 s of data near upright, cannot tell x₂ from sin x₂ and keeps a spurious
  cancelling pair (≈ ∓0.45) in ẋ₁ on 2/20 seeds; peak 0.5 or 50 samples before
  the first fit remove it (0/20). Peak 0.5 costs less (median online J 0.44
  against 0.63 for 50 samples). A ridge is harmful here: ridge 1e-4 on the
  normalised columns gave spurious terms on 12/12 seeds and a learned cost of 8500.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from .. import bases as B
from ..controller import SOLSettings
from .base import System

M, L, KF, G = 0.1, 0.5, 0.1, 9.8


def dynamics(x, u):
    """The true pendulum, paper eq. (pend)."""
    return ca.vertcat(-x[1], -G / L * ca.sin(x[0]) - KF / M * x[1] + u[0] / (M * L ** 2))


def make_bases():
    """Φ = {1, x, sin x}."""
    return B.constant(2) + B.linear(2) + B.sin(2)


def system() -> System:
    return System(
        name="pendulum", n=2, m=1, dynamics=dynamics, make_bases=make_bases,
        Q=np.diag([1.0, 1.0]), R=np.array([2.0]), gamma=0.1, x_ref=np.zeros(2),
        initial_low=np.array([-np.pi, -4.0]), initial_high=np.array([np.pi, 4.0]),
        domain_low=np.array([-4 * np.pi, -30.0]), domain_high=np.array([4 * np.pi, 30.0]),
        tolerance=0.05, duration=10.0, episodes=1,
        settings=SOLSettings(h=0.005, control_every=2, threshold=0.05, capacity=200, min_samples=20,
                             derivative="midpoint", explore_amplitude=0.5, explore_time=1.0),
        notes=__doc__, paper_x0=[[-0.51, -1.18], [3.27, 1.92]],
        state_names=(r"$\theta$", r"$-\dot\theta$"), state_units=("rad", "rad/s"), input_names=("torque",), input_units=("N·m",),
    )
