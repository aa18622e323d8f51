"""The controller's CasADi functions and their C from ``casadi.CodeGenerator``.

:func:`controller_functions` builds Φ, ∂Φ/∂x, Θ, the model prediction, the
P-ODE right-hand side, the control law, V, the stiffness bound,
one RK4 step of P and the control update ``sol_update``, each named
``PREFIX_<function>`` (acados style); :func:`casadi_sources` turns a list of
them into ``NAME.c``/``NAME.h``.
"""

from __future__ import annotations

import os
import re
import tempfile

import casadi as ca

from ..problem import SOLProblem
from ..sampled import SAMPLED_FUNCTIONS, sampled_functions
from .renderer import piece

__all__ = ["FUNCTIONS", "EXPAND_RK4_MAX_P", "controller_functions", "renamed_sx",
           "casadi_sources", "work_sizes", "function_names"]

#: The CasADi functions generated for the controller, in file order.
FUNCTIONS = ("phi", "dphi", "theta", "model", "p_rhs", "control", "value", "p_stiffness", "p_rk4", "sol_update")


def function_names(sampled: bool = False) -> tuple[str, ...]:
    """The short names of the generated CasADi functions, in file order (with the sampled-data law's)."""
    return FUNCTIONS + (SAMPLED_FUNCTIONS if sampled else ())

# --- CasADi functions with prefixed names -----------------------------------------------
def renamed_sx(f: ca.Function, name: str) -> ca.Function:
    """The same SX function under another name (re-evaluated symbolically: identical operations)."""
    xin = f.sx_in()
    return ca.Function(name, xin, f.call(xin), f.name_in(), f.name_out())


def _symmetric_rhs(problem: SOLProblem, name: str) -> ca.Function:
    """``problem.rhs`` for a symmetric P: reads P's upper triangle and writes Ṗ's upper triangle mirrored.

    Feeding one symbol per pair P_ij = P_ji lets CasADi's common-subexpression
    elimination merge P(∂Φ/∂x)W with its transpose term, and the mirrored output
    drops the lower triangle: about 35-40 % fewer operations, with values equal to
    ``problem.rhs`` on symmetric P (P stays symmetric along the RK4 stages).
    """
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


#: p_rk4 is expanded to SX (faster, 4x the right-hand side's code) up to this many bases.
EXPAND_RK4_MAX_P = 8


def controller_functions(problem: SOLProblem, substeps: int, prefix: str,
                         expand_rk4: bool | None = None, hold: float | None = None) -> dict[str, ca.Function]:
    """The controller's CasADi functions named ``prefix_<name>``, keyed by the short name.

    ``p_rhs`` is :func:`_symmetric_rhs` (P is symmetric on the controller's path).
    ``p_rk4`` and ``sol_update`` are rebuilt in MX around it with the same
    operations as :class:`SOLProblem` (so they call one shared ``p_rhs`` in C);
    ``expand_rk4`` (default: p <= :data:`EXPAND_RK4_MAX_P`) expands the RK4 step to
    SX, which removes the call overhead for small p at 4x the code of one RHS.
    With ``hold`` (the hold interval T of the sampled-data law) also its
    functions of :func:`solcasadi.sampled.sampled_functions`.
    """
    fs = {k: renamed_sx(getattr(problem, attr), f"{prefix}_{k}") for k, attr in
          (("phi", "phi"), ("dphi", "dphi"), ("theta", "theta"), ("model", "model"),
           ("control", "control"), ("value", "value"), ("p_stiffness", "stiffness"))}
    fs["p_rhs"] = _symmetric_rhs(problem, f"{prefix}_p_rhs")
    n, p, K = problem.n, problem.p, problem.K
    xm, Pm, Xim, dt = ca.MX.sym("x", n), ca.MX.sym("P", p, p), ca.MX.sym("Xi", n, K), ca.MX.sym("dt")
    rhs = fs["p_rhs"]
    k1 = rhs(xm, Pm, Xim)
    k2 = rhs(xm, Pm + dt / 2 * k1, Xim)
    k3 = rhs(xm, Pm + dt / 2 * k2, Xim)
    k4 = rhs(xm, Pm + dt * k3, Xim)
    Pn = Pm + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    Pn = 0.5 * (Pn + Pn.T)
    fs["p_rk4"] = ca.Function(f"{prefix}_p_rk4", [xm, Pm, Xim, dt], [Pn], ["x", "P", "Xi", "dt"], ["P_next"])
    if expand_rk4 is None:
        expand_rk4 = p <= EXPAND_RK4_MAX_P
    if expand_rk4:
        fs["p_rk4"] = fs["p_rk4"].expand(f"{prefix}_p_rk4")
    Pn = Pm
    for _ in range(substeps):
        Pn = fs["p_rk4"](xm, Pn, Xim, dt / substeps)
    fs["sol_update"] = ca.Function(
        f"{prefix}_sol_update", [xm, Pm, Xim, dt],
        [Pn, fs["control"](xm, Pn, Xim), fs["value"](xm, Pn), fs["p_stiffness"](xm, Pn, Xim)],
        ["x", "P", "Xi", "dt"], ["P_next", "u", "V", "rho"])
    if hold is not None:
        fs.update(sampled_functions(problem, hold, f"{prefix}_"))
    return fs


