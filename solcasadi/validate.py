"""Argument checks shared by every module: one message per bad argument, one exception per kind.

A value of the wrong type raises :class:`~solcasadi.exceptions.ArgumentError`, of the
wrong shape :class:`~solcasadi.exceptions.DimensionError`, and a value that has the right
type and shape but cannot work (NaN, out of range, outside a box) raises
:class:`~solcasadi.exceptions.ParameterError`.  Every message starts with the argument's
name.
"""

from __future__ import annotations

import math
from numbers import Integral, Real

import numpy as np

from .exceptions import ArgumentError, DimensionError, ParameterError

__all__ = ["vector", "matrix", "number", "integer", "inside_box", "all_finite"]


def _array(name, value):
    try:
        return np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise ArgumentError(f"{name} must be numeric, got {value!r}") from None


def all_finite(a: np.ndarray) -> bool:
    """Whether every entry of the float array ``a`` is finite.

    For the few entries of a state or an input, Python's ``math.isfinite`` over the list is
    several times faster than ``np.isfinite(a).all()`` (numpy's per-call overhead dominates).
    """
    return all(map(math.isfinite, a.ravel().tolist()))


def vector(name: str, value, n: int, finite: bool = True) -> np.ndarray:
    """``value`` as a float vector of length ``n`` (a column (n, 1) is accepted)."""
    a = _array(name, value)
    if a.shape != (n,):
        if a.shape != (n, 1):
            raise DimensionError(f"{name} must have {n} entries, got shape {a.shape}")
        a = a.reshape(n)
    if finite and not all_finite(a):
        raise ParameterError(f"{name} must be finite, got {a}")
    return a


def matrix(name: str, value, shape: tuple) -> np.ndarray:
    """``value`` as a finite float matrix of ``shape`` (a scalar for a 1×1 shape)."""
    a = _array(name, value)
    if a.ndim == 0 and shape == (1, 1):
        a = a.reshape(1, 1)
    if a.shape != shape:
        raise DimensionError(f"{name} must have shape {shape}, got {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ParameterError(f"{name} must be finite, got {a}")
    return a


def number(name: str, value, low: float | None = None, strict: bool = False) -> float:
    """``value`` as a finite float, at least ``low`` (above it with ``strict``)."""
    if isinstance(value, bool) or not isinstance(value, (Real, np.floating, np.integer)):
        raise ArgumentError(f"{name} must be a number, got {type(value).__name__} {value!r}")
    v = float(value)
    if not math.isfinite(v):
        raise ParameterError(f"{name} must be a finite number, got {value!r}")
    if low is not None and (v <= low if strict else v < low):
        raise ParameterError(f"{name} must be {'>' if strict else '>='} {low:g}, got {value!r}")
    return v


def integer(name: str, value, low: int | None = None) -> int:
    """``value`` as an int, at least ``low``."""
    if isinstance(value, bool) or not isinstance(value, (Integral, np.integer)):
        raise ArgumentError(f"{name} must be an integer, got {type(value).__name__} {value!r}")
    if low is not None and value < low:
        raise ParameterError(f"{name} must be an integer >= {low}, got {value!r}")
    return int(value)


def inside_box(name: str, x: np.ndarray, low: np.ndarray, high: np.ndarray, box: str = "the domain D") -> None:
    """Raise naming the first component of ``x`` outside [low, high] and the bound it breaks."""
    for i, (v, lo, hi) in enumerate(zip(x, low, high)):
        if v < lo:
            raise ParameterError(f"{name}[{i}] = {v:g} is below {box}'s lower bound {lo:g}")
        if v > hi:
            raise ParameterError(f"{name}[{i}] = {v:g} is above {box}'s upper bound {hi:g}")
