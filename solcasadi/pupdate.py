"""The P update: P over one control interval, by RK4 substeps or by the exact Riccati flow.

Over one control update the state x and the model Ξ are held, so P follows a
Riccati differential equation with constant coefficients (see
:mod:`solcasadi.problem`)::

    Ṗ = Q̄ + P A + A'P − P N P,   A = G W − (γ/2) I,   N = g R⁻¹ g',

G = ∂Φ/∂x, g_j = G W_j Φ.  Two ways of advancing it over dt are offered
(``SOLSettings.p_method``):

``'rk4'`` (the default)
    RK4 substeps of the P-ODE.  The number of substeps comes from the
    stiffness bound ρ of the previous update, 2‖D⁻¹A_c D‖∞ with A_c = A − N P
    and D a balancing of |A_c| (RK4 is stable for dt/n · ρ ≤ 2.5), doubled from
    ``p_substeps``.  With ``p_max_substeps`` (the default, 8) the doubling stops
    there; if that is not enough for dt, the update integrates only the P-time
    τ = n · 2.5/ρ those steps cover stably, and an implausible result
    (non-finite, max|P| above ``p_limit``, a negative diagonal entry) is redone
    once over τ/4 before P is reset to P₀: the cost of one update is at most
    2 · ``p_max_substeps`` RK4 steps whatever the stiffness, and a stiff
    interval integrates less P-time.  Without the bound (None) the substeps
    double up to 4096, an implausible result is redone with 4×, 16×, 64× the
    substeps, and the cost grows linearly with the stiffness.

``'exact'``
    The exact solution of the constant-coefficient equation.  With
    P = Y X⁻¹ (Radon's lemma), [X; Y] follows the linear Hamiltonian system

        d/dt [X; Y] = H [X; Y],   H = [[−A, N], [Q̄, A']],

    so over a step h, with E = exp(H h) in p × p blocks,
    P(h) = (E₂₁ + E₂₂ P₀)(E₁₁ + E₁₂ P₀)⁻¹ (Davison–Maki).  Written as a map
    of P₀ (E being symplectic, E₂₂ − E₂₁E₁₁⁻¹E₁₂ = E₁₁⁻ᵀ), that is

        P(h) = Q_h + Φ_h' P₀ (I + N_h P₀)⁻¹ Φ_h,
        Φ_h = E₁₁⁻¹,  N_h = E₁₁⁻¹E₁₂,  Q_h = E₂₁E₁₁⁻¹,

    and two such maps compose into one of the same form (the doubling step
    of the structure-preserving doubling algorithm)::

        Φ_2h = Φ_h (I + N_h Q_h)⁻¹ Φ_h
        N_2h = N_h + Φ_h (I + N_h Q_h)⁻¹ N_h Φ_h'
        Q_2h = Q_h + Φ_h' Q_h (I + N_h Q_h)⁻¹ Φ_h.

    The update balances H first (P̃ = cP has the Hamiltonian with blocks N/c
    and cQ̄; c = √(‖N‖₁/‖Q̄‖₁), since a large input gain alone makes ‖N‖ ≫ ‖Q̄‖),
    takes h₀ = dt / 2ˢ with s the smallest integer ≥ 0 for which
    ‖H̃ h₀‖₁ ≤ 0.95 (θ₇ of Higham's scaling and squaring), gets exp(H̃ h₀)
    from the [7/7] Padé approximant, scales the triple back and doubles s times.  The doubling
    never forms exp(H dt), whose blocks grow like e^{‖H‖ dt} and overflow on
    a stiff interval; Φ, N_h, Q_h stay bounded (N_h, Q_h ⪰ 0, so every
    matrix inverted is I plus a product of two positive semi-definite
    matrices: nonsingular).  The cost is one Padé step plus s doublings:
    it grows with log₂ of the stiffness, not linearly.  Since the flow is
    exact, there is nothing to retry; a result that still fails the
    plausibility test (P growing past ``p_limit`` on an uncontrollable
    unstable mode) resets P to P₀ as with RK4.

CasADi's ``expm`` needs the SLICOT plugin (absent from the casadi wheel) and
does not generate C, so the Padé approximant and the doubling are built from
CasADi MX products and ``solve(…, 'qr')``, which generate plain C: the
generated controller (``p_method='exact'``) calls the same functions.

:class:`PUpdate` holds the compiled functions and applies the policy;
:func:`exact_functions` gives the CasADi functions the code generator uses.
"""

