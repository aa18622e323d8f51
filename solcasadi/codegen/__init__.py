"""Embedded C for the whole online SOL step: CasADi-generated functions, dense kernels and a C99 driver.

:func:`render` turns a :class:`~solcasadi.problem.SOLProblem` and its
:class:`~solcasadi.controller.SOLSettings` into a set of C files (returned as
strings, written by :func:`generate`):

``PREFIX_funcs.c/.h``
    CasADi's code generator (``casadi.CodeGenerator``) on what is symbolic and sparse:
    Φ, ∂Φ/∂x (its nonzeros), Θ and the model prediction, each named ``PREFIX_<function>``
    (acados style); with ``p_update=SampledData()`` also the sampled-data law of :mod:`solcasadi.sampled`
    (``sd_base`` … ``sd_law``).
``PREFIX_kernels.c/.h``
    The P update and the law (:mod:`~solcasadi.codegen.kernels`): dense kernels, loops over
    data with the sizes as constants, so the code does not grow with p.
    The Python controller compiles and calls the same file (``native=True``).
``PREFIX_sol.h/.c``
    A C99 driver: ``PREFIX_sol_step`` does what
    :meth:`SOLController.step <solcasadi.controller.SOLController.step>` does
    (derivative pairing, admission, the database's normal equations updated per sample,
    STLSQ with a small Cholesky on the active set, spread over samples when a fit is
    larger than :data:`solcasadi.identify.FIT_BUDGET`, the bounded RK4 P update with its
    retry and reset, saturation, multisine exploration, never a non-finite u).
    Everything lives in one fixed-size struct: no malloc, no mutable globals, the real
    type is ``casadi_real`` (double by default, ``-Dcasadi_real=float`` for single precision).
``Makefile``
    Builds the objects with ``-std=c99 -O3 -ffp-contract=fast -Wall -Wextra -Werror
    -pedantic`` plus ``ARCH`` (``-march=native`` when the compiler accepts it; ``make
    ARCH=`` for portable code); ``make REAL=float`` for single precision.
``PREFIX_plant.c/.h``, ``main.c``, ``bench.c``
    When a plant is given: the plant's RK4 step (same ZOH as
    :func:`solcasadi.simulate.simulate`), an example closed loop printing the
    trajectory as CSV (``make run``), and a timing program (``make bench``).

Optional code has one mechanism: every template holds all of its variants, and the
context (:mod:`~solcasadi.codegen.context`) gives one 0/1 flag per choice of a settings
component (``PREFIX_DB_FIFO``, ``PREFIX_PU_SAMPLED``, ``PREFIX_LAW_TANH``, ``HAS_DOMAIN``, ...),
which the C tests with ``#if`` and the Makefile with ``ifeq``.  Python never picks pieces of
C text; it fills placeholders with numbers, names and these flags.

The output depends only on its inputs (no time stamps, no paths), so
``generated/SYSTEM`` can be checked byte for byte against :func:`render_system`.

Layout of this package: :mod:`~solcasadi.codegen.functions` (the CasADi
functions and CasADi's C), :mod:`~solcasadi.codegen.kernels` (the P update's C),
:mod:`~solcasadi.codegen.context` (every value the templates need),
:mod:`~solcasadi.codegen.renderer` (fills the template files of
``solcasadi/codegen/templates``, shipped as package data),
:mod:`~solcasadi.codegen.support` (the settings the C implements),
:mod:`~solcasadi.codegen.build` (:func:`render`, :func:`generate`) and
:mod:`~solcasadi.codegen.measure` (:func:`state_size`, the struct's bytes by compiling).
``python -m solcasadi.codegen SYSTEM`` is ``solcasadi codegen SYSTEM``.
"""

from .build import generate, generate_system, render, render_system
from .context import MAKEFILE_CFLAGS
from .functions import FUNCTIONS, controller_functions
from .measure import state_size
from .support import unsupported_settings

__all__ = ["render", "render_system", "generate", "generate_system", "unsupported_settings",
           "controller_functions", "state_size", "FUNCTIONS", "MAKEFILE_CFLAGS"]
