"""solcasadi's exception types.

Each refines the builtin it means, so users can catch either the solcasadi
type or the builtin (the python-control convention)::

    try:
        SOLProblem(bases, m=1, Q=Q, R=-1)
    except ValueError:          # or solcasadi.ParameterError, or SolcasadiError
        ...
"""

__all__ = [
    "SolcasadiError",
    "DimensionError",
    "ParameterError",
    "ArgumentError",
    "BasisError",
    "UnknownSystemError",
    "SystemFileError",
    "NumericalError",
]


class SolcasadiError(Exception):
    """Base class of every error solcasadi raises on purpose."""


class DimensionError(SolcasadiError, ValueError):
    """An array argument has the wrong shape (names the argument and the shape expected)."""


class ParameterError(SolcasadiError, ValueError):
    """An argument has the right shape but a value that cannot work (R <= 0, NaN state, ...)."""


class ArgumentError(SolcasadiError, TypeError):
    """An argument has the wrong type."""


class BasisError(SolcasadiError, ValueError):
    """A basis set cannot be used (no linear term for a state, not a function of the state, ...)."""


class UnknownSystemError(SolcasadiError, LookupError):
    """A benchmark system name that solcasadi does not know."""


class SystemFileError(SolcasadiError, ImportError):
    """A user's system file (``FILE.py:NAME``) cannot give its system: the file is missing,
    importing it raises, NAME is not in it, or calling NAME raises."""


class NumericalError(SolcasadiError, ArithmeticError):
    """A computation produced non-finite values and could not recover."""

