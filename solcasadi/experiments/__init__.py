"""Experiments: the measurements built on the core, apart from it.

Nothing in the core (bases, problem, identification, controller, P update,
simulation) imports from here.  These modules run the benchmarks and report on
them:

- :mod:`~solcasadi.experiments.runner`: learning runs, frozen re-runs, LQR
  comparison and seeded sweeps of a :class:`~solcasadi.systems.System`.
- :mod:`~solcasadi.experiments.reproduce`: every result of the paper's Section 4.
- :mod:`~solcasadi.experiments.table1`: the paper's Table 1 (identification).
- :mod:`~solcasadi.experiments.optimum`: J*, the optimal open-loop cost (IPOPT).
- :mod:`~solcasadi.experiments.robustness`: noise, faults and actuator limits.
- :mod:`~solcasadi.experiments.bench`: speed of the online loop against numpy.
- :mod:`~solcasadi.experiments.codegen_bench`: size and speed of the generated C.

The functions behind ``solcasadi run``, ``compare-lqr`` and ``sweep``, and the
frozen re-run, are importable from here; each takes a System, a benchmark name
or ``FILE.py:NAME``.
"""

from .runner import (FrozenRun, LearningRun, LQRComparison, compare_lqr, cost_ratio, run_closed_loop,
                     run_frozen, run_learning, sweep)

__all__ = ["run_learning", "run_frozen", "run_closed_loop", "compare_lqr", "sweep", "cost_ratio",
           "LearningRun", "FrozenRun", "LQRComparison"]
