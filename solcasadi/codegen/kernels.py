"""The P update and the law as C: ``PREFIX_kernels.c/.h``, rendered for one problem.

The generated controller and the Python controller (``native=True``, :mod:`solcasadi.pupdate`)
compile the same two files (``templates/kernels.c.in``): the RK4 steps of the P-ODE, the
stiffness bound, the law and V, behind one C interface (``PREFIX_pu_terms``, ``PREFIX_pu_rk4``,
``PREFIX_pu_law``, ``PREFIX_pu_stiffness``, ``PREFIX_pu_update``).  How it is computed follows
one rule on the number of bases p (:data:`STRAIGHT_MAX_P`):

* p > :data:`STRAIGHT_MAX_P`: dense kernels, loops over data whose sizes are constants; only
  what is symbolic and sparse comes from CasADi, Φ and the nonzeros of ∂Φ/∂x (``PREFIX_phi``,
  ``PREFIX_dphi``), whose sparsity pattern the kernels hold as constant arrays.  The code does
  not grow with p.
* p ≤ :data:`STRAIGHT_MAX_P`: CasADi's straight-line (SX) code of the same functions of
  :class:`~solcasadi.problem.SOLProblem` (:func:`straight_functions`), which is faster there.

The rule's measurement (``lab/scale`` harness: one P update of 2 substeps, u, V and the bound,
gcc 12 ``-O3 -ffp-contract=fast -march=native``, the fastest of 201 interleaved batches,
kernel / straight-line time): p = 5: 1.18–1.31, 6: 1.19, 7: 1.16, 9: 1.09, 11: 0.92,
13: 0.59–0.90, 15: 0.56, 21: 0.49, 28: 0.46.  The kernels are within 10 % from p = 9 on and
faster from p = 11.
"""

from __future__ import annotations

import numpy as np

from .. import __version__
from ..problem import _BALANCE, SOLProblem
from .renderer import fill

__all__ = ["kernel_context", "kernel_files", "kernel_functions", "basis_functions", "straight_functions",
           "straight", "rhs_flops", "p_update_flops", "LD_MULTIPLE", "STRAIGHT_MAX_P", "STRAIGHT_FUNCTIONS"]

#: The work matrices' leading dimension is p rounded up to this (the product's row blocks).
LD_MULTIPLE = 8
#: Up to this many bases the P update is CasADi's straight-line code (module docstring).
STRAIGHT_MAX_P = 8
#: The CasADi functions of the straight-line P update, in file order.
STRAIGHT_FUNCTIONS = ("p_rk4", "control", "value", "p_stiffness")


def straight(problem: SOLProblem) -> bool:
    """Whether ``problem``'s P update is straight-line code (p ≤ :data:`STRAIGHT_MAX_P`)."""
    return problem.p <= STRAIGHT_MAX_P


def basis_functions(problem: SOLProblem, prefix: str) -> list:
    """``PREFIX_phi`` (x -> Φ) and ``PREFIX_dphi`` (x -> ∂Φ/∂x, its sparsity as the kernels read it)."""
    import casadi as ca
    x = problem.bases.x
    return [ca.Function(f"{prefix}_phi", [x], [problem.bases.phi], ["x"], ["phi"]),
            ca.Function(f"{prefix}_dphi", [x], [problem.bases.jacobian], ["x"], ["dphi"])]


def _symmetric_rhs(problem: SOLProblem, name: str):
    """``problem.rhs`` for a symmetric P in SX: reads P's upper triangle and writes Ṗ's upper triangle
    mirrored, so that CasADi's common-subexpression elimination merges P(∂Φ/∂x)W with its transpose
    term (about 35–40 % fewer operations; equal to ``problem.rhs`` on symmetric P)."""
    import casadi as ca
    p = problem.p
    x = problem.bases.x
    P = ca.SX.sym("P", p, p)
    Xi = ca.SX.sym("Xi", problem.n, problem.K)
    Ps = ca.SX(p, p)
    for i in range(p):
        for j in range(i, p):
            Ps[i, j] = P[i, j]
            Ps[j, i] = P[i, j]
    E = problem.rhs(x, Ps, Xi)
    out = ca.SX(p, p)
    for i in range(p):
        for j in range(i, p):
            out[i, j] = E[i, j]
            out[j, i] = E[i, j]
    return ca.Function(name, [x, P, Xi], [out], ["x", "P", "Xi"], ["Pdot"])


