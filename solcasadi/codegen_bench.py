"""Measure the generated C: lines, object size, compile time, controller memory and step times.

::

    python -m solcasadi.codegen_bench                 # every benchmark in solcasadi.systems
    python -m solcasadi.codegen_bench pendulum --p13  # plus a p = 13 problem (n = 6, Φ = {1, x, x²})

For each problem it renders the C into a temporary folder, compiles the library
objects (``PREFIX_funcs.o``, ``PREFIX_sol.o``) with ``gcc -O2`` and the strict
flags, and runs ``make bench`` (see ``bench.c``).  Times depend on the machine
and its load; the script prints the load average next to them.  The ``--p13``
problem uses the double-pendulum bases and cost with a stand-in linear plant
(a chain of unstable double integrators): its numbers are about the size of the
controller, not about that plant.
"""

from __future__ import annotations

import argparse
import os
import re
import resource
import subprocess
import sys
import tempfile
import time

import casadi as ca
import numpy as np

from .codegen import render, render_system
from .controller import SOLSettings
from .problem import SOLProblem
from .simulate import Plant

__all__ = ["measure", "main"]

STRICT = "-std=c99 -O2 -Wall -Wextra -Werror -pedantic"


def _p13():
    from . import bases as B
    n = 6
    x, u = ca.SX.sym("x", n), ca.SX.sym("u", 1)
    A = np.zeros((n, n))
    for i in range(3):
        A[i, 3 + i] = 1.0
        A[3 + i, i] = 4.0          # unstable, ~ +2/s per angle
    Bm = np.zeros((n, 1))
    Bm[3:, 0] = [1.0, -1.0, 0.5]
    f = ca.Function("stand_in", [x, u], [ca.mtimes(ca.DM(A), x) + ca.mtimes(ca.DM(Bm), u)])
    Q = np.diag([15.0, 15.0, 15.0, 1.0, 1.0, 1.0])
    pr = SOLProblem(B.constant(n) + B.linear(n) + B.power(n, 2), 1, Q, 1.0, 0.1)
    st = SOLSettings(capacity=400, min_samples=60, explore_amplitude=1.0, explore_time=1.0)
    x0 = np.array([0.05, -0.05, 0.05, 0.0, 0.0, 0.0])
    dom = (np.full(n, -1.0), np.full(n, 1.0))
    return render(pr, st, prefix="p13", plant=Plant(f, Q, np.eye(1), 0.1), x0=x0, duration=10.0, domain=dom)


def measure(files: dict[str, str], prefix: str) -> dict:
    """Build and time one rendered controller; returns the numbers as a dict."""
    with tempfile.TemporaryDirectory() as d:
        for name, text in files.items():
            with open(os.path.join(d, name), "w", encoding="utf-8") as fh:
                fh.write(text)
        lib_files = [f"{prefix}_funcs.c", f"{prefix}_funcs.h", f"{prefix}_sol.c", f"{prefix}_sol.h"]
        lines = {f: files[f].count("\n") for f in lib_files}
        before = resource.getrusage(resource.RUSAGE_CHILDREN)
        t0 = time.perf_counter()
        for src in (f"{prefix}_funcs.c", f"{prefix}_sol.c"):
            subprocess.run(["gcc", *STRICT.split(), "-c", src, "-o", src[:-2] + ".o"], cwd=d, check=True)
        wall = time.perf_counter() - t0
        after = resource.getrusage(resource.RUSAGE_CHILDREN)
        cpu = (after.ru_utime + after.ru_stime) - (before.ru_utime + before.ru_stime)
        out = subprocess.run(["size", f"{prefix}_funcs.o", f"{prefix}_sol.o"], cwd=d, check=True,
                             capture_output=True, text=True).stdout
        sizes = {}
        for line in out.splitlines()[1:]:
            parts = line.split()
            sizes[parts[-1]] = int(parts[0]) + int(parts[1]) + int(parts[2])   # text + data + bss
        bench = subprocess.run(["make", "-s", "CC=gcc", f"CFLAGS={STRICT}", "bench"], cwd=d, check=True,
                               capture_output=True, text=True).stdout
    num = lambda pat: float(re.search(pat, bench).group(1))
    return {
        "prefix": prefix, "lines": lines, "lines_total": sum(lines.values()),
        "object_bytes": sizes, "object_total": sum(sizes.values()),
        "compile_wall_s": wall, "compile_cpu_s": cpu,
        "state_bytes": int(num(r"sizeof\(\w+\) = (\d+)")),
        "p_step_us": num(r"calls: ([\d.]+) us"),
        "sol_step_median_us": num(r"samples: median ([\d.]+) us"),
        "sol_step_control_median_us": num(r"control-update samples \(\d+\): median ([\d.]+)"),
        "sol_step_ident_median_us": num(r"identification-only samples \(\d+\): median ([\d.]+)"),
        "sol_step_max_us": num(r"max ([\d.]+) us"),
        "bench_output": bench,
    }


def main(argv=None) -> int:
    from .systems import SYSTEMS
    ap = argparse.ArgumentParser(prog="python -m solcasadi.codegen_bench", description=__doc__.split("\n\n")[0])
    ap.add_argument("systems", nargs="*", help=f"benchmarks (default all: {', '.join(SYSTEMS)})")
    ap.add_argument("--p13", action="store_true", help="also a p = 13 problem (double-pendulum bases, stand-in plant)")
    a = ap.parse_args(argv)
    jobs = [(s, lambda s=s: render_system(s)) for s in (a.systems or SYSTEMS)]
    if a.p13:
        jobs.append(("p13", _p13))
    print(f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores; gcc {STRICT}")
    print(f"{'problem':<18}{'lines':>8}{'obj B':>9}{'compile s':>11}{'state B':>9}"
          f"{'P step us':>11}{'sol_step us':>13}{'(ctrl/ident)':>16}")
    for name, make in jobs:
        r = measure(make(), name)
        print(f"{name:<18}{r['lines_total']:>8}{r['object_total']:>9}{r['compile_cpu_s']:>11.2f}"
              f"{r['state_bytes']:>9}{r['p_step_us']:>11.3f}{r['sol_step_median_us']:>13.3f}"
              f"{r['sol_step_control_median_us']:>8.3f}/{r['sol_step_ident_median_us']:.3f}")
        sys.stdout.flush()
    print("lines: PREFIX_funcs.c/.h + PREFIX_sol.c/.h; obj: text+data+bss of their objects; compile: CPU s "
          "of both at -O2; P step: PREFIX_sol_update (RK4 substeps + u + V), median of 200 batches of ~50 us; "
          "sol_step: median over 2e4 closed-loop samples (control-update / identification-only samples)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
