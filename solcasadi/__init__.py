"""solcasadi: Structured Online Learning (Farsi & Liu, IFAC 2020) with CasADi.

Write a plant and a few bases; get an online-learning optimal controller, the
LQR comparison, plots and C code.  Start from :class:`SOLProblem` and
:class:`SOLController`, or from a benchmark in :mod:`solcasadi.systems`.
"""

#: The one place of the version (pyproject.toml reads it; the generated C prints it).
__version__ = "0.6.0"

from . import bases
from .bases import Bases
from .controller import SOLController
from .settings import SOLSettings
from .exceptions import (ArgumentError, BasisError, BasisWarning, DimensionError, NumericalError,
                         ParameterError, SolcasadiError, SystemFileError, UnknownSystemError)
from . import readable
from . import gym  # noqa: E402  (gymnasium itself is imported only when an env is driven)
from .problem import SOLProblem
from .simulate import Plant, Trajectory, regulation, simulate
from .suggest import suggest_settings
from .systems import System, get_system, load_system

__all__ = [
    "bases", "readable", "gym", "Bases", "SOLProblem", "SOLController", "SOLSettings", "Plant", "Trajectory",
    "simulate", "regulation", "System", "get_system", "load_system", "suggest_settings", "SolcasadiError",
    "DimensionError", "ParameterError", "ArgumentError", "BasisError", "UnknownSystemError", "SystemFileError",
    "NumericalError", "BasisWarning",
]
