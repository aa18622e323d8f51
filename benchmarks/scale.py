"""How the controller scales: the chain of examples/systems/coupled_pendulums.py from n = 2 to 16.

::

    solcasadi bench --scale                  # n = 2, 4, ..., 16 (p = 6 ... 153)
    solcasadi bench --scale --scale-sizes 2 4 6 --plot out/

Per size it renders the C (:func:`solcasadi.codegen.render`, timed), counts the generated
``.c`` bytes, compiles the library objects with the generated Makefile's flags (host object
bytes, text + data + bss) and for the Cortex-M4F (float, text bytes; skipped without
``arm-none-eabi-gcc``), and times in the same run

* the P update (``substeps`` RK4 steps of the P-ODE, then u, V and the stiffness bound):
  the generated C (``PREFIX_pu_update`` in a C loop, the Makefile's flags, loaded as a shared
  library) and the Python controller's (:class:`solcasadi.pupdate.PKernels`, native), on the
  same x, P and Ξ, batch for batch in one process (:func:`_p_updates`), each the fastest of its
  batches (the cost of the update itself; a pause of the machine makes batches slower, never
  faster);
* the full step, median and worst: Python's (:meth:`SOLController.step`) over a closed loop of
  ``steps`` samples from the system's first initial state (stopped if it leaves |x| <= 1000;
  each step's fastest of :data:`ROUNDS` runs of the same loop), and C's (``PREFIX_sol_step``)
  on the same states;
* this machine's dense peak, a single-threaded numpy matmul of 1000 x 1000 matrices, and a
  matmul of two p x p matrices (the dense kernel of the P update's size), in each of the rounds
  of the P updates: each size's fractions are over the rates of its own rounds.

The C harnesses are ``solcasadi/codegen/templates/scale_harness.c.in`` (the closed loop) and
``scale_pu_batch.c.in`` (the P updates).

The C P update's rate counts the factored right-hand side's flops
(:func:`solcasadi.codegen.kernels.p_update_flops`).  Growth exponents are least-squares slopes
of log(value) against log(p).  Times depend on the machine and its load; the ratios between
numbers of one run are the result.
"""

from __future__ import annotations

import importlib.util
import os
import shutil
import subprocess
import tempfile
import time

import numpy as np

__all__ = ["chain", "measure_size", "scale_study", "plot_scale", "print_scale", "dense_peak", "SIZES"]

#: The state dimensions of the study (p = 1 + n + n(n+1)/2 bases).
SIZES = (2, 4, 6, 8, 10, 12, 14, 16)
#: Alternating rounds of the C and Python P-update timings (each keeps its fastest).
ROUNDS = 3
_ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
_M4 = ["-mcpu=cortex-m4", "-mthumb", "-mfpu=fpv4-sp-d16", "-mfloat-abi=hard", "-Dcasadi_real=float"]


def chain(n: int):
    """The n-state chain of examples/systems/coupled_pendulums.py."""
    spec = importlib.util.spec_from_file_location("coupled_pendulums",
                                                  os.path.join(_ROOT, "examples", "systems", "coupled_pendulums.py"))
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod.chain(n)


def dense_peak(size: int = 1000, repeat: int = 5) -> float:
    """GFLOP/s of a single-threaded numpy matmul of two size x size matrices (the fastest of
    ``repeat`` batches of calls that take at least a millisecond, the estimator of the P update
    times)."""
    from threadpoolctl import threadpool_limits
    rng = np.random.default_rng(0)
    a, b = rng.normal(size=(size, size)), rng.normal(size=(size, size))
    calls = max(1, int(1e-3 / (2 * size ** 3 / 5e9)))
    ts = []
    with threadpool_limits(limits=1):
        for _ in range(repeat):
            t0 = time.perf_counter()
            for _ in range(calls):
                a @ b
            ts.append((time.perf_counter() - t0) / calls)
    return 2 * size ** 3 / float(min(ts)) / 1e9


def _objects(d: str, prefix: str, cc: str, flags: list) -> tuple[int, float]:
    """Compile the library objects in ``d``: (text + data + bss bytes, CPU seconds)."""
    import resource
    srcs = [f"{prefix}_funcs.c", f"{prefix}_kernels.c", f"{prefix}_sol.c"]
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    for s in srcs:
        subprocess.run([cc, *flags, "-c", s, "-o", s[:-2] + ".o"], cwd=d, check=True, capture_output=True)
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    size = "arm-none-eabi-size" if cc.startswith("arm-") else "size"
    out = subprocess.run([size, *(s[:-2] + ".o" for s in srcs)], cwd=d, check=True, capture_output=True,
                         text=True).stdout.splitlines()[1:]
    return (sum(int(v.split()[0]) + int(v.split()[1]) + int(v.split()[2]) for v in out),
            (after.ru_utime + after.ru_stime) - (before.ru_utime + before.ru_stime))


