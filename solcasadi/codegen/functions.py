"""The controller's CasADi functions and their C from ``casadi.CodeGenerator``.

CasADi generates what is symbolic and sparse: Φ, ∂Φ/∂x (its nonzeros), Θ and the model
prediction, each named ``PREFIX_<function>`` (acados style), and with the sampled-data law
its functions (:func:`solcasadi.sampled.sampled_functions`).  The
P update's dense kernels are a template (:mod:`~solcasadi.codegen.kernels`).
:func:`casadi_sources` turns a list of functions into ``NAME.c``/``NAME.h``.
"""

from __future__ import annotations

import os
import re
import tempfile

import casadi as ca

from ..problem import SOLProblem
from ..sampled import SAMPLED_FUNCTIONS, sampled_functions
from .kernels import basis_functions

__all__ = ["FUNCTIONS", "controller_functions", "renamed_sx", "casadi_sources", "work_sizes", "function_names"]

#: The CasADi functions generated for every controller, in file order.
FUNCTIONS = ("phi", "dphi", "theta", "model")


def function_names(problem: SOLProblem, sampled: bool = False) -> tuple[str, ...]:
    """The short names of the generated CasADi functions, in file order."""
    return FUNCTIONS + (SAMPLED_FUNCTIONS if sampled else ())


def renamed_sx(f: ca.Function, name: str) -> ca.Function:
    """The same SX function under another name (re-evaluated symbolically: identical operations)."""
    xin = f.sx_in()
    return ca.Function(name, xin, f.call(xin), f.name_in(), f.name_out())


def controller_functions(problem: SOLProblem, prefix: str, hold: float | None = None) -> dict[str, ca.Function]:
    """The controller's CasADi functions named ``prefix_<name>``, keyed by the short name
    (:func:`function_names`); with ``hold`` (the hold interval T of the sampled-data law) also
    its functions."""
    fs = {f.name()[len(prefix) + 1:]: f for f in basis_functions(problem, prefix)}
    fs["theta"] = renamed_sx(problem.theta, f"{prefix}_theta")
    fs["model"] = renamed_sx(problem.model, f"{prefix}_model")
    if hold is not None:
        fs.update(sampled_functions(problem, hold, f"{prefix}_"))
    return fs


def _void_unused_params(code: str) -> str:
    """Mark with ``SOLCASADI_UNUSED(arg);`` the parameters a generated function body never reads.

    CasADi's entry points share one signature (arg, res, iw, w, mem) whether or not they use
    every argument, which ``-Wextra -Werror`` rejects; the macro (``(void)`` of its argument,
    defined in the prelude ``templates/funcs_prelude.c.in``) changes nothing else.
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
            out.append("  " + " ".join(f"SOLCASADI_UNUSED({p});" for p in unused))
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
    out[f"{name}.c"] = _prelude(_void_unused_params(out[f"{name}.c"]))
    return out


def _prelude(text: str) -> str:
    """Insert, after CasADi's casadi_real default (its exact lines: ``templates/casadi_real_default.c.in``),
    the prelude of a float build's math and of the unused-parameter macro."""
    from .renderer import fill, template_text
    default = template_text("casadi_real_default.c.in")
    if text.count(default) != 1:
        raise RuntimeError("CasADi's generated C no longer has the casadi_real default this code expects")
    return text.replace(default, default + fill("funcs_prelude.c.in", {}))


def work_sizes(fs) -> dict[str, int]:
    """The largest arg/res/iw/w work of the functions ``fs`` (at least 1 each: C arrays are never empty)."""
    return {k: max(1, max(int(getattr(f, f"sz_{k}")()) for f in fs)) for k in ("arg", "res", "iw", "w")}
