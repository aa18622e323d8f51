"""Example 4 of the paper: the double inverted pendulum on a cart.

State x = [q, θ₁, θ₂, q̇, θ̇₁, θ̇₂] (cart position, angles from upright, their
rates), one input u (force on the cart)::

    ẋ = [ẏ; M(y)⁻¹ f(y, ẏ)],  y = [q, θ₁, θ₂],

    M = [[m+m₁+m₂,          l₁(m₁+m₂)cos θ₁,   m₂l₂cos θ₂],
         [l₁(m₁+m₂)cos θ₁,  l₁²(m₁+m₂),        l₁l₂m₂cos(θ₁−θ₂)],
         [m₂l₂cos θ₂,       l₁l₂m₂cos(θ₁−θ₂),  l₂²m₂]]

    f = [l₁(m₁+m₂)θ̇₁² sin θ₁ + m₂l₂θ̇₂² sin θ₂ − d₁q̇ + u,
         −l₁l₂m₂θ̇₂² sin(θ₁−θ₂) + g(m₁+m₂)l₁ sin θ₁ − d₂θ̇₁,
          l₁l₂m₂θ̇₁² sin(θ₁−θ₂) + g l₂m₂ sin θ₂ − d₃θ̇₂]

with the paper's m = 6, m₁ = 3, m₂ = 1, l₁ = 1, l₂ = 2, d₁ = 10, d₂ = 1, d₃ = 0.5,
g = 9.8; Φ = {1, x, x²} (13 bases: 1, the six states and their six squares, as in the
paper's identified model), Q = diag(15, 15, 15, 1, 1, 1), R = 1.  M⁻¹f is written with
``casadi.solve``.

Two readings of the paper:

* The paper prints "−d₂θ₁, −d₃θ₂" in f; we read them as joint damping −d₂θ̇₁, −d₃θ̇₂,
  like −d₁q̇ on the cart: the paper's identified model has −0.598 x₅ in ẋ₅, a rate term
  of the size this reading gives.
* With the stated masses ∂ẋ/∂u at the upright is ±1/m; the paper's identified input
  gains are about 30× larger while its drift is close to ours, so it probably scaled the
  input differently.  We keep the stated parameters.

Choices the paper leaves open: γ = 0.1; the initial set θ₁, θ₂ uniform in ±0.1 rad, the
other states 0 (``angle_range``); D: |q| ≤ 5 m, |θ₁|, |θ₂| ≤ 0.6 rad, |rates| ≤ 10, which
keeps the data local, where {1, x, x²} can represent the plant; tolerance ‖x‖ < 0.05 held
for the last second; episodes of 20 s, up to 10, each keeping the database and the model
and restarting P from P₀ = 0; |u| ≤ 300.  The cart position is invariant
(``invariant_states=(0,)``): every episode restarts from the same x₀, so q moves with the
angles, and a fit with a q column put the plant's nonlinear residual on it.

Settings (:data:`SETTINGS`), each chosen on tuning seeds that are not the reported ones:

* h = 1 ms, control and model updates every 10 samples (100 Hz), the first fit after
  200 samples, λ = 0.05.
* A decaying database of memory 5000 (no sample stored): the float C state is 23 kB
  instead of the 283 kB of a FIFO of 5000, with the same regulation rate.
* A multisine of peak 20 for the first second of every episode, its own per episode.
* Ridge 3·10⁻⁴: it bounds the fit in the regressor's weak directions (q̇ + θ̇₁, θ₁ with
  θ₂): 32/36 tuning seeds against 26/36 without.
* The odd model class (``model_class='odd'``), as the plant is odd about the upright:
  34/36 against 32/36 for the linear class.
* Row weights exp(−x̃ᵀQx̃/1.2²), favouring data near the upright.
* The sampled-data law over the 10 ms hold, 10 Riccati iterations per update and a warm
  start of 5 s of P-time: 97/120 of the ±0.2 rad starts of seeds 600–719 within 5
  episodes, against 90/120 with the continuous law.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from .. import bases as B
from ..settings import DecayingDatabase, Exploration, Identification, SampledData, SOLSettings
from ..lqr import linearize
from .base import System

M_CART, M1, M2 = 6.0, 3.0, 1.0
L1, L2 = 1.0, 2.0
D1, D2, D3 = 10.0, 1.0, 0.5
G = 9.8

#: The default tuning of the online loop (fixed for the system, never per seed).
SETTINGS = SOLSettings(h=0.001, control_every=10,
                       identification=Identification(threshold=0.05, min_samples=200, ridge=3e-4,
                                                     model_class="odd", row_weight=1.2),
                       database=DecayingDatabase(memory=5000),
                       exploration=Exploration(amplitude=20.0, time=1.0, every_episode=True),
                       p_update=SampledData(speed=10.0, warm_time=5.0))


#: The physical parameters of :func:`dynamics`: the cart's and links' masses m, m₁, m₂, the link
#: lengths l₁, l₂, the damping d₁ (cart), d₂, d₃ (joints) and gravity g.
PARAMETERS = {"m": M_CART, "m1": M1, "m2": M2, "l1": L1, "l2": L2, "d1": D1, "d2": D2, "d3": D3, "g": G}


def mass_matrix(y, params=PARAMETERS):
    """M(y) of the paper, y = [q, θ₁, θ₂] (CasADi)."""
    m, m1, m2, l1, l2 = params["m"], params["m1"], params["m2"], params["l1"], params["l2"]
    _, t1, t2 = y[0], y[1], y[2]
    c1, c2, c12 = ca.cos(t1), ca.cos(t2), ca.cos(t1 - t2)
    return ca.vertcat(
        ca.horzcat(m + m1 + m2, l1 * (m1 + m2) * c1, m2 * l2 * c2),
        ca.horzcat(l1 * (m1 + m2) * c1, l1 ** 2 * (m1 + m2), l1 * l2 * m2 * c12),
        ca.horzcat(m2 * l2 * c2, l1 * l2 * m2 * c12, l2 ** 2 * m2),
    )


def forces(y, yd, u, params=PARAMETERS):
    """f(y, ẏ) of the paper, with the damping on the angular velocities (CasADi)."""
    m1, m2, l1, l2, g = params["m1"], params["m2"], params["l1"], params["l2"], params["g"]
    d1, d2, d3 = params["d1"], params["d2"], params["d3"]
    _, t1, t2 = y[0], y[1], y[2]
    qd, t1d, t2d = yd[0], yd[1], yd[2]
    s1, s2, s12 = ca.sin(t1), ca.sin(t2), ca.sin(t1 - t2)
    return ca.vertcat(
        l1 * (m1 + m2) * t1d ** 2 * s1 + m2 * l2 * t2d ** 2 * s2 - d1 * qd + u,
        -l1 * l2 * m2 * t2d ** 2 * s12 + g * (m1 + m2) * l1 * s1 - d2 * t1d,
        l1 * l2 * m2 * t1d ** 2 * s12 + g * l2 * m2 * s2 - d3 * t2d,
    )


def dynamics(x, u, params=PARAMETERS):
    """ẋ = [ẏ; M(y)⁻¹ f(y, ẏ)], the paper's eq. (double_pend); ``params`` (default :data:`PARAMETERS`)."""
    y, yd = x[0:3], x[3:6]
    return ca.vertcat(yd, ca.solve(mass_matrix(y, params), forces(y, yd, u[0], params)))