def _m4_text(d: str, prefix: str) -> int | None:
    """Text bytes of the library objects for the Cortex-M4F (None without arm-none-eabi-gcc)."""
    if shutil.which("arm-none-eabi-gcc") is None:
        return None
    srcs = [f"{prefix}_funcs.c", f"{prefix}_kernels.c", f"{prefix}_sol.c"]
    for s in srcs:
        subprocess.run(["arm-none-eabi-gcc", "-std=c99", "-O3", "-ffp-contract=off", *_M4, "-c", s, "-o",
                        s[:-2] + ".m4.o"], cwd=d, check=True, capture_output=True)
    out = subprocess.run(["arm-none-eabi-size", *(s[:-2] + ".m4.o" for s in srcs)], cwd=d, check=True,
                         capture_output=True, text=True).stdout.splitlines()[1:]
    return sum(int(v.split()[0]) for v in out)


def _python_pu(kernels, x, P, Xi, dt, nsub, reps, batches=31) -> float:
    """Time of one Python P update (:class:`solcasadi.pupdate.PKernels`): the fastest of ``batches``
    batches of ``reps`` calls."""
    ts = []
    for _ in range(batches):
        t0 = time.perf_counter()
        for _ in range(reps):
            kernels.update(x, P, Xi, dt, nsub)
        ts.append((time.perf_counter() - t0) / reps)
    return float(min(ts))


def _p_updates(d, prefix, flags, problem, x, P, Xi, dt, nsub, reps):
    """(C s, Python s, peak GFLOP/s, p x p matmul GFLOP/s) of one P update: the generated kernels built with the Makefile's
    flags as a shared library (``scale_pu_batch.c.in``) and the Python controller's
    (:class:`solcasadi.pupdate.PKernels`, native), batch for batch in one process, and between them
    the dense peak and a numpy matmul of two p x p matrices; each the fastest of its batches (a pause of the machine makes a batch
    slower, never faster)."""
    import ctypes
    from solcasadi.codegen.renderer import fill
    from solcasadi.pupdate import PKernels
    with open(os.path.join(d, "pu_batch.c"), "w") as fh:
        fh.write(fill("scale_pu_batch.c.in", {"P": prefix, "UP": prefix.upper()}))
    subprocess.run(["gcc", *flags, "-fPIC", "-shared", "-o", "libpu.so", "pu_batch.c", f"{prefix}_kernels.c",
                    f"{prefix}_funcs.c", "-lm"], cwd=d, check=True, capture_output=True)
    lib = ctypes.CDLL(os.path.join(d, "libpu.so"))
    batch = getattr(lib, f"{prefix}_pu_batch")
    batch.restype = ctypes.c_double
    batch.argtypes = [ctypes.c_void_p] * 3 + [ctypes.c_double, ctypes.c_long, ctypes.c_long]
    args = [np.ascontiguousarray(x), np.asfortranarray(P), np.asfortranarray(Xi)]
    ptrs = [a.ctypes.data for a in args]
    kernels = PKernels(problem, (nsub,), native=True)
    c_pu, py_pu, peak, same = np.inf, np.inf, 0.0, 0.0
    for _ in range(ROUNDS):
        peak = max(peak, dense_peak(repeat=3))
        same = max(same, dense_peak(problem.p, repeat=3))
        for _ in range(31):
            c_pu = min(c_pu, batch(*ptrs, dt, nsub, reps))
            py_pu = min(py_pu, _python_pu(kernels, x, P, Xi, dt, nsub, reps, batches=1))
    return c_pu, py_pu, peak, same


def _python_steps(problem, settings, plant, steps, x0, h, rounds=ROUNDS):
    """(median step s, worst step s, the closed loop's states) of the Python controller.

    The closed loop is deterministic, so it is run ``rounds`` times and each step keeps its
    fastest time: a step's own work, not a pause of this machine that happened to fall into it
    (on a shared machine such pauses reach tens of milliseconds)."""
    from solcasadi import SOLController
    times = []
    for _ in range(rounds):
        ctrl = SOLController(problem, settings, native=True)
        xs, st, visited = np.array(x0, float), [], []
        for i in range(steps):
            visited.append(xs.copy())
            t0 = time.perf_counter()
            u = ctrl.step(xs)
            st.append(time.perf_counter() - t0)
            xs = np.asarray(plant.step(xs, u, i * h, h)[0]).ravel()
            if not np.all(np.isfinite(xs)) or np.abs(xs).max() > 1e3:
                break
        times.append(st)
    st = np.min(np.array(times), axis=0)
    return float(np.median(st)), float(np.max(st)), np.array(visited)