from __future__ import annotations

import math

import casadi as ca
import numpy as np

from .exceptions import ParameterError
from .fastcall import FastFunction
from .settings import P_METHODS

__all__ = ["PUpdate", "plausible", "exact_functions", "hamiltonian", "pade_exp", "scaling_exponent",
           "double_map", "apply_map", "RK4_STABLE",
           "MAX_SUBSTEPS", "PADE_THETA", "MAX_DOUBLINGS", "WARM_UPDATES_FACTOR"]

#: The ways of advancing P (``SOLSettings.p_method``).
RK4_STABLE = 2.5        # |λ dt| inside RK4's stability region (real axis −2.79, imaginary ±2.83)
MAX_SUBSTEPS = 4096
_UNROLL_MAX = 16         # above this many substeps, loop a single-substep function
#: A warm start takes at most this many times its ceil(p_warm_time / p_warm_step) updates, to
#: make up the P-time that capped updates did not cover (the generated C has the same bound).
#: 2 keeps the double pendulum's warm-start step within its 10 ms control period on a 168 MHz
#: Cortex-M4F (8.5 ms; 4 took 16.3 ms for the same regulation rates on tuning seeds).
WARM_UPDATES_FACTOR = 2
#: The warm start has covered p_warm_time when it is within this relative distance of it
#: (float sums of the covered P-time stop there too).
WARM_COVERED_RTOL = 1e-6
#: ‖H h₀‖₁ bound of the [7/7] Padé approximant (Higham 2005, θ₇ for double precision).
PADE_THETA = 0.95
_PADE_M = 7
#: Doublings are capped here (‖H dt‖₁ ≤ 0.95 · 2⁶⁰): beyond, the model is not a model.
MAX_DOUBLINGS = 60
#: CasADi's linear solver of the exact update: of the plugins that generate C ('qr', 'ldl' for
#: symmetric matrices, 'lsqr' iterative), the sparse QR.
_LINSOL = "qr"


def plausible(P: np.ndarray, limit: float) -> bool:
    """Whether a P update can be trusted.

    From P₀ ⪰ 0 the forward P-ODE (a Riccati equation with Q̄ ⪰ 0) keeps P ⪰ 0,
    so a negative diagonal entry means RK4 overshot on a stiff step even when
    the result is finite and bounded (seen: 0 → 8000 → −1293 around P* = 2000).
    """
    if not np.isfinite(P).all():
        return False
    big = np.abs(P).max(initial=0.0)
    return big <= limit and np.diag(P).min(initial=0.0) >= -1e-9 * max(1.0, big)


# --- the exact flow as CasADi functions ----------------------------------------------------
def _pade_coefficients(m: int = _PADE_M) -> list[float]:
    """b_k of the [m/m] Padé approximant of exp: b_k = (2m−k)! m! / ((2m)! k! (m−k)!)."""
    f = math.factorial
    return [f(2 * m - k) * f(m) / (f(2 * m) * f(k) * f(m - k)) for k in range(m + 1)]


def scaling_exponent(M):
    """s of scaling and squaring (MX): the least integer in [0, :data:`MAX_DOUBLINGS`] with
    ‖M‖₁ / 2ˢ ≤ :data:`PADE_THETA` (a float holding an integer)."""
    norm = ca.mmax(ca.sum1(ca.fabs(M)))
    return ca.fmin(MAX_DOUBLINGS, ca.fmax(0, ca.ceil(ca.log(norm / PADE_THETA) / math.log(2.0))))


