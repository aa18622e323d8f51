"""Example 3 of the paper: cartpole swing-up.

State x = [angle of the pole from upright, angular velocity, cart position, cart
velocity], input u = force on the cart, m = 0.1, M = 1, L = 0.8, g = 9.8::

    ẋ₁ = x₂
    ẋ₂ = (−u cos x₁ − mL x₂² sin x₁ cos x₁ + (M+m) g sin x₁) / (L (M + m sin² x₁))
    ẋ₃ = x₄
    ẋ₄ = (u + m sin x₁ (L x₂² − g cos x₁)) / (M + m sin² x₁)

(paper eq. (cartpole): Lagrange's equations of a point mass on a massless rod, the
angle from upright).  Φ = {1, x, x², x³, sin x, cos x} (21 bases),
Q = diag(60, 1.5, 180, 45), R = 1.  Objective (paper): start near the hanging position
±π, swing up to x_ref = 0 and stay.

The angle is not wrapped into (−π, π]: x₁ = 0 is the target, x₁ = ±2π is not.
Wrapping makes the measured state jump by 2π at the bottom, which breaks the finite
differences and the polynomial bases.

Choices the paper leaves open:

* γ = 0.1; the initial set is the union of x₁ ∈ π ± 0.2 and x₁ ∈ −π ± 0.2 with the other
  states 0 (even seeds start on the +π side, odd seeds on the −π side:
  :meth:`CartpoleSystem.sample_x0`); D: |x₁| ≤ 3π, |x₂| ≤ 30 rad/s, |x₃| ≤ 10 m,
  |x₄| ≤ 30 m/s; tolerance ‖x‖ < 0.1 held for the last second; episodes of 30 s, up to 5,
  each restarting P from P₀ = 0 (a swing-up happens while P still grows from 0).
* |u| ≤ 30 N.  The bound sets how much energy the law pumps into one half-swing, and
  so on which side the pole first goes over; a run that first reaches the far upright
  ±2π seldom comes back.  One episode regulates 153/200 fresh seeds at 30 N against
  105/200 at 50 N.
* The cart position is invariant (``invariant_states=(2,)``): on a level track the plant
  does not depend on x₃, so the fits leave out the bases of x₃ (the value function keeps
  them): one episode at 50 N went from 38/100 to 53/100 on seeds 0–99.

Settings (:data:`SETTINGS`): h = 5 ms, control at 100 Hz, N_d = 2000, the first fit after
200 samples, λ = 0.05, a multisine of peak 10 for the first 2 s, and ridge 10⁻⁴ on the
unit-norm columns: near hanging 1, x₁, x₁², x₁³, sin x₁ and cos x₁ are nearly collinear,
and without it the models carry cancelling coefficients of several hundred (one-episode
swing-ups 0/4 tuning seeds, 8/14 with it).
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from .. import bases as B
from ..settings import Exploration, FifoDatabase, Identification, SOLSettings
from .base import System

MP, MC, L, G = 0.1, 1.0, 0.8, 9.8   # pole mass m, cart mass M, length, gravity


#: The physical parameters of :func:`dynamics`: pole mass m, cart mass M, length L, gravity g.
PARAMETERS = {"m": MP, "M": MC, "L": L, "g": G}


def dynamics(x, u, params=PARAMETERS):
    """The cartpole, paper eq. (cartpole); ``params`` (default :data:`PARAMETERS`) gives m, M, L, g."""
    mp, mc, ln, g = params["m"], params["M"], params["L"], params["g"]
    s, c = ca.sin(x[0]), ca.cos(x[0])
    d = mc + mp * s ** 2
    return ca.vertcat(
        x[1],
        (-u[0] * c - mp * ln * x[1] ** 2 * s * c + (mc + mp) * g * s) / (ln * d),
        x[3],
        (u[0] + mp * s * (ln * x[1] ** 2 - g * c)) / d,
    )


def make_bases():
    """Φ = {1, x, x², x³, sin x, cos x}."""
    n = 4
    return B.constant(n) + B.linear(n) + B.power(n, 2) + B.power(n, 3) + B.sin(n) + B.cos(n)


@dataclass
class CartpoleSystem(System):
    """The cartpole, whose initial set is the union of a box around +π and its mirror around −π."""

    def sample_x0(self, seed: int) -> np.ndarray:
        """x₀ near hanging: +π side for even seeds, −π side for odd seeds, angle uniform in the box."""
        x = np.random.default_rng(seed).uniform(self.initial_low, self.initial_high)
        if seed % 2:
            x[0] = -x[0]
        return x


SETTINGS = SOLSettings(h=0.005, control_every=2,
                       identification=Identification(threshold=0.05, min_samples=200, ridge=1e-4),
                       database=FifoDatabase(capacity=2000),
                       exploration=Exploration(amplitude=10.0, time=2.0))


def system() -> System:
    return CartpoleSystem(
        name="cartpole", n=4, m=1, dynamics=dynamics, make_bases=make_bases,
        Q=np.diag([60.0, 1.5, 180.0, 45.0]), R=np.array([1.0]), gamma=0.1, x_ref=np.zeros(4),
        initial_low=np.array([np.pi - 0.2, 0.0, 0.0, 0.0]), initial_high=np.array([np.pi + 0.2, 0.0, 0.0, 0.0]),
        domain_low=np.array([-3 * np.pi, -30.0, -10.0, -30.0]), domain_high=np.array([3 * np.pi, 30.0, 10.0, 30.0]),
        tolerance=0.1, duration=30.0, episodes=5, settings=SETTINGS,
        u_min=np.array([-30.0]), u_max=np.array([30.0]), reset_P=True,
        state_names=(r"$\theta$", r"$\dot\theta$", r"$x$", r"$\dot x$"), state_units=("rad", "rad/s", "m", "m/s"),
        input_names=("force",), input_units=("N",),
        notes=__doc__, paper_x0=[], invariant_states=(2,), parameters=PARAMETERS,
    )
