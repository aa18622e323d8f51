"""The SOL problem: bases + cost → symbolic P-ODE, control law and value.

This module is the one place where the paper's equations live:

* value (eq. ``value``):      V(x) = Φ(x)' P Φ(x)
* control (eq. ``control``):  u_j = −r_j⁻¹ Φ' P (∂Φ/∂x) W_j Φ
* P-ODE (eq. ``P_ode``), integrated forward along the measured trajectory::

      Ṗ = Q̄ + P (∂Φ/∂x) W + W' (∂Φ/∂x)' P − γ P
          − P (∂Φ/∂x) (Σ_j W_j Φ r_j⁻¹ Φ' W_j') (∂Φ/∂x)' P

  The paper writes the left side as −Ṗ for the backward (finite-horizon) solve;
  forward from P₀ = 0 we integrate the right side with a plus sign, which for a
  linear system with Φ = x is the Riccati differential equation whose forward
  solution converges to the stabilising ARE solution of (A − γ/2 I, B, Q, R).

All functions work in the shifted state x := x − x_ref (the paper's Section 4).
The model coefficients are passed as one matrix ``Xi = [W, W_1, ..., W_m]`` of
shape n × p(1+m), matching the regressor Θ(x,u) = [Φ; Φu_1; ...; Φu_m].
"""

from __future__ import annotations

from numbers import Integral, Real

import casadi as ca
import numpy as np

from .bases import Bases
from . import validate
from .exceptions import ArgumentError, DimensionError, ParameterError

__all__ = ["SOLProblem", "collinear_bases"]

#: Half-width of the box around x_ref (in x − x_ref) where :func:`collinear_bases` looks.
COLLINEAR_RADIUS = 0.1
#: Two bases count as collinear there when 1 − |cos∠(φ_i, φ_j)| is below this
#: ({x, sin x}: 1e-7; {1, cos x}: 1e-6; {x, x³}: 0.09).
COLLINEAR_TOL = 1e-5


def collinear_bases(bases: Bases, radius: float = COLLINEAR_RADIUS, tol: float = COLLINEAR_TOL,
                    samples: int = 256) -> list[tuple[str, str, float]]:
    """Pairs of bases that are numerically collinear near the reference.

    Each basis is sampled at ``samples`` fixed points drawn uniformly from the
    box |x_i| ≤ ``radius`` (in the shifted state x − x_ref, where SOL evaluates
    Φ); two bases whose sample vectors satisfy 1 − |cos∠| < ``tol`` can hardly
    be told apart by a regression on data near the reference (for example x
    and sin x, or 1 and cos x), so their coefficients are poorly determined.

    Returns
    -------
    list of (name_i, name_j, 1 − |cos∠|)
    """
    rng = np.random.default_rng(0)          # fixed points: the answer is reproducible
    X = rng.uniform(-radius, radius, size=(bases.n, samples))
    F = np.asarray(ca.Function("phi", [bases.x], [bases.phi]).map(samples)(X), dtype=float)   # p × samples
    norms = np.linalg.norm(F, axis=1)
    pairs = []
    for i in range(bases.p):
        for j in range(i + 1, bases.p):
            if norms[i] == 0 or norms[j] == 0:
                continue
            gap = 1.0 - abs(F[i] @ F[j]) / (norms[i] * norms[j])
            if gap < tol:
                pairs.append((bases.names[i], bases.names[j], float(gap)))
    return pairs


#: Balancing steps of the stiffness bound (:meth:`SOLProblem._rho`).
_BALANCE = 4


