"""Measure the generated C: lines, object size, compile time, controller memory and step times.

::

    python -m solcasadi.codegen_bench                 # every benchmark in solcasadi.systems
    python -m solcasadi.codegen_bench pendulum --p13  # plus a p = 13 problem (n = 6, Φ = {1, x, x²})

It also counts the flops of one control update (the SX instructions of the expanded
``sol_update``) and prints the achieved GFLOP/s.  A benchmark whose settings the C
does not implement (see :func:`solcasadi.codegen.unsupported_settings`) is measured
with those settings at their defaults and marked ``*``: the same bases, cost and
P step, but not the controller Python runs.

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

__all__ = ["measure", "p_step_flops", "main"]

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
    return render(pr, st, prefix="p13", plant=Plant(f, Q, np.eye(1), 0.1), x0=x0, duration=10.0, domain=dom), pr, st


def _c_settings(settings):
    """The settings with the levers the C does not implement back at their defaults (for sizing only)."""
    from dataclasses import fields
    from .codegen import unsupported_settings
    names = {b.split("=")[0] for b in unsupported_settings(settings)}
    default = SOLSettings()
    return settings.with_(**{f.name: getattr(default, f.name) for f in fields(settings) if f.name in names})


_NOT_FLOPS = {ca.OP_INPUT, ca.OP_OUTPUT, ca.OP_CONST, ca.OP_ASSIGN}


def p_step_flops(problem, substeps: int) -> int:
    """Floating-point operations of one control update in C (``sol_update``: ``substeps`` RK4 steps of P,
    u, V and the stiffness bound), counted on the SX expansion of the generated function: every
    SX instruction except inputs, outputs and constants (one per +, -, *, /, sin, fabs, ...)."""
    from .codegen import controller_functions
    f = controller_functions(problem, substeps, "flops")["sol_update"].expand()
    return sum(1 for k in range(f.n_instructions()) if f.instruction_id(k) not in _NOT_FLOPS)


def ident_flops_per_sample(problem) -> int:
    """Analytic flops of the identification per sample with a full database (excluding the fit):
    Θ (its SX instructions), the prediction error (2nK + 2n), and the FIFO update of Θ'Θ and Θ'Ẋ
    (down- and update, 2K² + 2Kn each)."""
    th = problem.theta
    nth = sum(1 for k in range(th.n_instructions()) if th.instruction_id(k) not in _NOT_FLOPS)
    n, K = problem.n, problem.K
    return nth + 2 * n * K + 2 * n + 2 * (2 * K * K + 2 * K * n)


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
    from .codegen import unsupported_settings
    from .systems import get_system
    jobs = []
    for name in (a.systems or SYSTEMS):
        sy = get_system(name)
        bad = unsupported_settings(sy.settings)
        if bad:     # size the same controller without those levers; say so
            st = _c_settings(sy.settings)
            print(f"{name}: codegen refuses {', '.join(bad)}; measured with those at their defaults "
                  f"(same bases, cost, p_substeps: the P step is the same size; not the Python controller)")
            label = name + "*"
            x0 = sy.paper_x0[0] if sy.paper_x0 else sy.sample_x0(0)
            make = (lambda sy=sy, st=st, x0=x0: (render(sy.problem(), st, prefix=sy.name, plant=sy.plant(), x0=x0,
                                                        duration=sy.duration, domain=sy.domain), sy.problem(), st))
        else:
            label = name
            make = lambda sy=sy: (render_system(sy), sy.problem(), sy.settings)
        jobs.append((label, sy.name, make))
    if a.p13:
        jobs.append(("p13", "p13", _p13))
    print(f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores; gcc {STRICT}")
    print(f"{'problem':<18}{'p':>4}{'lines':>8}{'obj B':>9}{'compile s':>11}{'state B':>9}"
          f"{'P step us':>11}{'P flops':>9}{'GFLOP/s':>9}{'sol_step us':>13}{'(ctrl/ident)':>16}{'id flops':>10}")
    for label, prefix, make in jobs:
        files, pr, st = make()
        r = measure(files, prefix)
        fl = p_step_flops(pr, st.p_substeps)
        print(f"{label:<18}{pr.p:>4}{r['lines_total']:>8}{r['object_total']:>9}{r['compile_cpu_s']:>11.2f}"
              f"{r['state_bytes']:>9}{r['p_step_us']:>11.3f}{fl:>9}{fl / r['p_step_us'] / 1e3:>9.2f}"
              f"{r['sol_step_median_us']:>13.3f}"
              f"{r['sol_step_control_median_us']:>10.3f}/{r['sol_step_ident_median_us']:<7.3f}"
              f"{ident_flops_per_sample(pr):>10}")
        sys.stdout.flush()
    print("lines: PREFIX_funcs.c/.h + PREFIX_sol.c/.h; obj: text+data+bss of their objects; compile: CPU s "
          "of both at -O2; P step: PREFIX_sol_update (RK4 substeps + u + V), median of 200 batches of ~50 us; "
          "sol_step: median over 2e4 closed-loop samples (control-update / identification-only samples); "
          "P flops: SX instructions of the expanded sol_update (p_substeps RK4 steps + u + V + rho), GFLOP/s = "
          "P flops / P step; id flops: per-sample identification with a full database, fit excluded; "
          "* = settings the C does not implement reset to defaults")
    return 0


if __name__ == "__main__":
    sys.exit(main())
