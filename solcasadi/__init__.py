"""solcasadi: Structured Online Learning (Farsi & Liu, IFAC 2020) with CasADi.

Write a plant and a few bases; get an online-learning optimal controller, the
LQR comparison, plots and C code.  Start from :class:`SOLProblem` and
:class:`SOLController` in your own loop, or from a :class:`System` (a benchmark of
:mod:`solcasadi.systems` or your own) with :func:`run_learning`, :func:`compare_lqr`
and :func:`sweep`.
"""

#: The one place of the version (pyproject.toml reads it; the generated C prints it).
__version__ = "0.7.0"

from . import bases, readable, settings
from .bases import Bases
from .controller import SOLController
from .exceptions import (ArgumentError, BasisError, DimensionError, NumericalError,
                         ParameterError, SolcasadiError, SystemFileError, UnknownSystemError)
from . import gym  # noqa: E402  (gymnasium itself is imported only when an env is driven)
from .problem import SOLProblem
from .runs import compare_lqr, run_closed_loop, run_frozen, run_learning, sweep
from .settings import SOLSettings
from .simulate import Plant, Trajectory, regulation, simulate
from .suggest import suggest_settings
from .systems import System, get_system, load_system

__all__ = [
    "bases", "readable", "settings", "gym", "Bases", "SOLProblem", "SOLController", "SOLSettings", "Plant",
    "Trajectory", "simulate", "regulation", "System", "get_system", "load_system", "suggest_settings",
    "run_learning", "run_frozen", "run_closed_loop", "compare_lqr", "sweep",
    "SolcasadiError", "DimensionError", "ParameterError", "ArgumentError", "BasisError", "UnknownSystemError",
    "SystemFileError", "NumericalError",
]
