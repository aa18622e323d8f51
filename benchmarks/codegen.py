"""Measure the generated C: lines, object size, compile time, controller memory and step times.

::

    solcasadi codegen-bench                 # every benchmark in solcasadi.systems
    solcasadi codegen-bench pendulum --p13  # plus a p = 13 problem (n = 6, Φ = {1, x, x²})
    solcasadi codegen-bench --repeat 3 --cflags "-std=c99 -O2" --arch ""   # other flags

It also counts the flops of one P update (the right-hand sides of its RK4 substeps as the
kernels compute them, :func:`solcasadi.codegen.kernels.p_update_flops`) and prints the
achieved GFLOP/s.  A benchmark whose settings the C
does not implement (see :func:`solcasadi.codegen.unsupported_settings`) is measured
with those settings at their defaults and marked ``*``: the same bases, cost and
P step, but not the controller Python runs.

For each problem it renders the C into a temporary folder, compiles the library
objects (``PREFIX_funcs.o``, ``PREFIX_kernels.o``, ``PREFIX_sol.o``) with the generated Makefile's flags
(``--cflags``/``--arch`` to compare others), and runs the bench (see ``bench.c``)
``--repeat`` times.  Times depend on the machine and its load; the script prints the
load average next to them and the median and range over the runs.  The ``--p13``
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

from solcasadi.codegen import MAKEFILE_CFLAGS, render
from solcasadi.settings import Exploration, FifoDatabase, Identification, Midpoint, SOLSettings
from solcasadi.problem import SOLProblem
from solcasadi.simulate import Plant

__all__ = ["measure", "p_step_flops", "run"]

STRICT = "-std=c99 -O2 -Wall -Wextra -Werror -pedantic"
#: The flags of the generated Makefile (ARCH: -march=native when the compiler accepts it).
SHIPPED = MAKEFILE_CFLAGS


def _p13():
    from solcasadi import bases as B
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
    st = SOLSettings(identification=Identification(min_samples=60), database=FifoDatabase(capacity=400),
                     exploration=Exploration(amplitude=1.0, time=1.0))
    x0 = np.array([0.05, -0.05, 0.05, 0.0, 0.0, 0.0])
    dom = (np.full(n, -1.0), np.full(n, 1.0))
    return render(pr, st, prefix="p13", plant=Plant(f, Q, np.eye(1), 0.1), x0=x0, duration=10.0, domain=dom), pr, st


def _c_settings(settings):
    """The settings with the options the C does not implement back at their defaults (for sizing only)."""
    ident = settings.identification.with_(forgetting=None, admit_noise=0.0)
    return settings.with_(identification=ident, derivative=Midpoint(), control=settings.control.with_(state_filter=1))


_NOT_FLOPS = {ca.OP_INPUT, ca.OP_OUTPUT, ca.OP_CONST, ca.OP_ASSIGN}


def p_step_flops(problem, substeps: int) -> int:
    """Floating-point operations of one P update in C: the factored right-hand side of the P-ODE
    four times per RK4 substep (:func:`solcasadi.codegen.kernels.p_update_flops`; the law, V and
    the bound after it are not counted)."""
    from solcasadi.codegen.kernels import p_update_flops
    return p_update_flops(problem, substeps)


def ident_flops_per_sample(problem) -> int:
    """Analytic flops of the identification per sample with a full database (excluding the fit):
    Θ (its SX instructions), the prediction error (2nK + 2n), and the FIFO update of Θ'Θ and Θ'Ẋ
    (down- and update, 2K² + 2Kn each)."""
    th = problem.theta
    nth = sum(1 for k in range(th.n_instructions()) if th.instruction_id(k) not in _NOT_FLOPS)
    n, K = problem.n, problem.K
    return nth + 2 * n * K + 2 * n + 2 * (2 * K * K + 2 * K * n)


def _native_arch() -> str:
    r = subprocess.run(["gcc", "-march=native", "-E", "-x", "c", os.devnull], capture_output=True)
    return "-march=native" if r.returncode == 0 else ""


def measure(files: dict[str, str], prefix: str, cflags: str = SHIPPED, arch: str | None = None,
            repeat: int = 1) -> dict:
    """Build and time one rendered controller; returns the numbers as a dict.

    ``cflags``/``arch`` are the compiler flags (default: the generated Makefile's, with
    ``-march=native`` when gcc accepts it); ``repeat`` runs ``make bench`` that many times and
    keeps every run (the reported numbers are medians over runs, with their range).
    """
    arch = _native_arch() if arch is None else arch
    flags = (cflags + " " + arch).split()
    with tempfile.TemporaryDirectory() as d:
        for name, text in files.items():
            with open(os.path.join(d, name), "w", encoding="utf-8") as fh:
                fh.write(text)
        lib_files = [f"{prefix}_{k}.{e}" for k in ("funcs", "kernels", "sol") for e in ("c", "h")]
        lines = {f: files[f].count("\n") for f in lib_files}
        before = resource.getrusage(resource.RUSAGE_CHILDREN)
        t0 = time.perf_counter()
        for src in (f"{prefix}_funcs.c", f"{prefix}_kernels.c", f"{prefix}_sol.c"):
            subprocess.run(["gcc", *flags, "-c", src, "-o", src[:-2] + ".o"], cwd=d, check=True)
        wall = time.perf_counter() - t0
        after = resource.getrusage(resource.RUSAGE_CHILDREN)
        cpu = (after.ru_utime + after.ru_stime) - (before.ru_utime + before.ru_stime)
        out = subprocess.run(["size", f"{prefix}_funcs.o", f"{prefix}_kernels.o", f"{prefix}_sol.o"], cwd=d, check=True,
                             capture_output=True, text=True).stdout
        sizes = {}
        for line in out.splitlines()[1:]:
            parts = line.split()
            sizes[parts[-1]] = int(parts[0]) + int(parts[1]) + int(parts[2])   # text + data + bss
        subprocess.run(["make", "-s", "CC=gcc", f"CFLAGS={cflags}", f"ARCH={arch}", f"{prefix}_bench"], cwd=d,
                       check=True, capture_output=True, text=True)
        runs = [subprocess.run([f"./{prefix}_bench"], cwd=d, check=True, capture_output=True, text=True).stdout
                for _ in range(repeat)]

    def num(pat):
        v = [float(re.search(pat, b).group(1)) for b in runs]
        return float(np.median(v)), min(v), max(v)
    return {
        "prefix": prefix, "flags": " ".join(flags), "lines": lines, "lines_total": sum(lines.values()),
        "object_bytes": sizes, "object_total": sum(sizes.values()),
        "compile_wall_s": wall, "compile_cpu_s": cpu,
        "state_bytes": int(num(r"sizeof\(\w+\) = (\d+)")[0]),
        "p_step_us": num(r"_sol_p_(?:update|sampled), learned Xi: ([\d.]+) us"),
        "p_step_dense_us": num(r"_sol_p_(?:update|sampled), dense Xi: ([\d.]+) us"),
        "sol_step_median_us": num(r"samples: median ([\d.]+) us"),
        "sol_step_control_median_us": num(r"control-update samples \(\d+\): median ([\d.]+)"),
        "sol_step_ident_median_us": num(r"identification-only samples \(\d+\): median ([\d.]+)"),
        "sol_step_max_us": num(r"max ([\d.]+) us"),
        "bench_output": runs,
    }


def run(a: argparse.Namespace) -> int:
    """Measure the problems named by the options of :func:`add_arguments`; returns the exit code."""
    from solcasadi.systems import SYSTEMS
    from solcasadi.codegen import unsupported_settings
    from solcasadi.systems import get_system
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
                                                        duration=sy.duration, domain=sy.domain),
                                                 sy.problem(), st))
        else:
            label = name
            x0 = sy.paper_x0[0] if sy.paper_x0 else sy.sample_x0(0)
            make = (lambda sy=sy, x0=x0: (render(sy.problem(), sy.settings, prefix=sy.name, plant=sy.plant(), x0=x0,
                                                 duration=sy.duration, domain=sy.domain),
                                          sy.problem(), sy.settings))
        jobs.append((label, sy.name, make))
    if a.p13:
        jobs.append(("p13", "p13", _p13))
    arch = _native_arch() if a.arch is None else a.arch
    print(f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores; gcc {a.cflags or SHIPPED} {arch}; "
          f"{a.repeat} run(s) of the bench per problem: median [min-max]")
    print(f"{'problem':<18}{'p':>4}{'lines':>8}{'obj B':>9}{'compile s':>11}{'state B':>10}"
          f"{'P step us':>22}{'P flops':>9}{'GFLOP/s':>9}{'dense-Xi us':>13}{'sol_step us':>13}{'(ctrl/ident)':>16}"
          f"{'id flops':>10}")
    for label, prefix, make in jobs:
        files, pr, st = make()
        r = measure(files, prefix, a.cflags or SHIPPED, arch, a.repeat)
        fl = p_step_flops(pr, getattr(st.p_update, "substeps", 2))
        ps = r["p_step_us"]
        print(f"{label:<18}{pr.p:>4}{r['lines_total']:>8}{r['object_total']:>9}{r['compile_cpu_s']:>11.2f}"
              f"{r['state_bytes']:>10}{ps[0]:>9.3f} [{ps[1]:.2f}-{ps[2]:.2f}]{fl:>9}{fl / ps[0] / 1e3:>9.2f}"
              f"{r['p_step_dense_us'][0]:>13.3f}{r['sol_step_median_us'][0]:>13.3f}"
              f"{r['sol_step_control_median_us'][0]:>10.3f}/{r['sol_step_ident_median_us'][0]:<7.3f}"
              f"{ident_flops_per_sample(pr):>10}")
        sys.stdout.flush()
    print("lines: PREFIX_funcs.c/.h + PREFIX_kernels.c/.h + PREFIX_sol.c/.h; obj: text+data+bss of their "
          "objects; compile: CPU s of the three with the flags above; P step: PREFIX_sol_p_update, the driver's step (RK4 substeps + u + V + rho) "
          "on the learned x, P, Xi, median of 200 batches of ~50 us (dense-Xi: the same with every zero of Xi "
          "replaced); "
          "sol_step: median over 2e4 closed-loop samples (control-update / identification-only samples); "
          "P flops: the factored P-ODE right-hand side, 4 per RK4 substep (u, V, rho not counted), GFLOP/s = "
          "P flops / P step; id flops: per-sample identification with a full database, fit excluded; "
          "* = settings the C does not implement reset to defaults")
    return 0

