"""The P update of the continuous law: P over one control interval by bounded RK4 substeps.

Over one control update the state x and the model Ξ are held, so P follows a
Riccati differential equation with constant coefficients (see
:mod:`solcasadi.problem`)::

    Ṗ = Q̄ + P A + A'P − P N P,   A = G W − (γ/2) I,   N = g R⁻¹ g',

G = ∂Φ/∂x, g_j = G W_j Φ.  :class:`PUpdate` advances it by RK4 substeps
(``settings.RK4``).  The number of substeps comes from the stiffness bound ρ of the
previous update, 2‖D⁻¹A_c D‖∞ with A_c = A − N P and D a balancing of |A_c| (RK4 is
stable for dt/n · ρ ≤ 2.5), doubled from ``substeps`` up to ``max_substeps``.  If
that is not enough for dt, the update integrates only the P-time τ = n · 2.5/ρ those
steps cover stably, and an implausible result (non-finite, max|P| above
:data:`P_LIMIT`, a negative diagonal entry) is redone once over τ/4 before P is
reset to P₀: one update costs at most 2 · ``max_substeps`` RK4 steps whatever the
stiffness, and a stiff interval integrates less P-time.

With ``native=True`` (and a C compiler) the update, the bound and the law run the generated
controller's own C, ``PREFIX_kernels.c`` (:mod:`solcasadi.codegen.kernels`), compiled once per
problem and cached: one library serves every number of substeps,
so no update compiles anything (loaded with ``casadi.external`` and called through bound
buffers, :class:`~solcasadi.fastcall.FastFunction`).  Without it they are the CasADi functions of
:class:`~solcasadi.problem.SOLProblem` (the symbolic reference the kernels are tested
against), every stepper an update may need built when the :class:`PUpdate` is made.

The matrix functions at the end (:func:`pade_exp`, :func:`double_map`,
:func:`apply_map`) are the pieces of the sampled-data law (:mod:`solcasadi.sampled`):
CasADi's ``expm`` needs the SLICOT plugin (absent from the casadi wheel) and does not
generate C, so the Padé approximant and the doubling of a Riccati map are built from
CasADi MX products and ``solve(…, 'qr')``, which generate plain C.
"""

from __future__ import annotations

import math

import casadi as ca
import numpy as np

from .fastcall import FastFunction, native_available

__all__ = ["PUpdate", "PKernels", "plausible", "pade_exp", "scaling_exponent", "double_map", "apply_map", "RK4_STABLE",
           "P_LIMIT", "PADE_THETA", "MAX_DOUBLINGS", "WARM_UPDATES_FACTOR", "WARM_BUDGET", "warm_chunk",
           "EXPAND_MAX_P"]

RK4_STABLE = 2.5        # |λ dt| inside RK4's stability region (real axis −2.79, imaginary ±2.83)
#: An update that makes max|P| exceed this is rejected as stiff (and redone, then reset).
P_LIMIT = 1e8
#: A warm start takes at most this many times its ceil(warm_time / warm_step) updates, to
#: make up the P-time that capped updates did not cover (the generated C has the same bound).
#: 2 keeps the double pendulum's warm-start step within its 10 ms control period on a 168 MHz
#: Cortex-M4F (8.5 ms; 4 took 16.3 ms for the same regulation rates on tuning seeds).
WARM_UPDATES_FACTOR = 2
#: Work (modeled flops of the right-hand sides, :func:`solcasadi.codegen.kernels.p_update_flops`) of
#: the warm-start updates one control update runs: a warm start that needs more goes on at the
#: following control updates (:attr:`PUpdate.warm_chunk` updates each), so that no step pays for all
#: of it.  The four benchmarks' and the zoo's warm starts fit in one control update, up to the
#: 4-state chain of examples/systems/coupled_pendulums.py; the 6-state chain's 50 updates take 2
#: control updates, the 12-state chain's (2.8·10⁶ flops an update) 50.  There, 2²³ (2 updates a
#: control update) made the warm start's steps the longest of the run, up to 6× the median step.
WARM_BUDGET = 2 ** 22
#: Up to this many bases the Python P update without a C compiler (``native=False``) runs its RK4
#: steps expanded to scalar operations: the fastest of 30 batches, matrix / scalar time, 2.1 at
#: p = 3, 1.0–1.5 at 5 (the pendulum), 0.62–0.81 at 6, 0.63 at 7, 0.44 at 9, 0.25 at 13.
EXPAND_MAX_P = 5


