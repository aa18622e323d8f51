"""Render the whole generated folder: CasADi's functions, the C99 driver, the example, the Makefile."""

from __future__ import annotations

import os
import re
from numbers import Integral

import numpy as np

from ..controller import model_class_columns
from ..prior import as_projection
from ..settings import Measured, SampledData, SOLSettings
from ..exceptions import ArgumentError, ParameterError
from ..problem import SOLProblem
from .context import driver_context, plant_context
from .functions import casadi_sources, controller_functions, function_names, renamed_sx, work_sizes
from .kernels import kernel_files
from ..sampled import SAMPLED_FUNCTIONS
from .renderer import fill
from .support import check_supported

__all__ = ["render", "render_system", "generate", "generate_system"]

_NAME_RE = re.compile(r"^[A-Za-z][A-Za-z0-9_]*$")
#: The CasADi functions whose work the driver's arrays must hold.
#: Shipped with an example: start-up code, linker script, timing wrapper and state-size probe of
#: the Makefile's Cortex-M targets (``make qemu-m4``, ``qemu-m7``, ``qemu-m4-time``, ``arm-size``).
CORTEX_M_FILES = ("cortex_m_startup.c", "cortex_m.ld", "cortex_m_time.c", "cortex_m_size.c")

#: The CasADi functions the driver calls itself (besides the sampled-data law's); the kernels'
#: have their own work arrays.
_DRIVER_CALLS = ("theta",)


def _check_prefix(prefix):
    if not isinstance(prefix, str) or not _NAME_RE.match(prefix):
        raise ArgumentError(f"prefix must be a C identifier (letters, digits, _; starting with a letter), got {prefix!r}")
    return prefix


def render(problem: SOLProblem, settings: SOLSettings | None = None, prefix: str = "sol", plant=None,
           x0=None, duration: float = 10.0, domain=None, P0=None, avoid_stack: bool = False, episodes: int = 16,
           tolerance: float | None = None, initial_set=None, reset_P: bool = True, prior=None,
           prior_box=None) -> dict[str, str]:
    """The C sources of the online SOL controller for ``problem``, as {file name: text}.

    Parameters
    ----------
    problem : SOLProblem
        Bases, cost, reference and bounds (any user problem).
    settings : SOLSettings, optional
        Tuning of the online loop, baked into the C (default ``SOLSettings()``).
        The exploration frequencies and phases are drawn from ``settings.seed``
        exactly as :class:`~solcasadi.exploration.Multisine` draws them.
    prefix : str
        C name prefix: functions are ``prefix_phi``, ..., the driver ``prefix_sol_step``.
    plant : solcasadi.simulate.Plant, optional
        With a plant, also the plant's RK4 step in C, an example ``main.c`` that runs
        the closed loop and prints CSV, a ``bench.c`` and their Makefile targets, and
        the files of the Cortex-M targets (:data:`CORTEX_M_FILES`; see docs/embedded.md).
    x0 : array_like, optional
        Default initial state of the example (default zeros).
    duration : float
        Default run length of the example in seconds.
    domain : (lower, upper), optional
        The example stops when x leaves this box (as :func:`~solcasadi.simulate.simulate`).
    P0 : array_like, shape (p, p), optional
        Initial P (default zeros, as :class:`~solcasadi.controller.SOLController`).
    avoid_stack : bool
        CasADi's ``avoid_stack`` option (work in the caller's arrays, not on the stack).
    episodes : int
        With ``settings.exploration.every_episode``, the number of episodes whose own
        multisine is baked in (default 16; :func:`render_system` uses the
        system's episode count); later episodes run without exploration.
    tolerance : float, optional
        The example's regulation test (‖x − x_ref‖ below it for the last second, as
        :func:`~solcasadi.simulate.regulation`), reported in its ``-q`` summary.
    initial_set : (lower, upper), optional
        The box the example's ``--seed k`` draws x0 from, as ``System.sample_x0(k)``.
    reset_P : bool
        Whether the example's later episodes (``--episodes``) restart P from P0.
    prior, prior_box : optional
        A prior model, as :class:`~solcasadi.controller.SOLController` takes it (a
        callable projected over ``prior_box``, or a
        :class:`~solcasadi.prior.ProjectedPrior`): its projection Ξ₀, Ĝ₀ and
        weight are baked in, the controller starts on Ξ₀ and each fit is drawn
        towards it, as in Python.  Without it the sources are the prior-free ones.

    Returns
    -------
    dict of str to str
    """
    if not isinstance(problem, SOLProblem):
        raise ArgumentError(f"problem must be a SOLProblem, got {type(problem).__name__}")
    s = settings or SOLSettings()
    if not isinstance(s, SOLSettings):
        raise ArgumentError(f"settings must be a SOLSettings, got {type(s).__name__}")
    prefix = _check_prefix(prefix)
    check_supported(s)
    n, m, p = problem.n, problem.m, problem.p
    if P0 is None:
        P0 = np.zeros((p, p))
    P0 = np.asarray(P0, float)
    if P0.shape != (p, p) or not np.all(np.isfinite(P0)):
        raise ParameterError(f"P0 must be a finite ({p}, {p}) array, got shape {P0.shape}")
    if not (isinstance(duration, (int, float)) and duration > 0):
        raise ParameterError(f"duration must be a number > 0, got {duration!r}")

    sampled = isinstance(s.p_update, SampledData)
    fs = controller_functions(problem, prefix, s.control_every * s.h if sampled else None)
    names = function_names(problem, sampled)
    files = casadi_sources(f"{prefix}_funcs", [fs[k] for k in names], avoid_stack)
    files.update(kernel_files(problem, prefix, work_sizes([fs["phi"], fs["dphi"]])))
    calls = _DRIVER_CALLS + tuple(k for k in names if k in SAMPLED_FUNCTIONS)
    projected = as_projection(problem, prior, prior_box, model_class_columns(problem, s))
    vals = driver_context(problem, s, prefix, work_sizes([fs[k] for k in calls]), P0, episodes, projected)
    files[f"{prefix}_sol.h"] = fill("sol.h.in", vals)
    files[f"{prefix}_sol.c"] = fill("sol.c.in", vals)

    if plant is not None:
        pstep = renamed_sx(plant.step, f"{prefix}_plant_rk4")
        if pstep.size1_in(0) != n or pstep.size1_in(1) != m:
            raise ParameterError(f"the plant has {pstep.size1_in(0)} states and {pstep.size1_in(1)} inputs; "
                                 f"the problem has n={n}, m={m}")
        # with derivative 'exact' the example measures ẋ = f(x, u_prev) as simulate(..., exact_derivative=True)
        pxdot = renamed_sx(plant.f, f"{prefix}_plant_f") if isinstance(s.derivative, Measured) else None
        files.update(casadi_sources(f"{prefix}_plant", [pstep] + ([pxdot] if pxdot is not None else []),
                                    avoid_stack))
        x0 = np.zeros(n) if x0 is None else np.asarray(x0, float).reshape(n)
        vals = plant_context(vals, pstep, pxdot, x0, duration, domain, tolerance, initial_set, reset_P)
        files["main.c"] = fill("main.c.in", vals)
        files["bench.c"] = fill("bench.c.in", vals)
        # the Cortex-M targets of the Makefile (make qemu-m4, qemu-m7, ...): start-up, memory map,
        # the timing wrapper and a static state for its size
        for f in CORTEX_M_FILES:
            files[f] = fill(f + ".in", vals)
    files["Makefile"] = fill("Makefile.in", vals)
    return dict(sorted(files.items()))