def _void_unused_params(code: str) -> str:
    """Add ``(void)arg;`` for parameters a generated function body never reads.

    CasADi's entry points share one signature (arg, res, iw, w, mem) whether or
    not they use every argument, which ``-Wextra -Werror`` rejects; the cast is
    the standard C idiom and changes nothing else.
    """
    lines = code.split("\n")
    out, i = [], 0
    head = re.compile(r"^(?:static |CASADI_SYMBOL_EXPORT )*[A-Za-z_][\w \*]*?\b(\w+)\(([^()]*)\)\s*\{\s*$")
    while i < len(lines):
        line = lines[i]
        m = head.match(line)
        if not m or m.group(2).strip() in ("", "void"):
            out.append(line)
            i += 1
            continue
        j = i + 1
        while j < len(lines) and lines[j] != "}":
            j += 1
        body = "\n".join(lines[i + 1:j])
        params = [re.findall(r"(\w+)\s*$", p.strip())[0] for p in m.group(2).split(",")]
        unused = [p for p in params if not re.search(rf"\b{re.escape(p)}\b", body)]
        out.append(line)
        if unused:
            out.append("  " + " ".join(piece("pieces/void_cast.c.in", {"NAME": p}) for p in unused))
        out.extend(lines[i + 1:j])
        i = j
    return "\n".join(out)


def casadi_sources(name: str, functions, avoid_stack: bool) -> dict[str, str]:
    """Run casadi.CodeGenerator on ``functions`` into ``name.c``/``name.h``; returns their text."""
    opts = {"with_header": True, "casadi_int": "int", "casadi_real": "double", "avoid_stack": avoid_stack}
    cg = ca.CodeGenerator(f"{name}.c", opts)
    for f in functions:
        cg.add(f)
    with tempfile.TemporaryDirectory() as d:
        cg.generate(d + os.sep)
        out = {}
        for ext in ("c", "h"):
            with open(os.path.join(d, f"{name}.{ext}"), encoding="utf-8") as fh:
                out[f"{name}.{ext}"] = fh.read()
    out[f"{name}.c"] = _float_math(_void_unused_params(out[f"{name}.c"]))
    return out


def _float_math(text: str) -> str:
    """Insert, after CasADi's casadi_real default (its exact lines: a template piece), the float
    math mapping of a float build."""
    from .renderer import fill, template_text
    default = template_text("pieces/casadi_real_default.c.in")
    if text.count(default) != 1:
        raise RuntimeError("CasADi's generated C no longer has the casadi_real default this code expects")
    return text.replace(default, default + fill("pieces/float_math.c.in", {}))


def work_sizes(fs) -> dict[str, int]:
    """The largest arg/res/iw/w work of the functions ``fs`` (at least 1 each: C arrays are never empty)."""
    return {k: max(1, max(int(getattr(f, f"sz_{k}")()) for f in fs)) for k in ("arg", "res", "iw", "w")}
