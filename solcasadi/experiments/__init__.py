"""The paper's experiments: every result of its Section 4, built on the package, apart from it.

- :mod:`~solcasadi.experiments.reproduce`: the four benchmarks, the LQR comparison, Table 1,
  J* and the figures into one folder (``solcasadi reproduce``).
- :mod:`~solcasadi.experiments.table1`: the paper's Table 1 (identification).
- :mod:`~solcasadi.experiments.optimum`: J*, the optimal open-loop cost (IPOPT).

Nothing in the package imports from here.  The functions users run on their own systems
are in :mod:`solcasadi.runs`.
"""