class SOLProblem:
    """Bases, cost and reference of a SOL control problem, with its symbolic functions.

    Parameters
    ----------
    bases : Bases
        The basis set Φ; it must contain every linear term x_1..x_n (anywhere).
    m : int
        Number of inputs.
    Q : array_like, shape (n, n)
        State weight, symmetric positive semi-definite.
    R : float or array_like
        Input weight: a positive scalar (m = 1), a length-m vector of positive
        diagonal entries, or a diagonal m×m matrix.
    gamma : float, optional
        Discount rate γ ≥ 0 (default 0).
    x_ref : array_like, shape (n,), optional
        Reference state (default 0); all functions work in x − x_ref.
    u_min, u_max : array_like, shape (m,), optional
        Input bounds, applied by saturating the control law (default unbounded).
    invariant_states : sequence of int, optional
        Indices of the states the plant's dynamics do not depend on (default none):
        shifting such a state leaves ẋ unchanged, as the cart's position on a level
        track.  The identification then leaves out every regressor column whose
        basis depends on one of them (:func:`solcasadi.controller.model_class_columns`);
        the cost and the value function keep them.

    Attributes
    ----------
    n, m, p, K : int
        State, input, basis and regressor (p(1+m)) dimensions.
    invariant_states : tuple of int
        The ``invariant_states`` given, sorted.
    Qbar : ndarray, shape (p, p)
        Q placed on the rows/columns of the linear bases.
    phi, dphi, theta, model, rhs, control, value, rk4 : casadi.Function
        See :meth:`functions` for their signatures.
    """

    def __init__(self, bases: Bases, m: int, Q, R, gamma: float = 0.0, x_ref=None,
                 u_min=None, u_max=None, invariant_states=()):
        if not isinstance(bases, Bases):
            raise ArgumentError(f"bases must be a solcasadi Bases, got {type(bases).__name__}")
        if isinstance(m, bool) or not isinstance(m, Integral) or m < 1:
            raise ParameterError(f"m (number of inputs) must be an int >= 1, got {m!r}")
        self.bases = bases
        self.n, self.m, self.p = bases.n, int(m), bases.p
        self.K = self.p * (1 + self.m)
        n, p = self.n, self.p

        self.Q = validate.matrix("Q", Q, (n, n))
        if not np.allclose(self.Q, self.Q.T, rtol=1e-10, atol=1e-12):
            raise ParameterError(f"Q must be symmetric, got {self.Q}")
        eig = np.linalg.eigvalsh(self.Q)
        if eig.min() < -1e-12 * max(1.0, abs(eig).max()):
            raise ParameterError(f"Q must be positive semi-definite; its smallest eigenvalue is {eig.min():.3g}")
        self.r = self._check_R(R)
        self.R = np.diag(self.r)
        if isinstance(gamma, bool) or not isinstance(gamma, Real) or not np.isfinite(gamma) or gamma < 0:
            raise ParameterError(f"gamma (discount rate) must be a finite number >= 0, got {gamma!r}")
        self.gamma = float(gamma)
        self.x_ref = np.zeros(n) if x_ref is None else validate.vector("x_ref", x_ref, n)
        self.u_min = self._check_bound("u_min", u_min, -np.inf)
        self.u_max = self._check_bound("u_max", u_max, np.inf)
        if np.any(self.u_min >= self.u_max):
            raise ParameterError(f"u_min must be below u_max, got u_min={self.u_min}, u_max={self.u_max}")

        self.invariant_states = self._check_invariant(invariant_states)
        self.linear_indices = bases.linear_indices()
        self.Qbar = np.zeros((p, p))
        li = np.array(self.linear_indices)
        self.Qbar[np.ix_(li, li)] = self.Q
        self._build()

    # --- validation ---------------------------------------------------------
    def _check_invariant(self, states) -> tuple:
        try:
            idx = list(states)
        except TypeError:
            raise ArgumentError(f"invariant_states must be a sequence of state indices, got {states!r}") from None
        if any(isinstance(i, bool) or not isinstance(i, Integral) or not 0 <= i < self.n for i in idx):
            raise ParameterError(f"invariant_states must be state indices in 0..{self.n - 1}, got {states!r}")
        if len(set(idx)) != len(idx):
            raise ParameterError(f"invariant_states must not repeat an index, got {states!r}")
        return tuple(sorted(int(i) for i in idx))

    def invariant_bases(self) -> np.ndarray:
        """Boolean mask over the bases: True where φ depends on one of ``invariant_states``."""
        x = ca.vertsplit(self.bases.x)
        return np.array([any(ca.depends_on(e, x[k]) for k in self.invariant_states)
                         for e in self.bases.exprs], dtype=bool)

    def _check_R(self, R):
        m = self.m
        try:
            a = np.array(R, dtype=float)
        except (TypeError, ValueError):
            raise ArgumentError(f"R must be a number or numeric array, got {R!r}") from None
        if a.ndim == 0:
            if m != 1:
                raise DimensionError(f"R is a scalar but there are m={m} inputs; give {m} diagonal entries")
            r = a.reshape(1)
        elif a.ndim == 1:
            if a.shape != (m,):
                raise DimensionError(f"R must have {m} diagonal entries, got shape {a.shape}")
            r = a
        elif a.ndim == 2:
            if a.shape != (m, m):
                raise DimensionError(f"R must have shape ({m}, {m}), got {a.shape}")
            if np.any(a - np.diag(np.diag(a))):
                raise ParameterError("R must be diagonal (the control law is per input), got off-diagonal entries")
            r = np.diag(a).copy()
        else:
            raise DimensionError(f"R must be a scalar, vector or matrix, got {a.ndim} dimensions")
        if not np.all(np.isfinite(r)) or np.any(r <= 0):
            raise ParameterError(f"R must be positive (every diagonal entry > 0), got {r}")
        return r

    def input_gain_vanishes(self) -> bool:
        """True when every basis is 0 at the reference (Φ(x_ref) = 0).

        The model's input gain W_jΦ(x) is then 0 at the reference whatever W_j
        is, so the learned law cannot act there; a constant basis fixes it.
        """
        return not np.any(np.asarray(self.phi(np.zeros(self.n)), dtype=float))

    def _check_bound(self, name, value, default):
        if value is None:
            return np.full(self.m, default)
        a = np.array(value, dtype=float).reshape(-1)
        if a.size == 1:
            a = np.full(self.m, a[0])
        if a.shape != (self.m,):
            raise DimensionError(f"{name} must have {self.m} entries, got {a.shape}")
        if np.any(np.isnan(a)):
            raise ParameterError(f"{name} must not be NaN")
        return a

    # --- symbolic construction ---------------------------------------------
    def _build(self):
        n, m, p, K = self.n, self.m, self.p, self.K
        x = self.bases.x
        phi = self.bases.phi
        G = self.bases.jacobian                    # ∂Φ/∂x, p×n
        u = ca.SX.sym("u", m)
        P = ca.SX.sym("P", p, p)
        Xi = ca.SX.sym("Xi", n, K)
        W = Xi[:, :p]
        Wj = [Xi[:, p * (j + 1):p * (j + 2)] for j in range(m)]
        theta = ca.vertcat(phi, *[phi * u[j] for j in range(m)])

        self.phi = ca.Function("phi", [x], [phi], ["x"], ["phi"])
        self.dphi = ca.Function("dphi", [x], [G], ["x"], ["dphi"])
        self.theta = ca.Function("theta", [x, u], [theta], ["x", "u"], ["theta"])
        self.model = ca.Function("model", [x, u, Xi], [ca.mtimes(Xi, theta)], ["x", "u", "Xi"], ["xdot"])
        self.value = ca.Function("value", [x, P], [ca.dot(phi, ca.mtimes(P, phi))], ["x", "P"], ["V"])

        # Over one control update x and Ξ are held, so the state-dependent parts of the
        # P-ODE are computed once (in SX): G = ∂Φ/∂x (sparse), W, and g_j = G W_j Φ
        # (the paper's middle factor is N = Σ_j g_j g_j'/r_j, of rank m).  The RK4 stages
        # then need, for symmetric P,
        #   Ṗ = Q̄ + X + X' − γP − (Pg) R⁻¹ (Pg)',   X = (P G) W
        # (X' = W'G'P exactly): p·nnz(G) + p²n products per stage instead of the p³-term
        # expansion of the formula, as MX matrix products (compact loops in generated C).
        g = ca.horzcat(*[ca.mtimes(G, ca.mtimes(Wj[j], phi)) for j in range(m)])   # p×m
        self.terms = ca.Function("p_terms", [x, Xi], [G, W, g, phi], ["x", "Xi"], ["G", "W", "g", "phi"])

        Pm, Gm = ca.MX.sym("P", p, p), ca.MX.sym("G", G.sparsity())
        Wm, gm = ca.MX.sym("W", n, p), ca.MX.sym("g", p, m)
        Xm = ca.mtimes(ca.mtimes(Pm, Gm), Wm)
        Pg = ca.mtimes(Pm, gm)
        Pdot = (ca.DM(self.Qbar) + Xm + Xm.T - self.gamma * Pm
                - ca.mtimes(Pg, ca.mtimes(ca.diag(ca.DM(1.0 / self.r)), Pg.T)))
        self.rhs_terms = ca.Function("p_rhs_terms", [Pm, Gm, Wm, gm], [Pdot], ["P", "G", "W", "g"], ["Pdot"])

        xm, Xim = ca.MX.sym("x", n), ca.MX.sym("Xi", n, K)
        G_, W_, g_, phi_ = self.terms(xm, Xim)
        T_ = (G_, W_, g_)
        self.rhs = ca.Function("p_rhs", [xm, Pm, Xim], [self.rhs_terms(Pm, *T_)], ["x", "P", "Xi"], ["Pdot"])
        self.control = ca.Function("control", [xm, Pm, Xim], [self._control(Pm, g_, phi_)],
                                   ["x", "P", "Xi"], ["u"])
        # Stiffness bound of the P-ODE at (x, P): its Jacobian is X ↦ X A_c + A_c' X with
        # A_c = M − N P − γ/2 I, whose eigenvalues λ_i + λ_j are bounded by 2‖D⁻¹A_c D‖_∞ for
        # any positive diagonal D; D balances |A_c| (see _rho).  RK4 is stable for
        # dt · bound ≲ 2.5 (see solcasadi.pupdate).
        self.stiffness = ca.Function("p_stiffness", [xm, Pm, Xim], [self._rho(Pm, *T_)],
                                     ["x", "P", "Xi"], ["rho"])
        dt = ca.MX.sym("dt")
        self.rk4 = ca.Function("p_rk4", [xm, Pm, Xim, dt], [self._rk4(Pm, T_, dt)],
                               ["x", "P", "Xi", "dt"], ["P_next"])
        self._steppers: dict[int, ca.Function] = {}
        self.update = self.stepper(1)

    def _control(self, P, g, phi):
        # u_j = −r_j⁻¹ Φ' P (∂Φ/∂x) W_j Φ = −r_j⁻¹ g_j' P Φ  (P symmetric)
        return -ca.mtimes(g.T, ca.mtimes(P, phi)) / ca.DM(self.r)

    def _rho(self, P, G, W, g):
        # A_c = G W − N P − γ/2 I with N P = g R⁻¹ (P g)'
        Ac = ca.mtimes(G, W) - ca.mtimes(g, ca.mtimes(ca.diag(ca.DM(1.0 / self.r)), ca.mtimes(P, g).T)) \
            - self.gamma / 2 * ca.MX.eye(self.p)
        # 2‖D⁻¹A_c D‖_∞ ≥ 2 max|λ(A_c)| for every positive diagonal D.  The bases' scales make the
        # plain ‖A_c‖_∞ loose (63× the spectral radius at the median of the double pendulum's
        # updates); _BALANCE simultaneous balancing steps of |A_c| (each row's off-diagonal sum
        # made the geometric mean of it and its column's) bring that to 6.6×.
        M = ca.fabs(Ac)
        dg = ca.diag(M)
        for _ in range(_BALANCE):
            r, c = ca.sum2(M) - dg, ca.sum1(M).T - dg
            f = ca.if_else(ca.logic_and(r > 0, c > 0), ca.sqrt(c / (r + (r <= 0))), 1.0)
            M = M * ca.mtimes(f, (1.0 / f).T)
        return 2 * ca.mmax(ca.sum2(M))

    def _rk4(self, P, T, dt):
        k1 = self.rhs_terms(P, *T)
        k2 = self.rhs_terms(P + dt / 2 * k1, *T)
        k3 = self.rhs_terms(P + dt / 2 * k2, *T)
        k4 = self.rhs_terms(P + dt * k3, *T)
        Pn = P + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        return 0.5 * (Pn + Pn.T)

    def stepper(self, substeps: int) -> ca.Function:
        """One control update as a single compiled call: ``substeps`` RK4 steps of P over dt, then u and V.

        ``sol_update(x, P, Xi, dt) -> (P_next, u, V, rho)``: u unsaturated and computed
        from P_next; rho the stiffness bound at (x, P_next), used to choose the next
        update's number of substeps.
        """
        if substeps not in self._steppers:
            xm = ca.MX.sym("x", self.n)
            Pm = ca.MX.sym("P", self.p, self.p)
            Xim = ca.MX.sym("Xi", self.n, self.K)
            dt = ca.MX.sym("dt")
            G, W, g, phi = self.terms(xm, Xim)
            T = (G, W, g)
            Pn = Pm
            for _ in range(substeps):
                Pn = self._rk4(Pn, T, dt / substeps)
            V = ca.dot(phi, ca.mtimes(Pn, phi))
            self._steppers[substeps] = ca.Function(
                "sol_update", [xm, Pm, Xim, dt],
                [Pn, self._control(Pn, g, phi), V, self._rho(Pn, *T)],
                ["x", "P", "Xi", "dt"], ["P_next", "u", "V", "rho"])
        return self._steppers[substeps]

    def functions(self) -> dict[str, ca.Function]:
        """All symbolic functions, by name.

        ``phi(x)->Φ``, ``dphi(x)->∂Φ/∂x``, ``theta(x,u)->Θ``, ``model(x,u,Xi)->ẋ``,
        ``p_rhs(x,P,Xi)->Ṗ``, ``control(x,P,Xi)->u`` (unsaturated), ``value(x,P)->V``,
        ``p_stiffness(x,P,Xi)->rho``, ``p_rk4(x,P,Xi,dt)->P⁺``,
        ``sol_update(x,P,Xi,dt)->(P⁺,u,V,rho)``, and the pieces the last ones are
        built from: ``p_terms(x,Xi)->(G,W,g,Φ)`` and ``p_rhs_terms(P,G,W,g)->Ṗ``.
        P must be symmetric (the P-ODE keeps it so).
        """
        return {f.name(): f for f in (self.phi, self.dphi, self.theta, self.model, self.rhs,
                                      self.control, self.value, self.stiffness, self.rk4, self.update,
                                      self.terms, self.rhs_terms)}

    def saturate(self, u: np.ndarray) -> np.ndarray:
        """Clip u to [u_min, u_max] (the ``saturation='clip'`` law)."""
        return np.minimum(np.maximum(u, self.u_min), self.u_max)

    def saturate_tanh(self, u: np.ndarray) -> np.ndarray:
        """The smooth ``saturation='tanh'`` law: c + r·tanh((u − c)/r) per input with two finite bounds.

        c = (u_min + u_max)/2, r = (u_max − u_min)/2; inputs with an infinite
        bound are clipped instead (a one-sided bound has no centre).
        """
        u = np.asarray(u, dtype=float)
        lo, hi = self.u_min, self.u_max
        fin = np.isfinite(lo) & np.isfinite(hi)
        c = np.where(fin, 0.5 * (lo + hi), 0.0)
        r = np.where(fin, 0.5 * (hi - lo), 1.0)
        return np.where(fin, c + r * np.tanh((u - c) / r), self.saturate(u))

    def __repr__(self) -> str:
        return (f"SOLProblem(n={self.n}, m={self.m}, p={self.p}, bases=[{', '.join(self.bases.names)}], "
                f"gamma={self.gamma})")
