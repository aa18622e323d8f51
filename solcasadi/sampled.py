"""The sampled-data form of SOL: the P update and the law of the zero-order-hold model.

The continuous-time form (:mod:`solcasadi.pupdate`) integrates the P-ODE
over a control interval and applies u = −R⁻¹g'PΦ, held by a zero-order hold
for T = ``control_every``·h.  When T is not small against the closed loop's
time constants (MuJoCo's envs step every 20–50 ms) the held input is not the
input the continuous design assumed.  ``SOLSettings(law='sampled')`` designs
for the hold instead.

Derivation.  Over one interval the state x and the model Ξ are held (as for the P-ODE),
and the lifted model is linear in (Φ, u)::

    Φ̇ = G ẋ = G (W Φ + Σ_j W_j Φ u_j) ≈ A₀ Φ + g u,   A₀ = G W,  g_j = G W_j Φ,

G = ∂Φ/∂x, all at the held x.  The cost is the continuous one, discounted,
∫ e^{−γt} (Φ'Q̄Φ + u'Ru) dt.  With z = e^{−γt/2} (Φ, u) and u held (u̇ = 0)::

    ż = F z,   F = [[A, g], [0, −(γ/2) I]],   A = A₀ − (γ/2) I,

and the cost is ∫ z' blkdiag(Q̄, R) z dt.  Over one hold interval T that is
an exact discrete problem (zero-order hold, Van Loan 1978)::

    exp(F T) = [[A_d, B_d], [0, e^{−γT/2} I]],
    [[Q̄_d, M_d], [M_d', R_d]] = ∫₀ᵀ exp(F't) blkdiag(Q̄, R) exp(F t) dt,

the integral read from one block exponential,
exp([[−F', blkdiag(Q̄, R)], [0, F]] T) = [[·, E₁₂], [0, E₂₂]] with the
integral = E₂₂'E₁₂.  The cross weight M_d is what the held input costs
while Φ moves within the interval; the simple weights Q̄T, RT (no M_d) are
its first-order terms.  The discount is inside A_d, B_d (the factor
e^{−γT/2} of a step, e^{−γT} on the cost).

P then follows the discrete Riccati difference equation of that problem
(one iteration per T of P-time)::

    K(P) = (R_d + B_d'PB_d)⁻¹ (B_d'PA_d + M_d'),
    P ← Q̄_d + A_d'PA_d − (A_d'PB_d + M_d) K(P),

whose fixed point is the solution of the discrete ARE (scipy's
``solve_discrete_are`` with ``s=M_d``), and the law is the discrete LQR
gain at the updated P::

    u = −K(P) Φ(x).

For a linear plant with bases {x} (Φ = x, G = I) that is python-control's
``dlqr`` of the plant discretised by ``c2d`` with its ZOH cost.

``p_speed`` is the number of iterations per control interval (dt/T, the
P-time of an interval over T; a fraction accumulates: 0.5 iterates every
other interval), and a warm start of ``p_warm_time`` iterates
round(p_warm_time/T) times.

The exponentials are computed by :func:`scipy.linalg.expm` on the numpy
values of A and g (Python only: the generated C does not implement this
law, and :func:`solcasadi.codegen.render` refuses ``law='sampled'``).
An update whose result fails :func:`solcasadi.pupdate.plausible` (non-finite,
past ``p_limit``, a negative diagonal entry), or whose R_d + B_d'PB_d is
singular, resets P to P₀ as the continuous update does.
"""

from __future__ import annotations

import numpy as np
from scipy.linalg import expm
from threadpoolctl import ThreadpoolController

from .fastcall import FastFunction
from .pupdate import plausible

__all__ = ["SampledUpdate", "zoh_problem", "riccati_step", "sampled_gain"]

_THREADS = None


def _threads() -> ThreadpoolController:
    """The process's threadpool controller, made once (its inspection of the loaded libraries
    takes milliseconds: the controller makes it at construction, not in its first update)."""
    global _THREADS
    if _THREADS is None:
        _THREADS = ThreadpoolController()
    return _THREADS


def _one_blas_thread():
    """A context with BLAS on one thread: on matrices this small (28 × 28 for p = 13) OpenBLAS's
    threads cost 8 ms of CPU per expm on a loaded machine, against 0.03 ms on one thread."""
    return _threads().limit(limits=1, user_api="blas")


def zoh_problem(A0, g, Qbar, R, gamma: float, T: float):
    """The discounted ZOH discretisation over T of Φ̇ = A₀Φ + g u with cost Φ'Q̄Φ + u'Ru.

    Parameters
    ----------
    A0 : ndarray, shape (p, p)
        G W, without the discount.
    g : ndarray, shape (p, m)
    Qbar : ndarray, shape (p, p)
    R : ndarray, shape (m, m)
    gamma : float
        Discount rate γ ≥ 0 of the continuous cost.
    T : float
        Hold interval (s).

    Returns
    -------
    Ad, Bd, Qd, Rd, Md : ndarray
        The transition, the input matrix, the state, input and cross weights
        (module docstring).
    """
    p, m = g.shape
    F = np.zeros((p + m, p + m))
    F[:p, :p] = A0 - 0.5 * gamma * np.eye(p)
    F[:p, p:] = g
    F[p:, p:] = -0.5 * gamma * np.eye(m)
    Wc = np.zeros((p + m, p + m))
    Wc[:p, :p], Wc[p:, p:] = Qbar, R
    q = p + m
    H = np.zeros((2 * q, 2 * q))
    H[:q, :q], H[:q, q:], H[q:, q:] = -F.T, Wc, F
    E = expm(H * T)
    Ez = E[q:, q:]                                   # exp(F T)
    Wd = Ez.T @ E[:q, q:]
    Wd = 0.5 * (Wd + Wd.T)
    return Ez[:p, :p], Ez[:p, p:], Wd[:p, :p], Wd[p:, p:], Wd[:p, p:]


