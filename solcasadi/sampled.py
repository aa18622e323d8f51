"""The sampled-data form of SOL: the P update and the law of the zero-order-hold model.

The continuous-time form (:mod:`solcasadi.pupdate`) integrates the P-ODE
over a control interval and applies u = −R⁻¹g'PΦ, held by a zero-order hold
for T = ``control_every``·h.  When T is not small against the closed loop's
time constants (MuJoCo's envs step every 20–50 ms) the held input is not the
input the continuous design assumed.  ``SOLSettings(p_update=SampledData())``
designs for the hold instead.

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

``SampledData.speed`` is the number of iterations per control interval (dt/T, the
P-time of an interval over T; a fraction accumulates: 0.5 iterates every
other interval), and a warm start of ``warm_time`` iterates
round(warm_time/T) times.

Computation.  Eliminating the cross weight (Ã = A_d − B_d R_d⁻¹M_d',
Q̃ = Q̄_d − M_d R_d⁻¹M_d' ⪰ 0, N = B_d R_d⁻¹B_d' ⪰ 0) writes one iteration
as the Riccati map of :func:`solcasadi.pupdate.apply_map`::

    P ← Q̃ + Ã'P(I + NP)⁻¹Ã,

so k iterations are the k-th power of the triple (Ã, N, Q̃).  An update takes
its k iterations one by one while k ≤ :data:`STEPWISE_MAX` (each a few p × p
products and an m × m solve); more (a warm start) go by k's binary digits,
with the doubling step of the structure-preserving doubling algorithm
(:func:`solcasadi.pupdate.double_map`): log₂k doublings and one application
per set bit, each with a p × p solve.  A 5 s warm start at T = 10 ms (500
iterations) costs 8 doublings and 6 applications instead of 500 steps.

The ZOH matrices come from the [7/7] Padé approximant
(:func:`solcasadi.pupdate.pade_exp`) of the 2(p+m) × 2(p+m) Van Loan matrix
over τ = T/2ˢ, of which only the right block column [E₁₂; E₂₂] is solved for;
its cost block is first scaled by a power of two c (exact in floating point) so
that Q̄, R alone do not raise s.  That gives Φ(τ) = exp(Fτ) and the integral
W(τ) = E₂₂'E₁₂, and s doublings Φ(2τ) = Φ(τ)², W(2τ) = W(τ) + Φ(τ)'W(τ)Φ(τ)
(the squaring of the Van Loan exponential, on (p+m) × (p+m) blocks) reach T.
All of it is CasADi MX (:func:`sampled_functions`), which generates plain C:
the controller and the generated C (``SampledData``) call the same functions.
:func:`zoh_problem` (scipy's ``expm``) and :func:`riccati_step` are the
reference forms the tests hold these functions to.

An update whose result fails :func:`solcasadi.pupdate.plausible` (non-finite,
past :data:`solcasadi.pupdate.P_LIMIT`, a negative diagonal entry), or whose u is not finite,
resets P to P₀ as the continuous update does.
"""

from __future__ import annotations

import math

import casadi as ca
import numpy as np
from scipy.linalg import expm

from .fastcall import FastFunction
from .pupdate import (_LINSOL, MAX_DOUBLINGS, PADE_THETA, apply_map, double_map, pade_exp, plausible,
                      scaling_exponent)

__all__ = ["SampledUpdate", "sampled_functions", "law_function", "SAMPLED_FUNCTIONS", "power_bits",
           "zoh_problem", "riccati_step", "sampled_gain"]

#: The CasADi functions of the sampled-data law, in the generated C's file order.
SAMPLED_FUNCTIONS = ("sd_base", "sd_square", "sd_triple", "sd_step", "sd_double", "sd_apply", "sd_law")
#: Up to this many iterations an update takes them one by one (sd_step: no p × p solve); more, as the
#: binary powers of the triple (a warm start).  See :meth:`SampledUpdate.iterate`.
STEPWISE_MAX = 16


def power_bits(k: int):
    """The binary digits of k ≥ 0, lowest first (the doublings and applications of a k-th power)."""
    return [int(b) for b in reversed(format(int(k), "b"))] if k > 0 else []