def measure_size(n: int, steps: int = 400, arm: bool = True) -> dict:
    """Every number of the study for the n-state chain."""
    from solcasadi.codegen import MAKEFILE_CFLAGS, render
    from solcasadi.codegen.kernels import p_update_flops
    from solcasadi.codegen.measure import state_size
    from solcasadi.codegen.renderer import fill
    sy = chain(n)
    pr, st, plant = sy.problem(), sy.settings, sy.plant()
    prefix = "scale"
    x0 = sy.sample_x0(0)
    t0 = time.perf_counter()
    files = render(pr, st, prefix=prefix, plant=plant, x0=x0, duration=sy.duration, domain=sy.domain)
    t_codegen = time.perf_counter() - t0
    c_bytes = sum(len(v.encode()) for k, v in files.items() if k.endswith(".c"))
    float_state = state_size(files, "float")
    arch = ["-march=native"] if subprocess.run(["gcc", "-march=native", "-E", "-x", "c", os.devnull],
                                               capture_output=True).returncode == 0 else []
    flags = MAKEFILE_CFLAGS.split() + arch
    rng = np.random.default_rng(0)
    A = rng.normal(size=(pr.p, pr.p)) / np.sqrt(pr.p)
    P = np.asfortranarray(A + A.T)
    Xi = np.asfortranarray(rng.normal(size=(pr.n, pr.K)) * 0.3)
    dt, nsub = st.control_every * st.h * st.p_update.speed, st.p_update.substeps
    with tempfile.TemporaryDirectory() as d:
        for k, v in files.items():
            with open(os.path.join(d, k), "w", encoding="utf-8") as fh:
                fh.write(v)
        obj, t_compile = _objects(d, prefix, "gcc", flags)
        m4 = _m4_text(d, prefix) if arm else None
        with open(os.path.join(d, "harness.c"), "w") as fh:
            fh.write(fill("scale_harness.c.in", {"P": prefix, "UP": prefix.upper()}))
        subprocess.run(["gcc", *flags, "-o", "harness", "harness.c", f"{prefix}_funcs.o", f"{prefix}_kernels.o",
                        f"{prefix}_sol.o", "-lm"], cwd=d, check=True, capture_output=True)
        py_step, py_worst, xs = _python_steps(pr, st, plant, steps, x0, st.h)
        with open(os.path.join(d, "traj.bin"), "wb") as fh:
            fh.write(np.ascontiguousarray(xs).tobytes())
        fl = p_update_flops(pr, nsub)
        reps = max(1, int(2e-3 / (fl / 3e9)))
        c = subprocess.run(["./harness", "traj.bin"], cwd=d, check=True, capture_output=True, text=True).stdout.split()
        c_step, c_worst, c_steps = float(c[0]), float(c[1]), int(c[2])
        c_pu, py_pu, peak, same = _p_updates(d, prefix, flags, pr, np.asarray(x0, float), P, Xi, dt, nsub, reps)
    return {"n": n, "p": pr.p, "m": pr.m, "K": pr.K, "codegen_s": t_codegen, "c_bytes": c_bytes,
            "host_object_bytes": obj, "host_compile_cpu_s": t_compile, "m4_text_bytes": m4,
            "float_state_bytes": float_state, "database_capacity": st.database.capacity,
            "p_update_flops": fl, "c_p_update_us": c_pu * 1e6, "py_p_update_us": py_pu * 1e6,
            "c_step_median_us": c_step * 1e6, "c_step_worst_us": c_worst * 1e6,
            "py_step_median_us": py_step * 1e6, "py_step_worst_us": py_worst * 1e6, "steps": c_steps,
            "c_p_update_gflops": fl / c_pu / 1e9, "peak_gflops": peak, "c_fraction_of_peak": fl / c_pu / 1e9 / peak,
            "matmul_p_gflops": same, "c_fraction_of_matmul_p": fl / c_pu / 1e9 / same}


def _slope(p, v) -> float:
    p, v = np.log(np.asarray(p, float)), np.log(np.asarray(v, float))
    return float(np.polyfit(p, v, 1)[0]) if len(p) > 1 else float("nan")


