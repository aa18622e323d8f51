"""Example 3 of the paper: cartpole swing-up.

State x = [angle of the pole from upright, angular velocity, cart position, cart
velocity], input u = force on the cart, m = 0.1, M = 1, L = 0.8, g = 9.8:

    ẋ₁ = x₂
    ẋ₂ = (−u cos x₁ − mL x₂² sin x₁ cos x₁ + (M+m) g sin x₁) / (L (M + m sin² x₁))
    ẋ₃ = x₄
    ẋ₄ = (u + m sin x₁ (L x₂² − g cos x₁)) / (M + m sin² x₁)

(paper eq. (cartpole); it is what Lagrange's equations give for a point mass on a
massless rod with the angle measured from upright).  Φ = {1, x, x², x³, sin x, cos x}
(21 bases), Q = diag(60, 1.5, 180, 45), R = 1.  Objective (paper): start near the
hanging position ±π, swing up to x_ref = 0 and stay.

The angle is NOT wrapped into (−π, π]: x₁ = 0 is the target, x₁ = ±2π is not.
Wrapping makes the measured state jump by 2π at the bottom, which breaks the
finite-difference ẋ and the polynomial bases (measured before this repository, with
the paper's own identified model held fixed: hanging 4/4 with a wrapped angle, swung up
10/10 unwrapped).

Choices the paper leaves open, documented here (fixed for every seed; tuned on
seeds 1000+; numbers in docs/notes/2026-12-16-lorenz-cartpole-tuning.md):

* γ = 0.1.
* initial set: the union of the two boxes x₁ ∈ [π − 0.2, π + 0.2] and
  x₁ ∈ [−π − 0.2, −π + 0.2], with x₂ = x₃ = x₄ = 0.  Even seeds start on the +π
  side, odd seeds on the −π side (so 20 seeds are 10 + 10); the seed then draws
  the angle uniformly in its box.  ``initial_low``/``initial_high`` hold the +π
  box; :meth:`CartpoleSystem.sample_x0` mirrors it for odd seeds.
* domain D: |x₁| ≤ 3π (the pole may overshoot by a turn either way), |x₂| ≤ 30 rad/s,
  |x₃| ≤ 10 m, |x₄| ≤ 30 m/s.
* tolerance ‖x‖ < 0.1, held for at least the last second; episodes of 30 s
  (on tuning seeds successful swing-ups entered the tolerance at 10–23 s).
* input bounds |u| ≤ 30 N (unbounded, early models drove |u| to 4e5).  The bound
  also sets how much energy the law can pump into one half-swing, and that decides
  on which side the pole first goes over: a run that first reaches the far upright
  ±2π seldom comes back to 0.  One episode regulates 153/200 at 30 N on fresh
  seeds, against 105/200 at 50 N; the swing-up is slower and costlier (median
  16.4 s and J = 9 990 on seeds 0–19, against 12.3 s and 7 290).  The measurements:
  docs/notes/2026-12-18-cartpole-input-bound.md.
* episodes: up to 5 by default.  A later episode restarts from the same x₀ and
  keeps the database and the model, but resets P to P₀ = 0 (``reset_P=True``):
  the swing-up happens while P is still growing from 0 (a P-ODE at 2× real time
  swung up 0/12 tuning seeds in one episode; keeping P was not measured).
* SOLSettings: h = 5 ms, control at 100 Hz, N_d = 2000, first fit after 200
  samples, exploration multisine of peak 10 for the first 2 s, λ = 0.05,
  midpoint-paired differences, ridge 1e-4 on the unit-norm columns of Θ.  Near
  hanging 1, x₁, x₁², x₁³, sin x₁ and cos x₁ are nearly collinear; without a
  ridge the least-squares model carries cancelling coefficients of several hundred
  (e.g. −918 x₁ + 932 sin x₁) and single-episode swing-ups failed 0/4 on tuning
  seeds; ridge 1e-4 gave 8/14 (1e-3: 3/6, 1e-2: 2/6).

* The cart position is declared invariant (``invariant_states=(2,)``): on a level
  track the plant does not depend on x₃ (``casadi.depends_on``), so the fits leave
  out the five bases x₃, x₃², x₃³, sin x₃, cos x₃ in W and in W₁ (the value function
  keeps them).  In one 30 s episode, at the 50 N bound of then, this lifts the
  swing-up from 38/100 to 53/100 on seeds 0–99 and from 48/100 to 58/100 on seeds
  500–599; the spin-outs past 3π fall from 34 and 31 to 8 and 6
  (``tools/tuning/cartpole_one_episode.py --seeds 100 --set none --set
  invariant_states=none``).

Measured with these settings (solcasadi 0.6.0):
``solcasadi sweep cartpole --seeds 20`` regulates 20/20 within 5 episodes, 19 in the
first (median 1 episode, 16.2 s); seeds 300–319: 20/20, 18 in the first.  One episode
of 30 s regulates 153/200 on seeds 1100–1299, 153/200 on 1300–1499 and 79/100 on
1500–1599 (385/500, 77.0 %), seeds that entered no choice
(``tools/tuning/cartpole_one_episode.py --seeds 200 --first-seed 1100``).  The rest
mostly first went over on the far side, then either left D or was held at x₁ = ±2π.  The earlier levers for a one-episode swing-up stayed within the
seed-to-seed spread at 50 N: P held at 0 through the exploration, a wider
exploration, ridge, the first fit's size, a warm start of P, γ, N_d, the odd model
class (docs/notes/2026-12-16-cartpole-one-episode.md).
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from .. import bases as B
from ..controller import SOLSettings
from .base import System

MP, MC, L, G = 0.1, 1.0, 0.8, 9.8   # pole mass m, cart mass M, length, gravity


def dynamics(x, u):
    """The true cartpole, paper eq. (cartpole)."""
    s, c = ca.sin(x[0]), ca.cos(x[0])
    d = MC + MP * s ** 2
    return ca.vertcat(
        x[1],
        (-u[0] * c - MP * L * x[1] ** 2 * s * c + (MC + MP) * G * s) / (L * d),
        x[3],
        (u[0] + MP * s * (L * x[1] ** 2 - G * c)) / d,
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


SETTINGS = SOLSettings(h=0.005, control_every=2, threshold=0.05, capacity=2000, min_samples=200,
                       derivative="midpoint", explore_amplitude=10.0, explore_time=2.0,
                       ridge=1e-4)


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
        notes=__doc__, paper_x0=[], invariant_states=(2,),
    )
