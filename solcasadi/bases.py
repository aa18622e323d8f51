"""Symbolic basis sets Φ(x) over a CasADi SX state.

A :class:`Bases` holds scalar CasADi expressions of the state ``x = [x1, ..., xn]``
together with readable names, so identified equations and value functions print
like the paper's (``sin(x1)``, ``x1*x3``, ``x2^2``).  Basis sets compose with ``+``
(duplicates are dropped, first occurrence wins) and ∂Φ/∂x comes from
``casadi.jacobian``.

Builders for the paper's families::

    >>> from solcasadi import bases as B
    >>> phi = B.constant(2) + B.linear(2) + B.sin(2)
    >>> phi.names
    ['1', 'x1', 'x2', 'sin(x1)', 'sin(x2)']

Any expression a user writes works too::

    >>> x = B.state(2)
    >>> phi2 = phi + B.custom([x[0] * casadi.cos(x[1])])
"""

from __future__ import annotations

import itertools
from collections import Counter
from numbers import Integral
from typing import Iterable, Sequence

import casadi as ca

from .exceptions import ArgumentError, BasisError

__all__ = [
    "Bases",
    "state",
    "constant",
    "linear",
    "power",
    "monomials",
    "monomial",
    "cross",
    "sin",
    "cos",
    "custom",
]

_STATES: dict[int, ca.SX] = {}


def _check_n(n) -> int:
    if isinstance(n, bool) or not isinstance(n, Integral):
        raise ArgumentError(f"n must be a positive int (the state dimension), got {n!r}")
    if n < 1:
        raise BasisError(f"n must be >= 1 (the state dimension), got {n}")
    return int(n)


def state(n: int) -> ca.SX:
    """The canonical symbolic state ``[x1, ..., xn]`` (an n×1 SX) shared by all bases of dimension n.

    Build custom bases from these symbols so that their names read ``x1``, ``x2``...
    """
    n = _check_n(n)
    if n not in _STATES:
        _STATES[n] = ca.vertcat(*[ca.SX.sym(f"x{i + 1}") for i in range(n)])
    return _STATES[n]


def _monomial_name(exps: tuple[int, ...]) -> str:
    parts = []
    for i, e in enumerate(exps):
        if e == 1:
            parts.append(f"x{i + 1}")
        elif e > 1:
            parts.append(f"x{i + 1}^{e}")
    return "*".join(parts) if parts else "1"


