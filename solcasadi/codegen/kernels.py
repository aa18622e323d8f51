"""The P update and the law as C: ``PREFIX_kernels.c/.h``, rendered for one problem.

The generated controller and the Python controller (``native=True``, :mod:`solcasadi.pupdate`)
compile the same two files (``templates/kernels.c.in``): the RK4 steps of the P-ODE, the
stiffness bound, the law and V, behind one C interface (``PREFIX_pu_terms``, ``PREFIX_pu_rk4``,
``PREFIX_pu_law``, ``PREFIX_pu_stiffness``, ``PREFIX_pu_update``).  They are dense kernels,
loops over data whose sizes are constants, so the code does not grow with p; only what is
symbolic and sparse comes from CasADi, Φ and the nonzeros of ∂Φ/∂x (``PREFIX_phi``,
``PREFIX_dphi``), whose sparsity pattern the kernels hold as constant arrays.

CasADi's straight-line (SX) code of the same update is slower at every size measured (one P
update of 2 substeps, u, V and the bound, gcc 12 ``-O3 -ffp-contract=fast -march=native``, the
fastest of 301 interleaved batches, kernel / straight-line time): p = 3: 0.91, 5: 0.53, 6: 0.52,
7: 0.48, 9: 0.49, 11: 0.44, 13: 0.76, so it is not generated.
"""

from __future__ import annotations

import numpy as np

from .. import __version__
from ..problem import _BALANCE, SOLProblem
from .renderer import fill

__all__ = ["kernel_context", "kernel_files", "kernel_functions", "basis_functions", "rhs_flops", "p_update_flops",
           "LD_MULTIPLE"]

#: The work matrices' leading dimension is p rounded up to this (the product's row blocks).
LD_MULTIPLE = 8


def basis_functions(problem: SOLProblem, prefix: str) -> list:
    """``PREFIX_phi`` (x -> Φ) and ``PREFIX_dphi`` (x -> ∂Φ/∂x, its sparsity as the kernels read it)."""
    import casadi as ca
    x = problem.bases.x
    return [ca.Function(f"{prefix}_phi", [x], [problem.bases.phi], ["x"], ["phi"]),
            ca.Function(f"{prefix}_dphi", [x], [problem.bases.jacobian], ["x"], ["dphi"])]


def kernel_functions(problem: SOLProblem, prefix: str) -> list:
    """The CasADi functions ``PREFIX_kernels.c`` calls: :func:`basis_functions`."""
    return basis_functions(problem, prefix)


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