def pade_exp(M, columns=None):
    """exp(M) from the [7/7] Padé approximant (MX), accurate to double rounding for ‖M‖₁ ≤ :data:`PADE_THETA`.

    ``columns`` (a slice): only those columns of exp(M), by solving for them alone.
    """
    b = _pade_coefficients()
    I = ca.MX.eye(M.size1())
    M2 = ca.mtimes(M, M)
    M4 = ca.mtimes(M2, M2)
    M6 = ca.mtimes(M4, M2)
    U = ca.mtimes(M, b[7] * M6 + b[5] * M4 + b[3] * M2 + b[1] * I)
    V = b[6] * M6 + b[4] * M4 + b[2] * M2 + b[0] * I
    Y = V + U
    return ca.solve(V - U, Y if columns is None else Y[:, columns], _LINSOL)


def hamiltonian(problem, G, W, g):
    """H = [[−A, N], [Q̄, A']] (MX) from the per-update terms of :attr:`SOLProblem.terms`."""
    p = problem.p
    A = ca.mtimes(G, W) - problem.gamma / 2 * ca.MX.eye(p)
    N = ca.mtimes(g, ca.mtimes(ca.diag(ca.DM(1.0 / problem.r)), g.T))
    return ca.vertcat(ca.horzcat(-A, N), ca.horzcat(ca.DM(problem.Qbar), A.T))


def _sym(M):
    return 0.5 * (M + M.T)


def double_map(Phi, Nh, Qh):
    """The triple (Φ, N, Q) of the map P ↦ Q + Φ'P(I + NP)⁻¹Φ composed with itself (MX; module docstring)."""
    p = Phi.size1()
    I = ca.MX.eye(p)
    # one factorisation of I + N Q for Φ and N Φ' together; (I + N Q)⁻¹ N = N (I + Q N)⁻¹ (symmetric)
    Z = ca.solve(I + ca.mtimes(Nh, Qh), ca.horzcat(Phi, ca.mtimes(Nh, Phi.T)), _LINSOL)
    Z1, Z2 = Z[:, :p], Z[:, p:]
    return (ca.mtimes(Phi, Z1), _sym(Nh + ca.mtimes(Phi, Z2)), _sym(Qh + ca.mtimes(ca.mtimes(Phi.T, Qh), Z1)))


def apply_map(Phi, Nh, Qh, P):
    """The map of the triple (Φ, N, Q) at P: Q + Φ'P(I + NP)⁻¹Φ, symmetrised (MX)."""
    p = Phi.size1()
    Z = ca.solve(ca.MX.eye(p) + ca.mtimes(Nh, P), Phi, _LINSOL)
    return _sym(Qh + ca.mtimes(ca.mtimes(Phi.T, P), Z))