class Bases:
    """An ordered set of scalar basis functions Φ(x) of an n-dimensional state.

    Parameters
    ----------
    n : int
        State dimension.
    exprs : sequence of casadi.SX
        Scalar expressions in the canonical state :func:`state(n) <state>`.
    names : sequence of str
        Readable names, one per expression.
    monomials : sequence of (tuple of int or None), optional
        Exponent vector for bases that are monomials (used to merge like terms
        when printing V(x)); None for other bases.

    Notes
    -----
    Use the builders (:func:`constant`, :func:`linear`, :func:`power`, :func:`cross`,
    :func:`monomial`, :func:`sin`, :func:`cos`, :func:`custom`) rather than this constructor.
    """

    def __init__(self, n: int, exprs: Sequence[ca.SX], names: Sequence[str],
                 monomials: Sequence[tuple[int, ...] | None] | None = None):
        self.n = _check_n(n)
        exprs = list(exprs)
        names = [str(s) for s in names]
        if monomials is None:
            monomials = [None] * len(exprs)
        monomials = list(monomials)
        if not (len(exprs) == len(names) == len(monomials)):
            raise BasisError(
                f"exprs, names and monomials must have the same length, got "
                f"{len(exprs)}, {len(names)} and {len(monomials)}")
        x = state(self.n)
        xnames = {str(v) for v in ca.symvar(x)}
        xnodes = {xi.element_hash() for xi in ca.vertsplit(x)}      # the state's symbols, by node
        for e, name in zip(exprs, names):
            if not isinstance(e, ca.SX) or e.numel() != 1:
                raise BasisError(f"basis {name!r} must be a scalar casadi.SX expression, got {e!r}")
            bad = [str(v) for v in ca.symvar(e) if v.element_hash() not in xnodes]
            if bad:
                raise BasisError(
                    f"basis {name!r} depends on symbols {bad} that are not the state "
                    f"{sorted(xnames)}; build it from solcasadi.bases.state({self.n})")
        self.exprs = exprs
        self.names = names
        self.monomials = monomials

    # --- container behaviour -------------------------------------------------
    @property
    def p(self) -> int:
        """Number of bases."""
        return len(self.exprs)

    def __len__(self) -> int:
        return self.p

    def __iter__(self):
        return iter(self.names)

    def __repr__(self) -> str:
        return f"Bases(n={self.n}, p={self.p}: {', '.join(self.names)})"

    def __add__(self, other: "Bases") -> "Bases":
        if not isinstance(other, Bases):
            return NotImplemented
        if other.n != self.n:
            raise BasisError(f"cannot add bases of state dimension {self.n} and {other.n}")
        exprs, names, monos = list(self.exprs), list(self.names), list(self.monomials)
        known = {m for m in monos if m is not None}
        for e, name, mono in zip(other.exprs, other.names, other.monomials):
            if mono is not None and mono in known:
                continue                                 # the same monomial: a duplicate
            if any(_same(e, f) for f, fm in zip(exprs, monos) if mono is None or fm is None):
                continue                                 # two distinct monomials are never equal
            if mono is not None:
                known.add(mono)
            exprs.append(e)
            names.append(name)
            monos.append(mono)
        return Bases(self.n, exprs, names, monos)

    # --- symbolic views -------------------------------------------------------
    @property
    def x(self) -> ca.SX:
        """The symbolic state (n×1 SX)."""
        return state(self.n)

    @property
    def phi(self) -> ca.SX:
        """Φ(x) as a p×1 SX."""
        return ca.vertcat(*self.exprs)

    @property
    def jacobian(self) -> ca.SX:
        """∂Φ/∂x as a p×n SX, from ``casadi.jacobian``."""
        return ca.jacobian(self.phi, self.x)

    def function(self, name: str = "phi") -> ca.Function:
        """``casadi.Function`` x -> Φ(x)."""
        return ca.Function(name, [self.x], [self.phi], ["x"], ["phi"])

    def linear_indices(self) -> list[int]:
        """Index of the basis equal to x_i, for each state i.

        Raises
        ------
        BasisError
            If some x_i is not among the bases; Q̄ needs every linear term.
        """
        idx, missing = [], []
        for i, xi in enumerate(ca.vertsplit(self.x)):
            unit = tuple(int(j == i) for j in range(self.n))
            found = [k for k, (e, mono) in enumerate(zip(self.exprs, self.monomials))
                     if (mono == unit if mono is not None else _same(e, xi))]
            if found:
                idx.append(found[0])
            else:
                missing.append(f"x{i + 1}")
        if missing:
            raise BasisError(
                f"the bases lack the linear term(s) {missing}: the cost x'Qx is placed on the "
                f"linear bases, so every state must appear; add solcasadi.bases.linear({self.n})")
        return idx

    # --- readable names of products (for V(x)) -------------------------------
    def product_key(self, i: int, j: int) -> tuple:
        """A key that identifies the product Φ_i Φ_j up to reordering (merges x1*x2 with x2*x1)."""
        mono = [0] * self.n
        other: Counter = Counter()
        for k in (i, j):
            m = self.monomials[k]
            if m is not None:
                mono = [a + b for a, b in zip(mono, m)]
            else:
                other[self.names[k]] += 1
        return (tuple(mono), tuple(sorted(other.items())))

    @staticmethod
    def key_name(key: tuple) -> str:
        """Readable name of a :meth:`product_key`."""
        mono, other = key
        parts = [f"{name}^{c}" if c > 1 else name for name, c in other]
        mname = _monomial_name(mono)
        if mname != "1" or not parts:
            parts.append(mname)
        parts = [s for s in parts if s != "1"] or ["1"]
        return "*".join(parts)


def _same(a: ca.SX, b: ca.SX) -> bool:
    if a.is_constant() and b.is_constant():
        return float(ca.DM(a)) == float(ca.DM(b))
    return bool(ca.is_equal(ca.simplify(a), ca.simplify(b), 20))


def _indices(n: int, which: Iterable[int] | None) -> list[int]:
    if which is None:
        return list(range(n))
    if isinstance(which, (str, bytes)) or not isinstance(which, Iterable):
        raise BasisError(f"which must be a sequence of state indices 0..{n - 1}, got {which!r}")
    out = []
    for i in which:
        if isinstance(i, bool) or not isinstance(i, Integral) or not 0 <= i < n:
            raise BasisError(f"state index {i!r} out of range for n={n} (use 0..{n - 1})")
        out.append(int(i))
    if not out:
        raise BasisError(f"which selects no state; give at least one index in 0..{n - 1} (or None for all)")
    return out


def constant(n: int) -> Bases:
    """The constant basis ``1``."""
    n = _check_n(n)
    return Bases(n, [ca.SX(1)], ["1"], [(0,) * n])


def linear(n: int) -> Bases:
    """The linear bases ``x1, ..., xn``."""
    return power(n, 1)


def power(n: int, k: int, which: Iterable[int] | None = None) -> Bases:
    """Component-wise powers ``x_i^k`` (the paper's x², x³), for states ``which`` (default all)."""
    n = _check_n(n)
    if isinstance(k, bool) or not isinstance(k, Integral) or k < 0:
        raise BasisError(f"power k must be an int >= 0, got {k!r}")
    if k == 0:
        return constant(n)
    x = state(n)
    exprs, names, monos = [], [], []
    for i in _indices(n, which):
        e = [0] * n
        e[i] = k
        exprs.append(x[i] ** k if k > 1 else x[i])
        names.append(_monomial_name(tuple(e)))
        monos.append(tuple(e))
    return Bases(n, exprs, names, monos)