def sampled_gain(P, Ad, Bd, Rd, Md):
    """K(P) = (R_d + B_d'PB_d)⁻¹ (B_d'PA_d + M_d'), shape (m, p)."""
    PB = P @ Bd
    return np.linalg.solve(Rd + Bd.T @ PB, PB.T @ Ad + Md.T)


def riccati_step(P, Ad, Bd, Qd, Rd, Md):
    """One step of the discrete Riccati difference equation: Q̄_d + A_d'PA_d − (A_d'PB_d + M_d)K(P)."""
    K = sampled_gain(P, Ad, Bd, Rd, Md)
    Pn = Qd + Ad.T @ P @ Ad - (Ad.T @ P @ Bd + Md) @ K
    return 0.5 * (Pn + Pn.T)


class SampledUpdate:
    """The P update and the law of ``SOLSettings(law='sampled')`` (module docstring).

    Same calls as :class:`solcasadi.pupdate.PUpdate` (``advance``,
    ``warm_start``), plus :meth:`control`, the law at a given P.

    Parameters
    ----------
    problem : SOLProblem
    T : float
        Hold interval, ``control_every`` · h.
    limit : float
        ``p_limit`` of the plausibility test.
    P0 : ndarray, shape (p, p)
        The P a failed update resets to.
    native : bool
        Compile the CasADi terms (G, W, g, Φ) to native code.
    """

    def __init__(self, problem, T: float, limit: float = 1e8, P0=None, native: bool = False):
        self.problem, self.T, self.limit = problem, float(T), float(limit)
        self.P0 = np.zeros((problem.p, problem.p)) if P0 is None else np.asarray(P0, float)
        self._terms = FastFunction(problem.terms, native)
        # the first call of scipy's expm and of the thread limit set things up (~1 ms): done here,
        # so that no update pays for it
        with _one_blas_thread():
            Ad, Bd, Qd, Rd, Md = zoh_problem(np.zeros((problem.p, problem.p)), np.zeros((problem.p, problem.m)),
                                             problem.Qbar, problem.R, problem.gamma, self.T)
            riccati_step(self.P0, Ad, Bd, Qd, Rd, Md)
        self._credit = 0.0          # fractional iterations carried to the next interval
        self.last_work = 0          # Riccati iterations of the last update
        self.last_reset = False

    def matrices(self, xt, Xi):
        """(A_d, B_d, Q̄_d, R_d, M_d, Φ) at the held (x − x_ref, Ξ)."""
        pr = self.problem
        G, W, g, phi = (np.array(a, dtype=float) for a in self._terms(xt, Xi))
        return (*zoh_problem(G @ W, g.reshape(pr.p, pr.m), pr.Qbar, pr.R, pr.gamma, self.T), phi.ravel())

    def control(self, xt, P, Xi) -> np.ndarray:
        """u = −K(P)Φ(x), unsaturated."""
        with _one_blas_thread():
            Ad, Bd, _, Rd, Md, phi = self.matrices(xt, Xi)
            return -sampled_gain(P, Ad, Bd, Rd, Md) @ phi

    def _iterate(self, xt, P, Xi, k, stats):
        with _one_blas_thread():
            return self._iterate_here(xt, P, Xi, k, stats)

    def _iterate_here(self, xt, P, Xi, k, stats):
        self.last_reset = False
        self.last_work = k
        Ad, Bd, Qd, Rd, Md, phi = self.matrices(xt, Xi)
        try:
            with np.errstate(all="ignore"):
                for _ in range(k):
                    P = riccati_step(P, Ad, Bd, Qd, Rd, Md)
                u = -sampled_gain(P, Ad, Bd, Rd, Md) @ phi
        except np.linalg.LinAlgError:
            P = np.full_like(P, np.nan)
        if not (plausible(P, self.limit) and np.isfinite(u).all()):
            if stats is not None:
                stats.p_resets += 1
            self.last_reset = True
            P = self.P0.copy()
            u = -sampled_gain(P, Ad, Bd, Rd, Md) @ phi
        return P, u, float(phi @ P @ phi)

    def advance(self, xt, P, Xi, dt, rho=None, stats=None):
        """dt/T Riccati iterations at the held (x, Ξ): returns (P_next, u, V, None).

        The fraction of dt/T carries over to the next call; ``rho`` is unused
        (the discrete update has no stiffness bound).
        """
        self._credit += dt / self.T
        k = int(np.floor(self._credit + 1e-9))
        self._credit -= k
        P, u, V = self._iterate(xt, P, Xi, k, stats)
        return P, u, V, None

    def warm_start(self, xt, P, Xi, total: float, step: float = None, stats=None):
        """round(total/T) iterations (at least one) at (x, Ξ): returns (P, None, stopped)."""
        k = max(1, int(round(total / self.T)))
        P, _, _ = self._iterate(xt, P, Xi, k, stats)
        return P, None, self.last_reset