def warm_chunk(problem, substeps: int) -> int:
    """Warm-start updates one control update runs: ``max(1, WARM_BUDGET // flops)``, flops those of
    one update of ``substeps`` RK4 substeps (:func:`solcasadi.codegen.kernels.p_update_flops`);
    the generated C has the same constant."""
    from .codegen.kernels import p_update_flops
    return max(1, WARM_BUDGET // p_update_flops(problem, substeps))


#: The warm start has covered warm_time when it is within this relative distance of it
#: (float sums of the covered P-time stop there too).
WARM_COVERED_RTOL = 1e-6
#: ‖H h₀‖₁ bound of the [7/7] Padé approximant (Higham 2005, θ₇ for double precision).
PADE_THETA = 0.95
_PADE_M = 7
#: Doublings are capped here (‖H dt‖₁ ≤ 0.95 · 2⁶⁰): beyond, the model is not a model.
MAX_DOUBLINGS = 60
#: CasADi's linear solver of the matrix functions: of the plugins that generate C ('qr', 'ldl'
#: for symmetric matrices, 'lsqr' iterative), the sparse QR.
_LINSOL = "qr"


_MAX, _MIN = np.maximum.reduce, np.minimum.reduce


def plausible(P: np.ndarray, limit: float | None = None) -> bool:
    """Whether a P update can be trusted (``limit`` on max|P|, default :data:`P_LIMIT`).

    From P₀ ⪰ 0 the forward P-ODE (a Riccati equation with Q̄ ⪰ 0) keeps P ⪰ 0,
    so a negative diagonal entry means RK4 overshot on a stiff step even when
    the result is finite and bounded (seen: 0 → 8000 → −1293 around P* = 2000).
    """
    # the ufuncs' reduce directly: ndarray.max/min add microseconds of Python per call, the most of
    # this test on a small P; max|P| is inf, or NaN (max propagates it), which fails the limit below
    big = float(_MAX(np.abs(P), axis=None))
    return bool(big <= (P_LIMIT if limit is None else limit)
                and float(_MIN(P.diagonal())) >= -1e-9 * max(1.0, big))


# --- matrix functions of the sampled-data law (CasADi MX, plain C) ---------------------------------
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


def _sym(M):
    return 0.5 * (M + M.T)


def double_map(Phi, Nh, Qh):
    """The triple (Φ, N, Q) of the map P ↦ Q + Φ'P(I + NP)⁻¹Φ composed with itself (MX).

    Two such maps compose into one of the same form (the doubling step of the
    structure-preserving doubling algorithm)::

        Φ₂ = Φ (I + N Q)⁻¹ Φ,   N₂ = N + Φ (I + N Q)⁻¹ N Φ',   Q₂ = Q + Φ' Q (I + N Q)⁻¹ Φ.
    """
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


# --- the update's arithmetic: the generated C, or CasADi -----------------------------------------------
class PKernels:
    """One control update's arithmetic at the held (x, Ξ): the RK4 steps, the stiffness bound, the law.

    ``update(x, P, Xi, dt, nsub) -> (P_next, u, V, rho)``, ``bound(x, P, Xi) -> rho`` and
    ``law(x, P, Xi) -> (u, V)`` (u unsaturated), as ``SOLProblem.stepper(nsub)``,
    ``SOLProblem.stiffness`` and ``SOLProblem.control``/``value``.  With ``native`` (and a C
    compiler) they call ``PREFIX_kernels.c`` compiled for this problem (its entry points in
    CasADi's calling convention, loaded with ``casadi.external``; see the module docstring);
    otherwise CasADi's functions, with the steppers of every ``nsub`` in ``substeps`` built
    here.  Outputs are overwritten by the next call.
    """

    def __init__(self, problem, substeps=(1,), native: bool = False):
        self.problem = problem
        self.native = bool(native and native_available())
        if self.native:
            so = self._library()
            f = {k: FastFunction(ca.external(f"sol_pu_x_{k}", so), flat=True) for k in ("update", "bound", "control")}
            self._update, self._bound, self._control = f["update"], f["bound"], f["control"]
        else:
            self._steppers = {int(k): FastFunction(self._stepper_function(int(k)), flat=True) for k in substeps}
            self._bound = FastFunction(problem.stiffness, flat=True)
            self._control = FastFunction(problem.control, flat=True)
            self._value = FastFunction(problem.value, flat=True)

    def _library(self) -> str:
        from .codegen.functions import casadi_sources, work_sizes
        from .codegen.kernels import kernel_files, kernel_functions
        from .fastcall import compile_library
        fs = kernel_functions(self.problem, "sol")
        files = casadi_sources("sol_funcs", fs, False)
        files.update(kernel_files(self.problem, "sol", work_sizes(fs)))
        return compile_library("sol_kernels", files)

    def update(self, x, P, Xi, dt, nsub):
        """``nsub`` RK4 steps over dt, then u, V and rho at the result."""
        if self.native:
            Pn, u, V, rho = self._update(x, P, Xi, dt, nsub)
        else:
            Pn, u, V, rho = self._stepper(nsub)(x, P, Xi, dt)
        return Pn, u, float(V[0]), float(rho[0])

    def _stepper_function(self, nsub):
        """``problem.stepper(nsub)``; up to :data:`EXPAND_MAX_P` bases expanded to scalar
        operations, which CasADi's virtual machine runs faster than the matrix operations of so
        small a P."""
        f = self.problem.stepper(nsub)
        return f.expand() if self.problem.p <= EXPAND_MAX_P else f

    def _stepper(self, nsub):
        if int(nsub) not in self._steppers:       # outside the ladder given: built now (tests, tools)
            self._steppers[int(nsub)] = FastFunction(self._stepper_function(int(nsub)), flat=True)
        return self._steppers[int(nsub)]

    def bound(self, x, P, Xi) -> float:
        """The stiffness bound at P."""
        return float(self._bound(x, P, Xi)[0][0])

    def law(self, x, P, Xi):
        """u (unsaturated) and V at P."""
        if self.native:
            u, V = self._control(x, P, Xi)
            return u, float(V[0])
        return self._control(x, P, Xi)[0], float(self._value(x, P)[0][0])


def substep_ladder(substeps: int, max_substeps: int) -> list[int]:
    """Every number of substeps :meth:`PUpdate.advance` can take: ``substeps`` doubled up to ``max_substeps``."""
    out, n = [int(substeps)], int(substeps)
    while n < max_substeps:
        n = min(2 * n, int(max_substeps))
        out.append(n)
    return out


# --- the policy ------------------------------------------------------------------------------------
class PUpdate:
    """Advance P over one control interval by bounded RK4 substeps, with the recovery policy.

    Parameters
    ----------
    problem : SOLProblem
    settings : solcasadi.settings.RK4
        ``substeps`` and ``max_substeps`` (module docstring).
    P0 : ndarray, shape (p, p)
        The P a failed update resets to.
    native : bool
        Run the generated C kernels (see the module docstring), else CasADi's functions.

    Attributes
    ----------
    last_work : int
        RK4 substeps (summed over the attempts) of the last update.
    last_reset : bool
        Whether the last update reset P to P₀.
    last_tau : float
        P-time the last update covered: dt, or less where ``max_substeps`` capped it.
    last_warm_time : float
        P-time the last :meth:`warm_start` that was not stopped covered.
    warm_chunk : int
        Updates of a warm start one control update runs (:func:`warm_chunk`).
    """

    def __init__(self, problem, settings, P0=None, native: bool = False):
        self.problem = problem
        self.substeps, self.max_substeps = int(settings.substeps), int(settings.max_substeps)
        self.P0 = np.zeros((problem.p, problem.p)) if P0 is None else np.asarray(P0, float)
        self.last_work = 0
        self.last_reset = False
        self.last_tau = 0.0
        self.last_warm_time = 0.0
        self.kernels = PKernels(problem, substep_ladder(self.substeps, self.max_substeps), native)
        self.native = self.kernels.native
        self.warm_chunk = warm_chunk(problem, self.substeps)

    @staticmethod
    def _count(stats, name):
        if stats is not None:
            setattr(stats, name, getattr(stats, name) + 1)

    def stiffness(self, xt, P, Xi) -> float:
        """The stiffness bound ρ at (x, P)."""
        return self.kernels.bound(xt, P, Xi)

    def control(self, xt, P, Xi) -> np.ndarray:
        """u = −R⁻¹g'PΦ at a given P, unsaturated."""
        return self.kernels.law(xt, P, Xi)[0].copy()

    def advance(self, xt, P, Xi, dt, rho=None, stats=None):
        """P over dt at the held (x, Ξ): returns (P_next, u, V, rho_next).

        ``rho`` is the stiffness bound returned by the previous update (None:
        recompute it, e.g. after the model changed); rho_next is None after a reset
        to P₀.  ``stats`` (optional) has the counters ``stiff_updates``,
        ``capped_updates``, ``stiff_retries``, ``p_resets``, incremented here.

        n = substeps, doubled while dt/n · ρ > 2.5 and n < max_substeps (then
        n = max_substeps).  If even n substeps are unstable over dt, P advances over
        τ = n · 2.5/ρ < dt only: the stiff interval integrates less P-time, at a
        bounded cost.  An implausible result is redone once over τ/4 with the same n;
        if that fails too, P is reset to P₀.
        """
        self.last_reset = False
        self.last_tau = dt
        if rho is None:
            rho = self.stiffness(xt, P, Xi)
        n, B = self.substeps, self.max_substeps
        finite = math.isfinite(rho)
        need = dt * rho / RK4_STABLE if finite else np.inf
        while n < need and n < B:
            n = min(2 * n, B)
        tau = dt if n >= need else (n * RK4_STABLE / rho if finite and rho > 0 else 0.0)
        if n > self.substeps:
            self._count(stats, "stiff_updates")
        if tau < dt:
            self._count(stats, "capped_updates")
        self.last_work = 0
        for attempt in range(2):
            self.last_work += n
            Pn, u, V, rho_n = self.kernels.update(xt, P, Xi, tau, n)
            if plausible(Pn):
                self.last_tau = tau
                return Pn.copy(), u.copy(), V, rho_n
            self._count(stats, "stiff_retries")
            tau = tau / 4
        return self._reset(xt, Xi, stats)

    def _reset(self, xt, Xi, stats):
        self._count(stats, "p_resets")
        self.last_reset = True
        P = self.P0.copy()
        u, V = self.kernels.law(xt, P, Xi)
        return P, u.copy(), V, None

    def warm_start(self, xt, P, Xi, total: float, step: float, stats=None, progress=(0.0, 0), limit=None):
        """``total`` P-time at (x, Ξ) in ordinary updates of at most ``step``.

        The updates go on until they have covered ``total``: a bounded update on a
        stiff interval covers less P-time than it was asked (``last_tau``), and the
        warm start makes that up with further updates, at most
        :data:`WARM_UPDATES_FACTOR` times the ``ceil(total/step)`` it needs without
        capping.  The first update of a call recomputes the stiffness bound; a reset to
        P₀ stops the warm start.

        ``progress`` is (P-time covered, updates made) of a warm start under way and
        ``limit`` the updates this call may make (None: as many as it needs; the
        controller passes :attr:`warm_chunk`).  Returns (P, rho, stopped, progress):
        progress is None once the warm start has finished (covered ``total``, reached
        its update limit or been stopped), else what to pass to the next call.
        """
        n_steps = max(1, int(np.ceil(total / step)))
        dt, most = total / n_steps, WARM_UPDATES_FACTOR * n_steps
        rho, (done, k) = None, progress

        def finished():
            return done >= total * (1 - WARM_COVERED_RTOL) or k >= most

        for _ in range(most if limit is None else int(limit)):
            if finished():
                break
            # the nominal dt while it fits (an uncapped warm start is n_steps updates of dt exactly)
            h = dt if done + dt <= total * (1 + WARM_COVERED_RTOL) else total - done
            P, _, _, rho = self.advance(xt, P, Xi, h, rho, stats)
            if self.last_reset:
                return P, rho, True, None
            done += self.last_tau
            k += 1
        if not finished():
            return P, rho, False, (done, k)
        self.last_warm_time = done
        return P, rho, False, None