def sampled_functions(problem, T: float, prefix: str = "") -> dict[str, ca.Function]:
    """The CasADi functions (MX, each generating plain C) of the sampled-data law over the hold T.

    ``sd_base(x, Xi) -> (E, W, s)``: over τ = T/2ˢ, E = Φ = exp(F τ) and
    W = ∫₀^τ exp(F't) blkdiag(Q̄, R) exp(F t) dt, read from the right block column of the
    [7/7] Padé approximant of the Van Loan matrix [[−F', blkdiag(Q̄, R)], [0, F]] τ, whose
    cost block is scaled by a power of two while it is formed (module docstring), and s
    the number of squarings;
    ``sd_square(E, W) -> (E2, W2)``: with E = Φ, the same over 2τ: Φ² and W + Φ'WΦ;
    ``sd_triple(E, W) -> (Phi, N, Q, L)``: from E = Φ and W over T, the triple (Ã, N, Q̃) of one Riccati
    iteration and L = (A_d, B_d, Q̄_d, R_d, M_d) stacked column-major;
    ``sd_step(P, L) -> P_next``: one Riccati iteration (:func:`riccati_step`);
    ``sd_double(Phi, N, Q) -> (Phi2, N2, Q2)``: the triple of twice the iterations;
    ``sd_apply(P, Phi, N, Q) -> P_next``: the triple's map at P;
    ``sd_law(x, P, L) -> (u, V)``: u = −K(P)Φ(x) and V = Φ'PΦ.
    Names are ``prefix + name``.
    """
    n, p, m, K = problem.n, problem.p, problem.m, problem.K
    q = p + m
    T = float(T)
    x, Xi = ca.MX.sym("x", n), ca.MX.sym("Xi", n, K)
    G, W, g, _ = problem.terms(x, Xi)
    hg = 0.5 * problem.gamma
    F = ca.vertcat(ca.horzcat(ca.mtimes(G, W) - hg * ca.MX.eye(p), g),
                   ca.horzcat(ca.MX(m, p), -hg * ca.MX.eye(m))) * T
    Wc = np.zeros((q, q))
    Wc[:p, :p], Wc[p:, p:] = problem.Qbar, problem.R
    Wc *= T
    # c = 2^k ≥ 1 brings ‖Wc T‖₁/c down to at most max(‖F T‖₁, θ/2): the cost weights alone then do not
    # add squarings (exp(D H D⁻¹) = D exp(H) D⁻¹ with D = diag(I, I/c): E₁₂ is scaled back by c)
    nW = float(np.abs(Wc).sum(axis=0).max())
    nF = ca.mmax(ca.sum1(ca.fabs(F)))
    ratio = nW / ca.fmax(nF, 0.5 * PADE_THETA)
    c = ca.if_else(ratio > 1, 2 ** ca.ceil(ca.log(ratio) / math.log(2.0)), 1.0)
    H = ca.vertcat(ca.horzcat(-F.T, ca.DM(Wc) / c), ca.horzcat(ca.MX(q, q), F))
    s = scaling_exponent(H)
    Er = pade_exp(H * 2 ** (-s), columns=slice(q, 2 * q))     # [E₁₂; E₂₂]: exp(−F'τ) is not needed
    Ez = Er[q:, :]
    Wd = ca.mtimes(Ez.T, Er[:q, :]) * c
    base = ca.Function(prefix + "sd_base", [x, Xi], [Ez, 0.5 * (Wd + Wd.T), s], ["x", "Xi"], ["E", "W", "s"])

    Fm, Wm = ca.MX.sym("E", q, q), ca.MX.sym("W", q, q)
    W2 = Wm + ca.mtimes(ca.mtimes(Fm.T, Wm), Fm)
    square = ca.Function(prefix + "sd_square", [Fm, Wm], [ca.mtimes(Fm, Fm), 0.5 * (W2 + W2.T)],
                         ["E", "W"], ["E2", "W2"])

    Ad, Bd, Qd, Md, Rd = Fm[:p, :p], Fm[:p, p:], Wm[:p, :p], Wm[:p, p:], Wm[p:, p:]
    RiM = ca.solve(Rd, ca.horzcat(Md.T, Bd.T), _LINSOL)        # R_d⁻¹ [M_d', B_d']
    Phi = Ad - ca.mtimes(Bd, RiM[:, :p])
    Nt = ca.mtimes(Bd, RiM[:, p:])
    Qt = Qd - ca.mtimes(Md, RiM[:, :p])
    L = ca.vertcat(ca.vec(Ad), ca.vec(Bd), ca.vec(Qd), ca.vec(Rd), ca.vec(Md))
    triple = ca.Function(prefix + "sd_triple", [Fm, Wm], [Phi, 0.5 * (Nt + Nt.T), 0.5 * (Qt + Qt.T), L],
                         ["E", "W"], ["Phi", "N", "Q", "L"])

    Pm, Nm, Qm, Phm = (ca.MX.sym(k, p, p) for k in ("P", "N", "Q", "Phi"))
    Lm = ca.MX.sym("L", L.size1())
    Ad_, Bd_, Qd_, Rd_, Md_ = _unpack(Lm, p, m)
    PB = ca.mtimes(Pm, Bd_)
    Kg = ca.solve(Rd_ + ca.mtimes(Bd_.T, PB), ca.mtimes(PB.T, Ad_) + Md_.T, _LINSOL)      # K(P), m x p
    Pn = Qd_ + ca.mtimes(Ad_.T, ca.mtimes(Pm, Ad_)) - ca.mtimes(ca.mtimes(Ad_.T, PB) + Md_, Kg)
    step = ca.Function(prefix + "sd_step", [Pm, Lm], [0.5 * (Pn + Pn.T)], ["P", "L"], ["P_next"])
    dbl = ca.Function(prefix + "sd_double", [Phm, Nm, Qm], list(double_map(Phm, Nm, Qm)),
                      ["Phi", "N", "Q"], ["Phi2", "N2", "Q2"])
    apply = ca.Function(prefix + "sd_apply", [Pm, Phm, Nm, Qm], [apply_map(Phm, Nm, Qm, Pm)],
                        ["P", "Phi", "N", "Q"], ["P_next"])
    phi = problem.phi(x)
    law = ca.Function(prefix + "sd_law", [x, Pm, Lm], [-ca.mtimes(Kg, phi), ca.dot(phi, ca.mtimes(Pm, phi))],
                      ["x", "P", "L"], ["u", "V"])
    return {"sd_base": base, "sd_square": square, "sd_triple": triple, "sd_step": step, "sd_double": dbl,
            "sd_apply": apply, "sd_law": law}


