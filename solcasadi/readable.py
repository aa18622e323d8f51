"""Identified equations and value functions in the paper's readable form.

``ẋ2 = -0.995 x2 - 19.665 sin(x1) + 40.098 u`` and
``V(x) = 1.974 x1^2 - 0.058 x1*x2 + ...``; also as LaTeX.
"""

from __future__ import annotations

import re

import numpy as np

from .bases import Bases

__all__ = ["equations", "value_function", "value_terms", "equation_terms"]


def _input_name(j: int, m: int) -> str:
    return "u" if m == 1 else f"u{j + 1}"


def equation_terms(bases: Bases, m: int, Xi: np.ndarray) -> list[list[tuple[float, str]]]:
    """Per state, the (coefficient, term name) pairs of the nonzero entries of Ξ."""
    p = bases.p
    out = []
    for i in range(bases.n):
        terms = []
        for k in range(Xi.shape[1]):
            c = float(Xi[i, k])
            if c == 0.0:
                continue
            block, b = divmod(k, p)
            name = bases.names[b]
            if block > 0:
                uname = _input_name(block - 1, m)
                name = uname if name == "1" else f"{name}*{uname}"
            terms.append((c, name))
        out.append(terms)
    return out


def value_terms(bases: Bases, P: np.ndarray, tol: float = 0.0) -> list[tuple[float, str]]:
    """(coefficient, term name) pairs of V = Φ'PΦ with like terms merged (x1*x2 = x2*x1)."""
    acc: dict[tuple, float] = {}
    order: list[tuple] = []
    p = bases.p
    for i in range(p):
        for j in range(i, p):
            c = P[i, j] if i == j else P[i, j] + P[j, i]
            key = bases.product_key(i, j)
            if key not in acc:
                acc[key] = 0.0
                order.append(key)
            acc[key] += float(c)
    return [(acc[k], Bases.key_name(k)) for k in order if abs(acc[k]) > tol]


def _join(terms: list[tuple[float, str]], precision: int, latex: bool = False) -> str:
    parts = []
    for c, name in terms:
        s = f"{abs(c):.{precision}f}"
        if float(s) == 0.0:
            continue
        if latex:
            name = _latex_name(name)
            body = s if name == "1" else f"{s}{name}"
        else:
            body = s if name == "1" else f"{s} {name}"
        sign = "-" if c < 0 else "+"
        parts.append((sign, body))
    if not parts:
        return "0"
    first_sign, first = parts[0]
    text = ("-" if first_sign == "-" else "") + first
    for sign, body in parts[1:]:
        text += f" {sign} {body}"
    return text


def equations(bases: Bases, m: int, Xi: np.ndarray, precision: int = 3, latex: bool = False) -> list[str]:
    """The identified model as readable equations, one per state.

    Examples
    --------
    ``['ẋ1 = -1.000 x2', 'ẋ2 = -1.000 x2 - 19.600 sin(x1) + 40.000 u']``
    """
    out = []
    for i, terms in enumerate(equation_terms(bases, m, Xi)):
        rhs = _join(terms, precision, latex)
        out.append(f"\\dot{{x}}_{{{i + 1}}} = {rhs}" if latex else f"ẋ{i + 1} = {rhs}")
    return out


def value_function(bases: Bases, P: np.ndarray, precision: int = 3, latex: bool = False) -> str:
    """V(x) = Φ'PΦ as a readable sum of terms."""
    rhs = _join(value_terms(bases, P), precision, latex)
    return f"V(x) = {rhs}"


def _latex_name(name: str) -> str:
    s = re.sub(r"x(\d+)", r"x_{\1}", name)
    s = re.sub(r"u(\d+)", r"u_{\1}", s)
    s = re.sub(r"\b(sin|cos|tan|exp|tanh)\(", r"\\\1(", s)
    s = re.sub(r"\^(\d+)", r"^{\1}", s)
    # the paper's \sin^2(x_1), not \sin(x_1)^2
    s = re.sub(r"\\(sin|cos|tan|exp|tanh)(\(x_\{\d+\}\))\^\{(\d+)\}", r"\\\1^{\3}\2", s)
    return s.replace("*", "")