def straight_functions(problem: SOLProblem, prefix: str) -> list:
    """The straight-line P update's CasADi functions (:data:`STRAIGHT_FUNCTIONS`), named ``PREFIX_<name>``:
    one RK4 step of the symmetric right-hand side expanded to SX, the law and V of
    :class:`~solcasadi.problem.SOLProblem` re-evaluated in SX, and its stiffness bound as it is (MX).
    Each rounds as SOLProblem's own functions do, so the compiled update gives their bits."""
    import casadi as ca
    n, p, K = problem.n, problem.p, problem.K
    rhs = _symmetric_rhs(problem, f"{prefix}_p_rhs")
    xm, Pm, Xim, dt = ca.MX.sym("x", n), ca.MX.sym("P", p, p), ca.MX.sym("Xi", n, K), ca.MX.sym("dt")
    k1 = rhs(xm, Pm, Xim)
    k2 = rhs(xm, Pm + dt / 2 * k1, Xim)
    k3 = rhs(xm, Pm + dt / 2 * k2, Xim)
    k4 = rhs(xm, Pm + dt * k3, Xim)
    Pn = Pm + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    Pn = 0.5 * (Pn + Pn.T)
    rk4 = ca.Function(f"{prefix}_p_rk4", [xm, Pm, Xim, dt], [Pn], ["x", "P", "Xi", "dt"], ["P_next"])

    def sx(f, name):
        xin = f.sx_in()
        return ca.Function(name, xin, f.call(xin), f.name_in(), f.name_out())

    def mx(f, name):
        xin = f.mx_in()
        return ca.Function(name, xin, f.call(xin), f.name_in(), f.name_out())
    # the bound stays MX: re-evaluated in SX its matrix products sum in another order, and rho (which
    # sets a capped update's P-time) moved in the last bits from SOLProblem.stiffness's
    return [rk4.expand(f"{prefix}_p_rk4"), sx(problem.control, f"{prefix}_control"),
            sx(problem.value, f"{prefix}_value"), mx(problem.stiffness, f"{prefix}_p_stiffness")]


def kernel_functions(problem: SOLProblem, prefix: str) -> list:
    """The CasADi functions ``PREFIX_kernels.c`` calls: :func:`basis_functions`, and with a straight-line
    P update (:func:`straight`) :func:`straight_functions`."""
    return basis_functions(problem, prefix) + (straight_functions(problem, prefix) if straight(problem) else [])


def _ints(values) -> str:
    from .context import c_int_array
    return c_int_array(values)


def kernel_context(problem: SOLProblem, prefix: str, work: dict) -> dict:
    """The placeholders of ``kernels.h.in`` and ``kernels.c.in``; ``work``: the largest arg/res/iw/w
    of :func:`kernel_functions`."""
    from .context import c_array, c_literal
    n, m, p = problem.n, problem.m, problem.p
    sp = problem.bases.jacobian.sparsity()
    ld = -(-p // LD_MULTIPLE) * LD_MULTIPLE
    return {
        "P": prefix, "UP": prefix.upper(), "VERSION": __version__, "NX": n, "NU": m, "NP": p, "NG": sp.nnz(),
        "LD": ld, "NL": n + m, "GAMMA": c_literal(problem.gamma), "BALANCE": _BALANCE,
        "PU_STRAIGHT": int(straight(problem)), "STRAIGHT_MAX": STRAIGHT_MAX_P,
        "G_COL": _ints(sp.colind()), "G_ROW": _ints(sp.row() or [0]), "LIN": _ints(problem.linear_indices),
        "QW": c_array(np.asarray(problem.Q, float)), "RINV": c_array(1.0 / problem.r), "R_DIAG": c_array(problem.r),
        "SZ_ARG": work["arg"], "SZ_RES": work["res"], "SZ_IW": work["iw"], "SZ_W": work["w"],
    }


def kernel_files(problem: SOLProblem, prefix: str, work: dict) -> dict[str, str]:
    """``PREFIX_kernels.h`` and ``PREFIX_kernels.c`` as text."""
    vals = kernel_context(problem, prefix, work)
    return {f"{prefix}_kernels.h": fill("kernels.h.in", vals), f"{prefix}_kernels.c": fill("kernels.c.in", vals)}


def rhs_flops(problem: SOLProblem) -> int:
    """Flops of one evaluation of the factored right-hand side Q̄ + X + X' − γP − (Pg)R⁻¹(Pg)',
    X = (PG)W, as the kernels compute it (a multiply-add is two flops): PG 2p·nnz(G),
    Pg = (PG)v 2pnm, K = [PG, Pg][W; −R⁻¹(Pg)'/2] 2p²(n + m), Ṗ = K + K' − γP 2p²."""
    n, m, p = problem.n, problem.m, problem.p
    return 2 * p * problem.bases.jacobian.nnz() + 2 * p * n * m + 2 * p * p * (n + m) + 2 * p * p


def p_update_flops(problem: SOLProblem, substeps: int) -> int:
    """Flops of the right-hand sides of one P update: 4 per RK4 substep (:func:`rhs_flops`)."""
    return 4 * int(substeps) * rhs_flops(problem)
