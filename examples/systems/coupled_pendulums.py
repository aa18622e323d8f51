"""k inverted pendulums side by side, neighbours coupled by torsion springs: a plant family of any size.

State [θ₁ … θ_k, ω₁ … ω_k] (n = 2k, θ = 0 upright), one torque per pendulum (m = k)::

    θ̇_i = ω_i,   ω̇_i = a sin θ_i − c (2θ_i − θ_{i−1} − θ_{i+1}) − d ω_i + b u_i

with the chain's ends free (θ₀ = θ₁, θ_{k+1} = θ_k), a = g/l = 9.8/s² (an unstable mode
of 3.1/s per pendulum), c = 2/s², d = 1/s and b = 10.  Bases Φ = {1, x, every quadratic
monomial}, p = 1 + n + n(n+1)/2, and no settings: the suggested ones.  The sizes of
``solcasadi bench --scale``::

    n   2   4   6   8   10   12   14   16
    p   6  15  28  45   66   91  120  153

``system`` is the n = 6 chain (p = 28); ``chain(n)`` any even n, and ``n2`` … ``n16``
name the sizes above for the command line::

    solcasadi sweep examples/systems/coupled_pendulums.py:system --seeds 10
    solcasadi codegen examples/systems/coupled_pendulums.py:n12 --out build/n12
"""

import casadi as ca
import numpy as np

from solcasadi import bases as B
from solcasadi.systems import System

A_GRAVITY, C_SPRING, D_FRICTION, B_GAIN = 9.8, 2.0, 1.0, 10.0


def chain(n: int = 6) -> System:
    """The chain of n/2 pendulums (n even, 2 ≤ n)."""
    if n < 2 or n % 2:
        raise ValueError(f"n must be an even number >= 2, got {n!r}")
    k = n // 2

    def dynamics(x, u):
        th, om = x[:k], x[k:]
        rows = []
        for i in range(k):
            left = th[i - 1] if i > 0 else th[i]
            right = th[i + 1] if i < k - 1 else th[i]
            rows.append(A_GRAVITY * ca.sin(th[i]) - C_SPRING * (2 * th[i] - left - right)
                        - D_FRICTION * om[i] + B_GAIN * u[i])
        return ca.vertcat(om, *rows)

    def make_bases():
        return B.constant(n) + B.linear(n) + B.power(n, 2) + B.cross(n, 2)

    q = np.r_[np.full(k, 10.0), np.ones(k)]
    return System(
        name=f"coupled_pendulums_n{n}", n=n, m=k, dynamics=dynamics, make_bases=make_bases,
        Q=np.diag(q), R=np.ones(k), gamma=0.1, x_ref=np.zeros(n),
        initial_low=np.r_[np.full(k, -0.1), np.zeros(k)], initial_high=np.r_[np.full(k, 0.1), np.zeros(k)],
        domain_low=np.r_[np.full(k, -1.0), np.full(k, -10.0)], domain_high=np.r_[np.full(k, 1.0), np.full(k, 10.0)],
        tolerance=0.05, duration=10.0,
    )


def n2():
    return chain(2)


def n4():
    return chain(4)


def n6():
    return chain(6)


def n8():
    return chain(8)


def n10():
    return chain(10)


def n12():
    return chain(12)


def n14():
    return chain(14)


def n16():
    return chain(16)


system = n6
