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

with the paper's m = 6, m₁ = 3, m₂ = 1, l₁ = 1, l₂ = 2, d₁ = 10, d₂ = 1,
d₃ = 0.5, g = 9.8; Φ = {1, x, x²} (13 bases: 1, x₁..x₆,
x₁²..x₆²; the squares only, as in the paper's identified model), Q = diag(15,15,15,1,1,1), R = 1.
M⁻¹f is written with ``casadi.solve`` (no hand inversion).

Two readings of the paper
-------------------------
* **Damping on the angular velocities.** The paper prints "−d₂θ₁, −d₃θ₂" in f;
  read literally that is a spring on the angles.  We read it as joint damping,
  −d₂θ̇₁ and −d₃θ̇₂, like −d₁q̇ on the cart: the paper's identified model
  (eq. ``double_id``) has −0.598 x₅ in ẋ₅, a rate term of the size this reading
  gives (the true linearisation's ẋ₅ row is 19.6 θ₁ − 3.267 θ₂ + 1.667 q̇
  − 0.5 θ̇₁ + 0.083 θ̇₂, see :func:`linearization`).
* **Input gain.** With the stated masses ∂ẋ/∂u at the upright is
  [0, 0, 0, 0.1667, −0.1667, 0] = ±1/m (``casadi.jacobian`` in
  :func:`linearization`).  The paper's identified model has +5.013 u and
  −4.991 u, about 30× larger, while its A block is close to ours (16.72 θ₁,
  −2.33 θ₂ in ẋ₅ against 19.6, −3.27), so the paper probably scaled the input
  differently from what it prints.  We keep the stated parameters; scaling the
  input ×30 did not make the problem easier (0/6, measured before this repository).

Choices the paper leaves open
-----------------------------
* γ = 0.1.  Initial set: q = 0, rates 0, θ₁, θ₂ uniform in ±0.1 rad
  (``angle_range``).  Domain D: |q| ≤ 5 m, |θ₁|, |θ₂| ≤ 0.6 rad, |rates| ≤ 10;
  leaving D ends the episode (it keeps the data local, where {1, x, x²} can
  represent the plant).  Tolerance ‖x‖ < 0.05 held for the last second;
  episodes of 20 s (LQR itself needs ~15 s to bring the cart back).
* Up to 10 episodes; a later episode keeps the database and the model, restarts
  P from P₀ = 0 (``reset_P``) and runs the warm start and its own multisine again.
* |u| ≤ 300, for SOL and LQR alike.
* The cart position is declared invariant (``invariant_states=(0,)``): the
  plant does not depend on q (``casadi.depends_on``), so the regression leaves
  out x₁ and x₁²·u.  Every episode restarts from the same x₀, so q moves with
  the angles, and a fit with a q column put the plant's nonlinear residual on
  it (seed 1 at ±0.2 rad: −1.69 q and −4.54 q in ẋ₅, ẋ₆, both truly 0).  Seeds
  0–19 within 5 episodes: ±0.2 rad 15/20 against 8/20, ±0.3 rad 8/20 against
  3/20, ±0.1 rad 20/20 (8 in the first episode).  Record:
  docs/notes/2026-12-16-double-pendulum-wide.md.

Loop settings (:data:`SETTINGS`), each with the measurement behind it, on the
tuning seeds 100–135 at ±0.1 rad unless said (never the reported seeds 0–19):

* h = 1 ms, control, P and model updates every 10 samples (100 Hz); midpoint
  differences; first fit after 200 samples; λ = 0.05.
* Exponentially weighted normal equations with a memory of 5000 samples instead
  of a FIFO of N_d = 5000 samples (``decay_samples=5000``): nothing is stored, so
  the generated C's state is 23 kB in float instead of 283 kB; 67/72 tuning seeds
  regulated, as with the FIFO.
* Exploration: a multisine of peak 20 for the first second of *every* episode,
  a different one per episode (``explore_episodes``): without it episodes 2–10
  had no excitation and a failed episode could repeat identically (seeds
  100–111: 9/12 against 8/12 with the Q-metric row weights alone).
* Ridge 3·10⁻⁴ on the unit-norm columns: it bounds the fit in the regressor's
  weak directions, q̇ + θ̇₁ and θ₁ with θ₂ (smallest singular value 6·10⁻⁶),
  where plain least squares puts large cancelling coefficients: 32/36 against
  26/36 without; 10⁻⁴ to 10⁻³ is a plateau, 10⁻² biases the model (5/12).
* Model class odd about the upright for the whole run (``model_class='odd'``:
  x in W, 1·u and x_i²·u in W_j), as the plant is, f(−x, −u) = −f(x, u).  The
  x_i²·u carry the input gain's change with the angles, the largest nonlinear
  term: 34/36 against 32/36 for the linear columns {x, 1·u}; over 272 seeds run
  with both, 31 wins against 14 (sign test p = 0.016).  All columns (x², x·u
  too) made every fit worse.
* Row weights exp(−x̃ᵀQx̃/1.2²), in the cost's metric (``weight_metric='Q'``):
  the Euclidean ‖x̃‖ is dominated by the rates, in which the plant is nearly
  linear, and discarded the data of fast episodes (seeds 100–111: 8/12 against
  7/12, and the stuck seeds learn again).
* P at 10× real time (``p_speed``; 20×: 30/36), and 5 s of P-time at the current state
  when the first model appears and at each episode start (``p_warm_time``; 2 s: 30/36;
  none at later episodes: 25/36), chosen with the continuous law's P-ODE
  (docs/notes/2026-12-16-bounded-step.md, docs/notes/2026-12-16-double-pendulum-wide.md).
  Under the sampled-data law they are 10 Riccati iterations per control update and a warm
  start of 500 (``p_warm_step``, ``p_max_substeps`` and ``p_substeps`` are then unused).
* The sampled-data law (``law='sampled'``, :mod:`solcasadi.sampled`): P and the law are
  those of the model's zero-order hold over the 10 ms control interval.  At ±0.2 rad on
  seeds 600–719 it regulated 97/120 within 5 episodes against 90/120 for the continuous law;
  with the true linearisation frozen as the model it regulates 53/60 of the ±0.3 rad starts
  of seeds 20–79 in one episode, as LQR does (the continuous law: 13/20 on seeds 0–19).
  The generated C implements it; its control update costs 1.19 M instructions on a
  Cortex-M4F and its warm start 4.0 M (docs/embedded.md).

Measured at 95ef9d2 (within 5 episodes unless said; LQR in brackets): on seeds 0–19, 20/20
within 10 episodes (7 in the first, none needs more than 3; median J_SOL/J_LQR 1.42); from
±0.1 rad on seeds 0–99 and 200–299, 200/200; on the fresh seeds 720–959, 196/240 from
±0.2 rad (240) and 134/240 from ±0.3 (211); with solcasadi 0.6.0 (the same double
pendulum), 96/120 from ±0.2 rad on 1080–1199 (120) and 60/120 from ±0.3 rad on 1280–1399
(104), on 1400–1519 90/120 from ±0.2 rad (120) and 52/120 from ±0.3 rad (104), and on
1520–1639 93/120 from ±0.2 rad (120) and 64/120 from ±0.3 rad (104)
(``solcasadi sweep double_pendulum --seeds 20``;
the wider ranges with tools/tuning/double_pendulum_sweep.py).  The float C regulates the
same 20/20 as Python with the same episode counts (tools/c_sweep.py).
Earlier measurements and the tuning records:
docs/notes/2026-12-16-double-pendulum-tuning.md,
docs/notes/2026-12-16-embedded-memory.md, docs/notes/2026-12-16-double-pendulum-wide.md
and docs/notes/2026-12-18-sampled-law-in-c.md.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from .. import bases as B
from ..controller import SOLSettings
from ..lqr import linearize
from .base import System

M_CART, M1, M2 = 6.0, 3.0, 1.0
L1, L2 = 1.0, 2.0
D1, D2, D3 = 10.0, 1.0, 0.5
G = 9.8

#: The default tuning of the online loop (fixed for the system, never per seed).
SETTINGS = SOLSettings(h=0.001, control_every=10, threshold=0.05, capacity=5000, min_samples=200,
                       derivative="midpoint", explore_amplitude=20.0, explore_time=1.0,
                       p_substeps=2, p_speed=10.0, p_warm_time=5.0, p_warm_step=2.5,
                       model_class="odd", weight_sigma=1.2, weight_metric="Q",
                       explore_episodes=True, ridge=3e-4, decay_samples=5000, law="sampled")


def mass_matrix(y):
    """M(y) of the paper, y = [q, θ₁, θ₂] (CasADi)."""
    _, t1, t2 = y[0], y[1], y[2]
    c1, c2, c12 = ca.cos(t1), ca.cos(t2), ca.cos(t1 - t2)
    return ca.vertcat(
        ca.horzcat(M_CART + M1 + M2, L1 * (M1 + M2) * c1, M2 * L2 * c2),
        ca.horzcat(L1 * (M1 + M2) * c1, L1 ** 2 * (M1 + M2), L1 * L2 * M2 * c12),
        ca.horzcat(M2 * L2 * c2, L1 * L2 * M2 * c12, L2 ** 2 * M2),
    )


def forces(y, yd, u):
    """f(y, ẏ) of the paper, with the damping on the angular velocities (CasADi)."""
    _, t1, t2 = y[0], y[1], y[2]
    qd, t1d, t2d = yd[0], yd[1], yd[2]
    s1, s2, s12 = ca.sin(t1), ca.sin(t2), ca.sin(t1 - t2)
    return ca.vertcat(
        L1 * (M1 + M2) * t1d ** 2 * s1 + M2 * L2 * t2d ** 2 * s2 - D1 * qd + u,
        -L1 * L2 * M2 * t2d ** 2 * s12 + G * (M1 + M2) * L1 * s1 - D2 * t1d,
        L1 * L2 * M2 * t1d ** 2 * s12 + G * L2 * M2 * s2 - D3 * t2d,
    )


def dynamics(x, u):
    """ẋ = [ẏ; M(y)⁻¹ f(y, ẏ)], the paper's eq. (double_pend)."""
    y, yd = x[0:3], x[3:6]
    return ca.vertcat(yd, ca.solve(mass_matrix(y), forces(y, yd, u[0])))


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
        reset_P=True, notes=__doc__, invariant_states=(0,),
        state_names=(r"$q$", r"$\theta_1$", r"$\theta_2$", r"$\dot q$", r"$\dot\theta_1$",
                     r"$\dot\theta_2$"), state_units=("m", "rad", "rad", "m/s", "rad/s", "rad/s"),
        input_names=("force",), input_units=("N",),
    )
