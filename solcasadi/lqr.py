"""The LQR baseline: python-control's ``lqr`` on the CasADi linearisation at x_ref.

For a discount γ > 0 the discounted cost ∫e^{−γt}(x'Qx + u'Ru)dt is the
undiscounted one of the system with A − (γ/2) I, so the gain is designed on
that shifted A.  The gain is applied to the true nonlinear plant.
"""

from __future__ import annotations

import casadi as ca
import control
import numpy as np

__all__ = ["linearize", "lqr_gain", "LQRController"]


def linearize(f: ca.Function, x_ref, u_ref=None) -> tuple[np.ndarray, np.ndarray]:
    """(A, B) = (∂f/∂x, ∂f/∂u) at (x_ref, u_ref), by ``casadi.jacobian``."""
    n, m = f.size1_in(0), f.size1_in(1)
    x, u = ca.SX.sym("x", n), ca.SX.sym("u", m)
    fx = f(x, u)
    jac = ca.Function("linearization", [x, u], [ca.jacobian(fx, x), ca.jacobian(fx, u)])
    u_ref = np.zeros(m) if u_ref is None else u_ref
    A, B = jac(np.asarray(x_ref, float), u_ref)
    return A.full(), B.full()


def lqr_gain(A, B, Q, R, gamma: float = 0.0) -> np.ndarray:
    """K of u = −K(x − x_ref) from ``control.lqr`` on (A − γ/2 I, B, Q, R)."""
    A = np.asarray(A, float)
    K, _, _ = control.lqr(A - 0.5 * gamma * np.eye(A.shape[0]), B, Q, R)
    return np.asarray(K)


class LQRController:
    """u = −K(x − x_ref), saturated to [u_min, u_max]; same ``step(x) -> u`` API as SOLController."""

    def __init__(self, K, x_ref, u_min=None, u_max=None):
        self.K = np.atleast_2d(np.asarray(K, float))
        self.x_ref = np.asarray(x_ref, float)
        m = self.K.shape[0]
        self.u_min = np.full(m, -np.inf) if u_min is None else np.asarray(u_min, float)
        self.u_max = np.full(m, np.inf) if u_max is None else np.asarray(u_max, float)

    def step(self, x, xdot=None) -> np.ndarray:
        u = -self.K @ (np.asarray(x, float) - self.x_ref)
        return np.clip(u, self.u_min, self.u_max)