def scale_study(sizes=SIZES, steps: int = 400, plot: str | None = None) -> dict:
    """:func:`measure_size` for every n of ``sizes`` (each with its C P update's fraction of the peak
    measured beside it), the highest peak of the run, and the growth exponents in p of codegen time, C bytes and the P update times."""
    from solcasadi.codegen import render
    warm = chain(2)                       # the first render pays for imports and caches: not timed
    render(warm.problem(), warm.settings, prefix="warm")
    rows = [measure_size(int(n), steps) for n in sizes]
    peak = max(r["peak_gflops"] for r in rows)
    ps = [r["p"] for r in rows]
    exps = {k: _slope(ps, [r[k] for r in rows]) for k in
            ("codegen_s", "c_bytes", "c_p_update_us", "py_p_update_us", "c_step_median_us", "py_step_median_us")}
    out = {"peak_gflops": peak, "rows": rows, "exponents_in_p": exps}
    if plot:
        plot_scale(out, plot)
        out["plot"] = plot
    return out


def plot_scale(study: dict, path: str) -> None:
    """The log-log figure of a :func:`scale_study` result (also one read back from ``--json``):
    generated bytes and codegen time, and the P update and step times, against p."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    rows = study["rows"]
    ps = [r["p"] for r in rows]
    fig, ax = plt.subplots(1, 2, figsize=(9, 3.6))
    ax[0].loglog(ps, [r["c_bytes"] for r in rows], "o-", label="generated .c bytes")
    ax[0].loglog(ps, [r["codegen_s"] * 1e6 for r in rows], "s-", label="codegen µs")
    ax[1].loglog(ps, [r["c_p_update_us"] for r in rows], "o-", label="C P update")
    ax[1].loglog(ps, [r["py_p_update_us"] for r in rows], "s-", label="Python P update")
    ax[1].loglog(ps, [r["c_step_median_us"] for r in rows], "^-", label="C step (median)")
    ax[1].loglog(ps, [r["py_step_median_us"] for r in rows], "v-", label="Python step (median)")
    for a, t in zip(ax, ("size", "time, µs")):
        a.set_xlabel("p (bases)")
        a.set_title(t)
        a.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def print_scale(sc: dict) -> None:
    """The study as a table."""
    print(f"scale: the chain of examples/systems/coupled_pendulums.py; dense peak (numpy 1000^3, 1 thread) "
          f"up to {sc['peak_gflops']:.1f} GFLOP/s in this run (each size's % peak is over its own rounds' peak)")
    print(f"{'n':>3}{'p':>5}{'K':>6}{'codegen s':>10}{'.c bytes':>10}{'obj B':>9}{'M4 text':>9}{'state f':>10}"
          f"{'C PU us':>10}{'Py PU us':>10}{'C/Py':>6}{'% peak':>8}{'% pxp':>7}{'C step':>9}{'(worst)':>9}{'Py step':>9}{'(worst)':>9}")
    for r in sc["rows"]:
        m4 = "-" if r["m4_text_bytes"] is None else str(r["m4_text_bytes"])
        print(f"{r['n']:>3}{r['p']:>5}{r['K']:>6}{r['codegen_s']:>10.2f}{r['c_bytes']:>10}{r['host_object_bytes']:>9}"
              f"{m4:>9}{r['float_state_bytes']:>10}{r['c_p_update_us']:>10.2f}{r['py_p_update_us']:>10.2f}"
              f"{r['c_p_update_us'] / r['py_p_update_us']:>6.2f}{100 * r['c_fraction_of_peak']:>7.1f}%"
              f"{100 * r['c_fraction_of_matmul_p']:>6.0f}%"
              f"{r['c_step_median_us']:>9.1f}{r['c_step_worst_us']:>9.0f}{r['py_step_median_us']:>9.1f}"
              f"{r['py_step_worst_us']:>9.0f}")
    print("growth exponents in p: " + ", ".join(f"{k} {v:.2f}" for k, v in sc["exponents_in_p"].items()))
    print("state f: sizeof the controller's state in float (a Cortex-M4F's 128 KB of SRAM must hold it); "
          "PU: one P update (RK4 substeps, u, V, rho) on the same x, P, Xi; % peak: the C PU's factored right-hand "
          "side flops per second over the dense peak measured beside it (% pxp: over a numpy matmul of two p x p "
          "matrices, the dense kernel of the same size); steps: Python's closed loop from the "
          "system's first initial state (each step its fastest of the repeated loops), and C's sol_step on the "
          "same states")
