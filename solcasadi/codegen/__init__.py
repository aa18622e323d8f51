"""Embedded C for the whole online SOL step: CasADi-generated functions plus a C99 driver.

:func:`render` turns a :class:`~solcasadi.problem.SOLProblem` and its
:class:`~solcasadi.controller.SOLSettings` into a set of C files (returned as
strings, written by :func:`generate`):

``PREFIX_funcs.c/.h``
    CasADi's code generator (``casadi.CodeGenerator``) on Φ, ∂Φ/∂x, Θ, the model
    prediction, the P-ODE right-hand side, the control law, V, one RK4 step of P
    and the control update ``sol_update``, each named ``PREFIX_<function>``
    (acados style).  The RK4 step is an MX function that *calls* the SX
    right-hand side four times, so the code grows with one RHS, not four.
    With ``p_method='exact'`` also the exact P update of :mod:`solcasadi.pupdate`
    (``p_exact_base``, ``p_double``, ``p_exact_apply``), which the driver then
    calls instead of the RK4 substeps; with ``law='sampled'`` the sampled-data
    law of :mod:`solcasadi.sampled` (``sd_base`` … ``sd_law``), which replaces the
    P update and the law.  The default output does not change.
``PREFIX_sol.h/.c``
    A hand-written-by-template C99 driver: ``PREFIX_sol_step`` does what
    :meth:`SOLController.step <solcasadi.controller.SOLController.step>` does
    (derivative pairing, admission, FIFO database with normal equations updated
    per sample, STLSQ with a small Cholesky on the active set, P RK4 with the
    stiff retry and reset, saturation, multisine exploration, never a
    non-finite u).  Everything lives in one fixed-size struct: no malloc, no
    mutable globals, the real type is ``casadi_real`` (double by default,
    ``-Dcasadi_real=float`` for single precision).
``Makefile``
    Builds the objects with ``-std=c99 -O3 -ffp-contract=fast -Wall -Wextra -Werror
    -pedantic`` plus ``ARCH`` (``-march=native`` when the compiler accepts it; ``make
    ARCH=`` for portable code); ``make REAL=float`` for single precision.
``PREFIX_plant.c/.h``, ``main.c``, ``bench.c``
    When a plant is given: the plant's RK4 step (same ZOH as
    :func:`solcasadi.simulate.simulate`), an example closed loop printing the
    trajectory as CSV (``make run``), and a timing program (``make bench``).

The output depends only on its inputs (no time stamps, no paths), so
``generated/SYSTEM`` can be checked byte for byte against :func:`render_system`.

Layout of this package: :mod:`~solcasadi.codegen.functions` (the CasADi
functions and CasADi's C), :mod:`~solcasadi.codegen.context` (every value the
templates need), :mod:`~solcasadi.codegen.renderer` (fills the template files of
``solcasadi/codegen/templates``, shipped as package data),
:mod:`~solcasadi.codegen.support` (the settings the C implements),
:mod:`~solcasadi.codegen.build` (:func:`render`, :func:`generate`) and
:mod:`~solcasadi.codegen.measure` (:func:`state_size`, the struct's bytes by compiling).
``python -m solcasadi.codegen SYSTEM`` is ``solcasadi codegen SYSTEM``.
"""

from .build import generate, generate_system, render, render_system
from .context import MAKEFILE_CFLAGS
from .functions import EXPAND_RK4_MAX_P, FUNCTIONS, controller_functions
from .measure import state_size
from .support import unsupported_settings

__all__ = ["render", "render_system", "generate", "generate_system", "unsupported_settings",
           "controller_functions", "state_size", "FUNCTIONS", "MAKEFILE_CFLAGS", "EXPAND_RK4_MAX_P"]