def exact_functions(problem, prefix: str = "") -> dict[str, ca.Function]:
    """The CasADi functions of the exact P update (MX; each generates plain C).

    ``p_exact_base(x, Xi, dt) -> (Phi, N, Q, s)``: the triple of the map over
    h₀ = dt/2ˢ (from the [7/7] Padé approximant of exp(H h₀)) and s, the number
    of doublings (a float holding an integer in [0, :data:`MAX_DOUBLINGS`]);
    ``p_double(Phi, N, Q) -> (Phi2, N2, Q2)``: the map over twice the step;
    ``p_exact_apply(x, P, Xi, Phi, N, Q) -> (P_next, u, V, rho)``: the map applied
    to P, with the control law, V and the stiffness bound at P_next (the
    outputs of ``sol_update``).
    Names are ``prefix + name``.
    """
    n, p, K = problem.n, problem.p, problem.K
    x, Xi, dt = ca.MX.sym("x", n), ca.MX.sym("Xi", n, K), ca.MX.sym("dt")
    G, W, g, phi = problem.terms(x, Xi)
    H = hamiltonian(problem, G, W, g) * dt
    # balance: with P = P̃/c the Hamiltonian of P̃ is D H D⁻¹, D = diag(I, cI), whose blocks are
    # N/c and cQ̄; c = √(‖N‖₁/‖Q̄‖₁) minimises the norm the scaling s depends on (a large input
    # gain makes ‖N‖ ≫ ‖Q̄‖ without any stiffness).  The triple is scaled back below.
    nN, nQ = ca.mmax(ca.sum1(ca.fabs(H[:p, p:]))), ca.mmax(ca.sum1(ca.fabs(H[p:, :p])))
    c = ca.if_else(ca.logic_and(nN > 0, nQ > 0), ca.sqrt(nN / (nQ + (nQ == 0))), 1.0)
    D, Di = ca.diagcat(ca.MX.eye(p), c * ca.MX.eye(p)), ca.diagcat(ca.MX.eye(p), ca.MX.eye(p) / c)
    H = ca.mtimes(ca.mtimes(D, H), Di)
    s = scaling_exponent(H)                                   # from ‖D H D⁻¹ dt‖₁
    E = pade_exp(H * 2 ** (-s))
    E11, E12, E21 = E[:p, :p], E[:p, p:], E[p:, :p]
    # Φ = E11⁻¹, N = E11⁻¹E12, Q = E21 E11⁻¹ = (E11⁻ᵀ E21')': one factorisation each side
    Z = ca.solve(E11, ca.horzcat(ca.MX.eye(p), E12), _LINSOL)
    Qh = ca.solve(E11.T, E21.T, _LINSOL).T
    # the map of P̃ = cP is (Φ, N/c, cQ) in terms of P's triple (Φ, N, Q)
    base = ca.Function(prefix + "p_exact_base", [x, Xi, dt], [Z[:, :p], _sym(Z[:, p:]) * c, _sym(Qh) / c, s],
                       ["x", "Xi", "dt"], ["Phi", "N", "Q", "s"])
    Phi, Nm, Qm = ca.MX.sym("Phi", p, p), ca.MX.sym("N", p, p), ca.MX.sym("Q", p, p)
    dbl = ca.Function(prefix + "p_double", [Phi, Nm, Qm], list(double_map(Phi, Nm, Qm)),
                      ["Phi", "N", "Q"], ["Phi2", "N2", "Q2"])
    P = ca.MX.sym("P", p, p)
    Pn = apply_map(Phi, Nm, Qm, P)
    V_ = ca.dot(phi, ca.mtimes(Pn, phi))
    apply = ca.Function(prefix + "p_exact_apply", [x, P, Xi, Phi, Nm, Qm],
                        [Pn, problem._control(Pn, g, phi), V_, problem._rho(Pn, G, W, g)],
                        ["x", "P", "Xi", "Phi", "N", "Q"], ["P_next", "u", "V", "rho"])
    return {"p_exact_base": base, "p_double": dbl, "p_exact_apply": apply}