def make_bases():
    """Φ = {1, x, x²}: the constant, the six states and their six squares (13 bases, as in the paper)."""
    return B.constant(6) + B.linear(6) + B.monomials(6, [2])


def linearization():
    """(A, B) of the true plant at the upright, by ``casadi.jacobian`` (for documentation and tests)."""
    x, u = ca.SX.sym("x", 6), ca.SX.sym("u", 1)
    return linearize(ca.Function("f", [x, u], [dynamics(x, u)]), np.zeros(6))


def system(angle_range: float = 0.1, settings: SOLSettings | None = None) -> System:
    """The benchmark; ``angle_range`` sets the initial set θ₁, θ₂ ∈ [−a, a] (default 0.1 rad)."""
    a = float(angle_range)
    zero = np.zeros(6)
    lo = zero.copy(); hi = zero.copy()
    lo[1:3], hi[1:3] = -a, a
    dom = np.array([5.0, 0.6, 0.6, 10.0, 10.0, 10.0])
    return System(
        name="double_pendulum", n=6, m=1, dynamics=dynamics, make_bases=make_bases,
        Q=np.diag([15.0, 15.0, 15.0, 1.0, 1.0, 1.0]), R=np.array([1.0]), gamma=0.1, x_ref=zero,
        initial_low=lo, initial_high=hi, domain_low=-dom, domain_high=dom,
        tolerance=0.05, duration=20.0, episodes=10,
        settings=settings or SETTINGS, u_min=np.array([-300.0]), u_max=np.array([300.0]),
        reset_P=True, notes=__doc__, invariant_states=(0,), parameters=PARAMETERS,
        state_names=(r"$q$", r"$\theta_1$", r"$\theta_2$", r"$\dot q$", r"$\dot\theta_1$",
                     r"$\dot\theta_2$"), state_units=("m", "rad", "rad", "m/s", "rad/s", "rad/s"),
        input_names=("force",), input_units=("N",),
    )