def render_system(system, seed: int = 0, avoid_stack: bool = False) -> dict[str, str]:
    """:func:`render` for a benchmark of :mod:`solcasadi.systems` (name or System), prefix = its name.

    The example starts from the system's first paper x₀ (else its seeded draw) and runs
    its documented duration inside its domain D; the exploration uses ``seed``.
    """
    from ..systems import System, get_system
    sy = get_system(system) if isinstance(system, str) else system
    if not isinstance(sy, System):
        raise ArgumentError(f"system must be a name or a System, got {type(system).__name__}")
    if isinstance(seed, bool) or not isinstance(seed, Integral) or seed < 0:
        raise ParameterError(f"seed must be an int >= 0, got {seed!r}")
    x0 = sy.paper_x0[0] if sy.paper_x0 else sy.sample_x0(0)
    return render(sy.problem(), sy.settings.with_(seed=int(seed)), prefix=sy.name, plant=sy.plant(),
                  x0=x0, duration=sy.duration, domain=sy.domain, avoid_stack=avoid_stack, episodes=sy.episodes,
                  tolerance=sy.tolerance, initial_set=(sy.initial_low, sy.initial_high), reset_P=sy.reset_P,
                  prior=sy.prior, prior_box=None if sy.prior is None else sy.prior_box())


def _write(files: dict[str, str], out_dir: str) -> list[str]:
    os.makedirs(out_dir, exist_ok=True)
    paths = []
    for name, text in files.items():
        path = os.path.join(out_dir, name)
        with open(path, "w", encoding="utf-8", newline="\n") as fh:
            fh.write(text)
        paths.append(path)
    return paths


def generate(problem: SOLProblem, out_dir: str, settings: SOLSettings | None = None, prefix: str = "sol",
             **kwargs) -> list[str]:
    """Write :func:`render`'s files into ``out_dir``; returns their paths.

    Examples
    --------
    >>> from solcasadi import bases as B, SOLProblem, SOLSettings
    >>> from solcasadi.codegen import generate
    >>> pr = SOLProblem(B.linear(2) + B.sin(2), m=1, Q=[[1, 0], [0, 1]], R=2.0)
    >>> generate(pr, "build/myctrl", SOLSettings().with_(**{"database.capacity": 100}),
    ...          prefix="myctrl")  # doctest: +SKIP
    """
    return _write(render(problem, settings, prefix, **kwargs), out_dir)


def generate_system(system, out_dir: str, seed: int = 0, avoid_stack: bool = False) -> list[str]:
    """Write :func:`render_system`'s files into ``out_dir``; returns their paths."""
    return _write(render_system(system, seed, avoid_stack), out_dir)