def law_function(problem, T: float, P, Xi, name: str = "sd_control") -> ca.Function:
    """The sampled-data law at a frozen P and Ξ as one CasADi function (MX): x − x_ref -> u, unsaturated.

    The composition of :func:`sampled_functions`' ``sd_base``, as many ``sd_square`` as
    ``sd_base`` asks for (a short-circuiting ``if_else`` per possible squaring, up to
    :data:`solcasadi.pupdate.MAX_DOUBLINGS`), ``sd_triple`` and ``sd_law``: what
    :meth:`SampledUpdate.control` computes, in one function that can be differentiated,
    embedded in other CasADi expressions, or generated as C.
    """
    fs = sampled_functions(problem, T)
    x = ca.MX.sym("x", problem.n)
    Pd, Xid = ca.DM(np.asarray(P, float)), ca.DM(np.asarray(Xi, float))
    E, W, s = fs["sd_base"](x, Xid)
    for i in range(MAX_DOUBLINGS):
        E2, W2 = fs["sd_square"](E, W)
        E, W = ca.if_else(s > i, E2, E, True), ca.if_else(s > i, W2, W, True)
    L = fs["sd_triple"](E, W)[3]
    u = fs["sd_law"](x, Pd, L)[0]
    return ca.Function(name, [x], [u], ["x"], ["u"])