# --- the policy ------------------------------------------------------------------------------
class PUpdate:
    """Advance P over one control interval by ``method``, with the recovery policy.

    Parameters
    ----------
    problem : SOLProblem
    method : {'rk4', 'exact'}
        See the module docstring.
    substeps : int
        RK4 substeps per update at least (``p_substeps``; unused by 'exact').
    limit : float
        ``p_limit`` of the plausibility test.
    P0 : ndarray, shape (p, p)
        The P a failed update resets to.
    native : bool
        Compile the functions to native code (see :class:`~solcasadi.fastcall.FastFunction`).
    max_substeps : int, optional
        ``p_max_substeps``: the most RK4 substeps of one update (None: no bound).

    Attributes
    ----------
    last_work : int
        RK4 substeps (summed over the attempts) or doublings of the last update.
    last_reset : bool
        Whether the last update reset P to P₀.
    last_tau : float
        P-time the last update covered: dt, or less where ``max_substeps`` capped it.
    last_warm_time : float
        P-time the last :meth:`warm_start` that was not stopped covered.
    """

    def __init__(self, problem, method: str = "rk4", substeps: int = 2, limit: float = 1e8, P0=None,
                 native: bool = False, max_substeps: int | None = None):
        if method not in P_METHODS:
            raise ParameterError(f"method (p_method) must be one of {P_METHODS}, got {method!r}")
        if max_substeps is not None and int(max_substeps) < int(substeps):
            raise ParameterError(f"max_substeps (p_max_substeps) must be >= substeps (p_substeps) = {substeps}, "
                                 f"got {max_substeps}")
        self.problem, self.method, self.substeps, self.limit = problem, method, int(substeps), float(limit)
        self.max_substeps = None if max_substeps is None else int(max_substeps)
        self.P0 = np.zeros((problem.p, problem.p)) if P0 is None else np.asarray(P0, float)
        self.native = native
        self.last_work = 0
        self.last_reset = False
        self.last_warm_time = 0.0
        self._stiffness = FastFunction(problem.stiffness, native)
        if method == "rk4":
            self._update = FastFunction(problem.stepper(self.substeps), native)
            self._finer: dict[int, FastFunction] = {}      # rare stiff updates: not worth compiling
            self._one: FastFunction | None = None           # one substep, looped for very stiff updates
        else:
            fs = exact_functions(problem)
            self._base, self._double, self._apply = (FastFunction(fs[k], native) for k in
                                                     ("p_exact_base", "p_double", "p_exact_apply"))

    @staticmethod
    def _count(stats, name):
        if stats is not None:
            setattr(stats, name, getattr(stats, name) + 1)

    def stiffness(self, xt, P, Xi) -> float:
        """The stiffness bound ρ at (x, P)."""
        return float(self._stiffness(xt, P, Xi)[0][0, 0])

    def advance(self, xt, P, Xi, dt, rho=None, stats=None):
        """P over dt at the held (x, Ξ): returns (P_next, u, V, rho_next).

        ``rho`` is the stiffness bound returned by the previous update (None:
        recompute it, e.g. after the model changed); 'exact' ignores it.
        rho_next is None after a reset to P₀.  ``stats`` (optional) has the
        counters ``stiff_updates``, ``stiff_retries``, ``p_resets``, incremented here.
        """
        self.last_reset = False
        self.last_tau = dt
        if self.method == "exact":
            return self._advance_exact(xt, P, Xi, dt, stats)
        if self.max_substeps is not None:
            return self._advance_budget(xt, P, Xi, dt, rho, stats)
        return self._advance_rk4(xt, P, Xi, dt, rho, stats)

    def _reset(self, xt, Xi, stats):
        self._count(stats, "p_resets")
        self.last_reset = True
        pr = self.problem
        P = self.P0.copy()
        return P, np.asarray(pr.control(xt, P, Xi)).ravel(), float(pr.value(xt, P)), None

    def _advance_exact(self, xt, P, Xi, dt, stats):
        Phi, Nh, Qh, s = self._base(xt, Xi, dt)
        k = int(s[0, 0]) if np.isfinite(s[0, 0]) else 0
        Phi, Nh, Qh = Phi.copy(), Nh.copy(), Qh.copy()
        for _ in range(k):
            Phi, Nh, Qh = (a.copy() for a in self._double(Phi, Nh, Qh))
        self.last_work = k
        Pn, u, V, rho = self._apply(xt, P, Xi, Phi, Nh, Qh)
        if plausible(Pn, self.limit):
            return Pn.copy(), u.ravel().copy(), float(V[0, 0]), float(rho[0, 0])
        return self._reset(xt, Xi, stats)

    def _advance_budget(self, xt, P, Xi, dt, rho, stats):
        """RK4 of at most ``max_substeps`` substeps: where stability asks for more, P-time is capped.

        n = p_substeps, doubled while dt/n · ρ > 2.5 and n < max_substeps (then
        n = max_substeps).  If even n substeps are unstable over dt, P advances
        over τ = n · 2.5/ρ < dt only: the stiff interval integrates less P-time,
        at a bounded cost.  An implausible result is redone once over τ/4 with the
        same n; if that fails too, P is reset to P₀.
        """
        if rho is None:
            rho = self.stiffness(xt, P, Xi)
        n, B = self.substeps, self.max_substeps
        need = dt * rho / RK4_STABLE if np.isfinite(rho) else np.inf
        while n < need and n < B:
            n = min(2 * n, B)
        tau = dt if n >= need else (n * RK4_STABLE / rho if np.isfinite(rho) and rho > 0 else 0.0)
        if n > self.substeps:
            self._count(stats, "stiff_updates")
        if tau < dt:
            self._count(stats, "capped_updates")
        self.last_work = 0
        for attempt in range(2):
            self.last_work += n
            Pn, u, V, rho_n = self._stepper(n)(xt, P, Xi, tau)
            if plausible(Pn, self.limit):
                self.last_tau = tau
                return Pn.copy(), u.ravel().copy(), float(V[0, 0]), float(rho_n[0, 0])
            self._count(stats, "stiff_retries")
            tau = tau / 4
        return self._reset(xt, Xi, stats)

    def _stepper(self, m):
        if m == self.substeps:
            return self._update
        if m not in self._finer:
            self._finer[m] = FastFunction(self.problem.stepper(m), self.native)
        return self._finer[m]

    def _advance_rk4(self, xt, P, Xi, dt, rho, stats):
        """RK4 over dt with enough substeps for stability; if still implausible, retry finer, else reset P.

        The substeps come from the stiffness bound rho (``SOLProblem.stiffness``):
        RK4 is stable for dt/n · rho ≤ 2.5.  rho is returned by each update for the
        next one and recomputed when the model changes (an early model from few
        samples can make the P-ODE very stiff).  Without this, RK4 at 10 ms can
        overflow, or settle on a spurious fixed point of the RK4 map.
        """
        pr = self.problem
        if rho is None:
            rho = self.stiffness(xt, P, Xi)
        n = self.substeps
        need = dt * rho / RK4_STABLE if np.isfinite(rho) else np.inf
        while n < need and n < MAX_SUBSTEPS:
            n *= 2
        if n > self.substeps:
            self._count(stats, "stiff_updates")
        self.last_work = 0
        for attempt in range(4):
            m = min(n * 4 ** attempt, MAX_SUBSTEPS * 4)
            self.last_work += m
            if m == self.substeps:
                Pn, u, V, rho = self._update(xt, P, Xi, dt)
            elif m <= _UNROLL_MAX:
                if m not in self._finer:
                    self._finer[m] = FastFunction(pr.stepper(m))
                Pn, u, V, rho = self._finer[m](xt, P, Xi, dt)
            else:
                # many substeps: loop one compiled substep instead of building a huge unrolled function
                if self._one is None:
                    self._one = FastFunction(pr.stepper(1), self.native)
                Pn = P
                for _ in range(m):
                    Pn, u, V, rho = self._one(xt, Pn, Xi, dt / m)
                    if not np.isfinite(Pn).all():
                        break
                    Pn = Pn.copy()
            if plausible(Pn, self.limit):
                return Pn.copy(), u.ravel().copy(), float(V[0, 0]), float(rho[0, 0])
            self._count(stats, "stiff_retries")
        return self._reset(xt, Xi, stats)

    def warm_start(self, xt, P, Xi, total: float, step: float, stats=None):
        """``total`` P-time at (x, Ξ) in ordinary updates of at most ``step``: returns (P, rho, stopped).

        The updates go on until they have covered ``total``: a bounded update on a
        stiff interval covers less P-time than it was asked (``last_tau``), and the
        warm start makes that up with further updates, at most
        :data:`WARM_UPDATES_FACTOR` times the ``ceil(total/step)`` it needs without
        capping.  The first update recomputes the stiffness bound; a reset to P₀
        stops the warm start (stopped True).
        """
        n_steps = max(1, int(np.ceil(total / step)))
        dt = total / n_steps
        rho, done = None, 0.0
        for _ in range(WARM_UPDATES_FACTOR * n_steps):
            if done >= total * (1 - WARM_COVERED_RTOL):
                break
            # the nominal dt while it fits (an uncapped warm start is n_steps updates of dt exactly)
            h = dt if done + dt <= total * (1 + WARM_COVERED_RTOL) else total - done
            P, _, _, rho = self.advance(xt, P, Xi, h, rho, stats)
            if self.last_reset:
                return P, rho, True
            done += self.last_tau
        self.last_warm_time = done
        return P, rho, False