def monomials(n: int, degrees: Iterable[int]) -> Bases:
    """Component-wise powers for every degree in ``degrees`` (e.g. ``(0, 1, 2, 3)``)."""
    out = None
    for d in degrees:
        b = power(n, d)
        out = b if out is None else out + b
    if out is None:
        raise BasisError("monomials needs at least one degree")
    return out


def monomial(n: int, *exponents: Sequence[int]) -> Bases:
    """The monomials with the given exponent tuples, one basis each.

    ``monomial(6, (0, 1, 0, 0, 2, 0))`` is ``x2*x5^2``; each tuple has n
    non-negative ints, not all 0 (the constant is :func:`constant`).  The names and
    the merging of like terms in value functions are those of :func:`power` and
    :func:`cross`, which build special cases of these.
    """
    n = _check_n(n)
    if not exponents:
        raise BasisError("monomial needs at least one exponent tuple")
    x = state(n)
    exprs, names, monos = [], [], []
    for exps in exponents:
        exps = tuple(exps)
        if (len(exps) != n or any(isinstance(e, bool) or not isinstance(e, Integral) or e < 0 for e in exps)
                or not any(exps)):
            raise BasisError(f"monomial exponents must be {n} ints >= 0, not all 0, got {exps!r}")
        expr = ca.SX(1)
        for i, e in enumerate(exps):
            if e:
                expr = expr * (x[i] ** e if e > 1 else x[i])
        exprs.append(expr)
        names.append(_monomial_name(exps))
        monos.append(tuple(int(e) for e in exps))
    return Bases(n, exprs, names, monos)


def cross(n: int, degree: int = 2) -> Bases:
    """Products of ``degree`` distinct states, ``x_i*x_j`` with i < j (the paper's x_i x_j, i ≠ j)."""
    n = _check_n(n)
    if isinstance(degree, bool) or not isinstance(degree, Integral) or degree < 2:
        raise BasisError(f"cross degree must be an int >= 2, got {degree!r}")
    if degree > n:
        raise BasisError(f"cross products of degree {degree} need n >= {degree}, got n={n}")
    x = state(n)
    exprs, names, monos = [], [], []
    for combo in itertools.combinations(range(n), degree):
        e = [0] * n
        expr = ca.SX(1)
        for i in combo:
            e[i] = 1
            expr = expr * x[i]
        exprs.append(expr)
        names.append(_monomial_name(tuple(e)))
        monos.append(tuple(e))
    return Bases(n, exprs, names, monos)


def _unary(n: int, fun, fname: str, which) -> Bases:
    n = _check_n(n)
    x = state(n)
    idx = _indices(n, which)
    return Bases(n, [fun(x[i]) for i in idx], [f"{fname}(x{i + 1})" for i in idx])


def sin(n: int, which: Iterable[int] | None = None) -> Bases:
    """Component-wise ``sin(x_i)`` for states ``which`` (default all)."""
    return _unary(n, ca.sin, "sin", which)


def cos(n: int, which: Iterable[int] | None = None) -> Bases:
    """Component-wise ``cos(x_i)`` for states ``which`` (default all)."""
    return _unary(n, ca.cos, "cos", which)


def custom(exprs: Sequence[ca.SX] | ca.SX, names: Sequence[str] | None = None,
           x: ca.SX | None = None) -> Bases:
    """Bases from expressions the user writes.

    Parameters
    ----------
    exprs : casadi.SX or sequence of scalar casadi.SX
        Expressions of the state.  Write them in :func:`state(n) <state>`, or in
        your own symbol ``x`` and pass it (it is substituted by the canonical state).
    names : sequence of str, optional
        Readable names; by default CasADi's printed form (e.g. ``(x1*cos(x2))``).
    x : casadi.SX, optional
        The n×1 symbol the expressions are written in, if it is not ``state(n)``.
    """
    if isinstance(exprs, ca.SX):
        exprs = ca.vertsplit(ca.vec(exprs))
    exprs = list(exprs)
    if not exprs:
        raise BasisError("custom needs at least one expression")
    for e in exprs:
        if not isinstance(e, ca.SX):
            raise ArgumentError(f"custom bases must be casadi.SX expressions, got {type(e).__name__}")
    if x is None:
        used = [v for e in exprs for v in ca.symvar(e)]
        n = next((k for k, xs in sorted(_STATES.items())
                  if all(any(ca.is_equal(v, xi) for xi in ca.vertsplit(xs)) for v in used)), None)
        if n is None or not used:
            raise BasisError(
                "cannot tell which state these expressions are written in; build them from "
                "solcasadi.bases.state(n), or pass your own symbol as x=")
    else:
        if not isinstance(x, ca.SX) or not x.is_column() or not x.is_valid_input():
            raise ArgumentError("x must be an n×1 purely symbolic casadi.SX (e.g. casadi.SX.sym('x', n))")
        n = x.numel()
        exprs = [ca.substitute(e, x, state(n)) for e in exprs]
    if names is None:
        names = [str(e) for e in exprs]
    names = list(names)
    if len(names) != len(exprs):
        raise BasisError(f"custom got {len(exprs)} expressions but {len(names)} names")
    return Bases(n, exprs, names)