def _unpack(L, p: int, m: int):
    """(A_d, B_d, Q̄_d, R_d, M_d) from the stacked L of ``sd_triple`` (MX or numpy, column-major)."""
    shapes = ((p, p), (p, m), (p, p), (m, m), (p, m))
    out, k = [], 0
    for r, c in shapes:
        blk = L[k:k + r * c]
        out.append(ca.reshape(blk, r, c) if isinstance(L, ca.MX) else np.reshape(blk, (r, c), order="F"))
        k += r * c
    return out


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
    """The P update and the law of ``SOLSettings(p_update=SampledData())`` (module docstring).

    Same calls as :class:`solcasadi.pupdate.PUpdate` (``advance``,
    ``warm_start``), plus :meth:`control`, the law at a given P.

    Parameters
    ----------
    problem : SOLProblem
    T : float
        Hold interval, ``control_every`` · h.
    P0 : ndarray, shape (p, p)
        The P a failed update resets to.
    native : bool
        Compile the CasADi functions to native code.

    Attributes
    ----------
    last_work : int
        Riccati iterations of the last update.
    last_reset : bool
        Whether the last update reset P to P₀.
    """

    def __init__(self, problem, T: float, P0=None, native: bool = False):
        self.problem, self.T = problem, float(T)
        self.P0 = np.zeros((problem.p, problem.p)) if P0 is None else np.asarray(P0, float)
        fs = sampled_functions(problem, self.T)
        self._f = {k: FastFunction(fs[k], native) for k in SAMPLED_FUNCTIONS}
        self._credit = 0.0          # fractional iterations carried to the next interval
        self.last_work = 0
        self.last_reset = False

    def _zoh(self, xt, Xi):
        """The triple (Ã, N, Q̃) and the stacked L at the held (x − x_ref, Ξ)."""
        f = self._f
        Phi, W, s = f["sd_base"](xt, Xi)
        Phi, W, k = Phi.copy(), W.copy(), int(s[0, 0]) if np.isfinite(s[0, 0]) else 0
        for _ in range(k):
            Phi, W = (a.copy() for a in f["sd_square"](Phi, W))
        return tuple(a.copy() for a in f["sd_triple"](Phi, W))

    def matrices(self, xt, Xi):
        """(A_d, B_d, Q̄_d, R_d, M_d, Φ) at the held (x − x_ref, Ξ)."""
        L = self._zoh(xt, Xi)[3].ravel()
        pr = self.problem
        return (*_unpack(L, pr.p, pr.m), np.asarray(pr.phi(xt), float).ravel())

    def iterate(self, P, triple, L, k):
        """k Riccati iterations from P: one by one up to :data:`STEPWISE_MAX` (each a product of
        p × p matrices and an m × m solve), else as the k-th power of the triple by its binary
        digits (:func:`power_bits`: log₂k doublings, one application per set bit, each with a
        p × p solve)."""
        f = self._f
        if k <= STEPWISE_MAX:
            for _ in range(k):
                P = f["sd_step"](P, L)[0].copy()
            return P
        Phi, N, Q = triple
        bits = power_bits(k)
        for i, b in enumerate(bits):
            if b:
                P = f["sd_apply"](P, Phi, N, Q)[0].copy()
            if i + 1 < len(bits):
                Phi, N, Q = (a.copy() for a in f["sd_double"](Phi, N, Q))
        return P

    def _law(self, xt, P, L):
        u, V = self._f["sd_law"](xt, P, L)
        return u.ravel().copy(), float(V[0, 0])

    def control(self, xt, P, Xi) -> np.ndarray:
        """u = −K(P)Φ(x), unsaturated."""
        return self._law(xt, P, self._zoh(xt, Xi)[3])[0]

    def _iterate(self, xt, P, Xi, k, stats):
        self.last_reset = False
        self.last_work = k
        *triple, L = self._zoh(xt, Xi)
        P = self.iterate(np.asarray(P, float), triple, L, k)
        u, V = self._law(xt, P, L)
        if not (plausible(P) and np.isfinite(u).all()):
            if stats is not None:
                stats.p_resets += 1
            self.last_reset = True
            P = self.P0.copy()
            u, V = self._law(xt, P, L)
        return P, u, V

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

    def warm_start(self, xt, P, Xi, total: float, step: float = None, stats=None, progress=(0.0, 0), limit=None):
        """round(total/T) iterations (at least one) at (x, Ξ), at once (the doubling makes them one
        update's work): returns (P, None, stopped, None), the signature of :meth:`PUpdate.warm_start`."""
        k = max(1, int(round(total / self.T)))
        P, _, _ = self._iterate(xt, P, Xi, k, stats)
        return P, None, self.last_reset, None
