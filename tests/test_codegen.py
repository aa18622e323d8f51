"""Embedded C (solcasadi.codegen): strict C99 builds, function equality, closed loop against Python,
identification in C, no heap, no mutable globals (the checks without a compiler: test_generated.py)."""

from __future__ import annotations

import ctypes
import io
import os
import re
import shutil
import subprocess

import numpy as np
import pytest

from solcasadi import SOLController, SOLProblem
from solcasadi.codegen import FUNCTIONS, generate, render, render_system, state_size
from solcasadi.exceptions import ParameterError
from solcasadi.identify import OnlineIdentifier, stlsq
from solcasadi.sampled import SampledUpdate
from solcasadi.simulate import regulation, simulate
from solcasadi.systems import get_system
from conftest import flat_settings
from solcasadi.settings import FifoDatabase, Identification

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
STRICT = ["-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic"]

pytestmark = pytest.mark.skipif(shutil.which("gcc") is None or shutil.which("make") is None,
                                reason="gcc and make are needed to build the generated C")


def _make(d, *targets, real="double", opt="-O1"):
    """Build with the strict flags (-O1 keeps the tests quick; the strict-build test uses -O2)."""
    subprocess.run(["make", "-s", "-C", str(d), "CC=gcc", f"REAL={real}",
                    "CFLAGS=" + " ".join(STRICT + [opt]), "ARCH=", *targets],
                   check=True, capture_output=True, text=True)


def _shared_lib(d, prefix, extra_c=""):
    """Build the controller (and plant, if any) plus a small shim as a shared library for ctypes."""
    shim = d / "shim.c"
    shim.write_text(f'#include <stddef.h>\n#include "{prefix}_sol.h"\n'
                    f"size_t shim_size(void) {{ return sizeof({prefix}_sol_state); }}\n"
                    f"double* shim_xi({prefix}_sol_state* s) {{ return s->Xi; }}\n"
                    f"long shim_fits({prefix}_sol_state* s) {{ return s->fits; }}\n"
                    f"int shim_db_size({prefix}_sol_state* s) {{ return s->db_size; }}\n" + extra_c)
    srcs = [str(d / f) for f in sorted(os.listdir(d)) if f.endswith(".c") and f not in ("main.c", "bench.c")
            and not f.startswith("cortex_m_")]
    lib = d / "lib.so"
    subprocess.run(["gcc", *STRICT, "-O1", "-fPIC", "-shared", *srcs, "-o", str(lib), "-lm"],
                   check=True, capture_output=True, text=True)
    return ctypes.CDLL(str(lib))


@pytest.fixture(scope="module")
def pendulum_dir(tmp_path_factory):
    d = tmp_path_factory.mktemp("pendulum")
    generate_files(render_system("pendulum"), d)
    _make(d, "pendulum_example", opt="-O2")
    return d


@pytest.fixture(scope="module")
def pendulum_lib(pendulum_dir):
    lib = _shared_lib(pendulum_dir, "pendulum")
    lib.shim_size.restype = ctypes.c_size_t
    return lib


def generate_files(files, d):
    for name, text in files.items():
        (d / name).write_text(text)


def _run_example(exe, x0, duration=10.0, quiet=False):
    args = [str(exe)] + (["-q"] if quiet else []) + [repr(float(duration))] + [repr(float(v)) for v in x0]
    r = subprocess.run(args, check=True, capture_output=True, text=True)
    if quiet:
        return r.stderr
    return np.genfromtxt(io.StringIO(r.stdout), delimiter=",", names=True)


def _summary(line):
    return {k: v for k, v in re.findall(r"(\w+)=(\S+)", line)}


def _compare_closed_loop(exe, system, problem, settings, x0, tol=1e-6, duration=10.0, u_relative=False, ctrl=None):
    d = _run_example(exe, x0, duration)
    ctrl = SOLController(problem, settings) if ctrl is None else ctrl
    tr = simulate(system.plant(), ctrl, x0, duration, h=settings.h, domain=system.domain,
                  exact_derivative=settings.derivative.kind == "exact")
    X = np.column_stack([d[f"x{i + 1}"] for i in range(system.n)])
    U = np.column_stack([d[f"u{j + 1}"] for j in range(system.m)])[:-1]
    assert X.shape == tr.x.shape, "C and Python stopped at different samples"
    dx = np.abs(X - tr.x).max()
    assert dx <= tol, f"C closed loop differs from Python by {dx:.3g} in the states"
    du = np.abs(U - tr.u).max()
    assert du <= tol * (max(1.0, np.abs(tr.u).max()) if u_relative else 1.0), f"u differs by {du:.3g}"
    assert abs(d["J"][-1] - tr.J[-1]) <= tol * max(1.0, tr.J[-1])
    s = _summary(_run_example(exe, x0, duration, quiet=True))
    py = dict(ctrl.summary(), warm_starts=ctrl.stats.extra.get("warm_starts", 0))
    for k, ck in (("fits", "fits"), ("samples_admitted", "admitted"), ("rejected_samples", "rejected_samples"),
                  ("stiff_updates", "stiff_updates"), ("capped_updates", "capped_updates"),
                  ("stiff_retries", "stiff_retries"),
                  ("p_resets", "p_resets"), ("nonfinite_u", "nonfinite_u"), ("control_updates", "control_updates"),
                  ("warm_starts", "warm_starts")):
        assert int(s[ck]) == py[k], f"{k}: C {s[ck]}, Python {py[k]}"
    return tr, ctrl, dx


# --- builds ----------------------------------------------------------------------------------
def _measured_size(files, real):
    """state_size, checked against the arrays the struct must hold at least (database, normal equations, P, Xi)."""
    pr, st = get_system("pendulum").problem(), get_system("pendulum").settings
    size = state_size(files, real, cc="gcc")
    n, m, p, K, Nd = pr.n, pr.m, pr.p, pr.K, st.database.capacity
    # the database keeps (x - x_ref, u, xdot) per sample (Theta rows are rebuilt), beside the
    # normal equations
    arrays = Nd * (n + m + n) + K * K + K * n + p * p + n * K
    assert size >= arrays * (8 if real == "double" else 4)
    return size


def test_strict_c99_double_build_and_measured_size(pendulum_dir, pendulum_lib):
    """pendulum_dir is built by the Makefile with -std=c99 -O2 -Wall -Wextra -Werror -pedantic; state_size
    measures the struct the library was built with."""
    _make(pendulum_dir, "pendulum_bench", opt="-O2")
    assert _measured_size(render_system("pendulum"), "double") == pendulum_lib.shim_size()


def test_strict_c99_float_build_size_and_regulation(tmp_path):
    files = render_system("pendulum")
    generate_files(files, tmp_path)
    _make(tmp_path, "pendulum_example", "pendulum_bench", real="float", opt="-O2")
    assert _measured_size(files, "float") < _measured_size(files, "double")
    sy = get_system("pendulum")
    s = _summary(_run_example(tmp_path / "pendulum_example", sy.paper_x0[0], quiet=True))
    x = np.array([float(v) for v in s["x"].split(",")])
    assert s["stop"] == "timeout" and np.linalg.norm(x) < sy.tolerance


def test_strict_c99_float_build_double_pendulum(tmp_path):
    """The double pendulum (warm start, row weights, early mask) builds in float too,
    and its float closed loop runs its first fit and warm start without error (0.3 s)."""
    sy = get_system("double_pendulum")
    generate(sy.problem(), str(tmp_path), sy.settings, prefix="dpf", plant=sy.plant(), x0=sy.sample_x0(0),
             duration=0.3, domain=sy.domain)
    _make(tmp_path, "dpf_example", real="float", opt="-O2")
    s = _summary(_run_example(tmp_path / "dpf_example", sy.sample_x0(0), 0.3, quiet=True))
    assert s["samples"] == "300" and s["warm_starts"] == "1" and int(s["fits"]) >= 1


def test_no_mutable_globals(pendulum_dir):
    for obj in ("pendulum_funcs.o", "pendulum_kernels.o", "pendulum_sol.o"):
        out = subprocess.run(["nm", str(pendulum_dir / obj)], capture_output=True, text=True, check=True).stdout
        writable = [line for line in out.splitlines() if re.match(r"^\S*\s+[BbDdCGSs]\s", line)]
        assert not writable, f"{obj} has writable data: {writable}"


# --- every generated function equals its CasADi counterpart -------------------------------------
def _sparsity(lib, name, i):
    fn = getattr(lib, f"{name}_sparsity_out")
    fn.restype = ctypes.POINTER(ctypes.c_int)
    sp = fn(i)
    nrow, ncol = sp[0], sp[1]
    if sp[2] == 1:                       # CasADi's compact form of a dense pattern
        return nrow, ncol, [nrow * c for c in range(ncol + 1)], [r for _ in range(ncol) for r in range(nrow)]
    colind = [sp[2 + c] for c in range(ncol + 1)]
    rows = [sp[3 + ncol + k] for k in range(colind[-1])]
    return nrow, ncol, colind, rows


def _call(lib, name, inputs, n_out):
    """Call a generated CasADi function through ctypes; outputs densified (column-major)."""
    sz = [ctypes.c_int() for _ in range(4)]
    getattr(lib, f"{name}_work")(*[ctypes.byref(v) for v in sz])
    sz_arg, sz_res, sz_iw, sz_w = (max(1, v.value) for v in sz)
    ins = [np.asfortranarray(np.atleast_1d(np.asarray(v, float))).ravel(order="F").copy() for v in inputs]
    sps = [_sparsity(lib, name, i) for i in range(n_out)]
    outs = [np.zeros(max(1, sp[2][-1])) for sp in sps]
    arg = (ctypes.c_void_p * sz_arg)(*[v.ctypes.data for v in ins])
    res = (ctypes.c_void_p * sz_res)(*[v.ctypes.data for v in outs])
    iw = (ctypes.c_int * sz_iw)()
    w = (ctypes.c_double * sz_w)()
    assert getattr(lib, name)(arg, res, iw, w, 0) == 0
    dense = []
    for (nrow, ncol, colind, rows), nz in zip(sps, outs):
        D = np.zeros((nrow, ncol))
        for c in range(ncol):
            for k in range(colind[c], colind[c + 1]):
                D[rows[k], c] = nz[k]
        dense.append(D.ravel(order="F"))
    return dense


def _check_functions(lib, prefix, pr, s, plant, trials=5):
    """Every CasADi function of PREFIX_funcs.c equals its counterpart of SOLProblem."""
    refs = {"phi": pr.bases.function(), "dphi": pr.dphi, "theta": pr.theta, "model": pr.model}
    assert set(refs) == set(FUNCTIONS)
    rng = np.random.default_rng(0)
    for trial in range(trials):
        A = rng.normal(size=(pr.p, pr.p))
        vals = {"x": rng.normal(size=pr.n), "u": rng.normal(size=pr.m), "P": A + A.T,   # P is symmetric
                "Xi": rng.normal(size=(pr.n, pr.K)), "dt": 0.01, "t": 0.3, "h": 0.005}
        for name, f in list(refs.items()) + [("plant_rk4", plant.step)]:
            inputs = [vals[f.name_in(i)] for i in range(f.n_in())]
            ref = [np.asarray(r.full()).ravel(order="F") for r in f.call(inputs)]
            n_out = getattr(lib, f"{prefix}_{name}_n_out")()
            assert n_out <= len(ref)
            ref = ref[:n_out]
            got = _call(lib, f"{prefix}_{name}", inputs, n_out)
            for r, g in zip(ref, got):
                scale = max(np.abs(r).max(initial=0.0), 1e-300)
                assert np.abs(g - r).max() <= 1e-12 * scale, f"{name} differs (trial {trial})"


@pytest.mark.parametrize("system", ["pendulum", "cartpole"])
def test_functions_equal_casadi(pendulum_lib, tmp_path, system):
    """The pendulum (p = 5) and the cartpole (p = 21): only Φ, ∂Φ/∂x, Θ and the model come from
    CasADi, the P update is the kernels."""
    sy = get_system(system)
    if system == "pendulum":
        lib = pendulum_lib
    else:
        generate(sy.problem(), str(tmp_path), sy.settings, prefix=system, plant=sy.plant())
        lib = _shared_lib(tmp_path, system)
    _check_functions(lib, system, sy.problem(), sy.settings, sy.plant())


def _chain(n):
    import importlib.util
    spec = importlib.util.spec_from_file_location("coupled_pendulums", os.path.join(ROOT, "examples", "systems",
                                                                                     "coupled_pendulums.py"))
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod.chain(n)


@pytest.mark.parametrize("system", ["pendulum", "double_pendulum", "cartpole", "chain4", "user"])
def test_driver_p_step_equals_casadi(tmp_path, system):
    """The driver's P step PREFIX_sol_p_update (what sol_step runs) equals SOLProblem.stepper(nsub) on random
    symmetric P and random Xi, dense and 60 % zeros, for p_substeps and for 3 substeps (the stiff path):
    the pendulum, p = 5; the user problem, p = 6; the double pendulum, p = 13; the cartpole, p = 21;
    the chain of two pendulums, p = 15 with m = 2."""
    if system == "user":
        pr, st, _ = _user_problem()                      # m = 2, a custom basis, x_ref != 0
    elif system == "chain4":
        sy = _chain(4)
        pr, st = sy.problem(), sy.settings
    else:
        sy = get_system(system)
        pr, st = sy.problem(), sy.settings
    generate(pr, str(tmp_path), st, prefix="ps")
    lib = _shared_lib(tmp_path, "ps", "double* shim_xi_rw(ps_sol_state* s) { return s->Xi; }\n")
    lib.shim_size.restype = ctypes.c_size_t
    lib.shim_xi_rw.restype = ctypes.POINTER(ctypes.c_double)
    state = ctypes.create_string_buffer(lib.shim_size() + 64)
    lib.ps_sol_init(state)
    rng = np.random.default_rng(5)
    p, n, K, m = pr.p, pr.n, pr.K, pr.m
    ptr = lambda a: a.ctypes.data_as(ctypes.c_void_p)
    for trial in range(4):
        A = rng.normal(size=(p, p)) / np.sqrt(p)         # entries that stay finite over dt at every size
        P = np.asfortranarray(A + A.T)
        Xi = rng.normal(size=(n, K)) * 0.3
        if trial % 2:
            Xi[rng.random(Xi.shape) < 0.6] = 0.0
        x = rng.normal(size=n) * 0.3
        np.ctypeslib.as_array(lib.shim_xi_rw(state), shape=(n * K,))[:] = Xi.ravel(order="F")
        for nsub in (getattr(st.p_update, "substeps", 2), 3):
            ref = [np.asarray(r.full()).ravel(order="F") for r in pr.stepper(nsub)(x, P, Xi, 0.01)]
            Pn, u, V, rho = np.zeros(p * p), np.zeros(m), ctypes.c_double(), ctypes.c_double()
            assert lib.ps_sol_p_update(state, ptr(x), ptr(P), ctypes.c_double(0.01), ctypes.c_long(nsub), ptr(Pn),
                                       ptr(u), ctypes.byref(V), ctypes.byref(rho)) == 0
            for name, got, r in zip(("P", "u", "V", "rho"), (Pn, u, [V.value], [rho.value]), ref):
                scale = max(np.abs(r).max(), 1e-300)
                assert np.abs(np.asarray(got) - r).max() <= 1e-12 * scale, f"{name} differs (trial {trial}, {nsub} substeps)"
            assert np.array_equal(Pn.reshape(p, p), Pn.reshape(p, p).T)      # exactly symmetric


def test_shipped_makefile_flags(tmp_path):
    """The Makefile's own flags (-O3 -ffp-contract=fast, and -march=native when the compiler takes it)
    build the committed pendulum, and its closed loop still equals Python's (FMAs change last bits only)."""
    sy = get_system("pendulum")
    shutil.copytree(os.path.join(ROOT, "generated", "pendulum"), tmp_path / "p")
    subprocess.run(["make", "-s", "-C", str(tmp_path / "p"), "CC=gcc", "pendulum_example"], check=True,
                   capture_output=True, text=True)
    _compare_closed_loop(tmp_path / "p" / "pendulum_example", sy, sy.problem(), sy.settings, sy.paper_x0[0])


# --- the closed loop reproduces Python ---------------------------------------------------------
def test_closed_loop_matches_python(pendulum_dir):
    sy = get_system("pendulum")
    for x0 in (sy.paper_x0[0], sy.sample_x0(0)):
        tr, ctrl, dx = _compare_closed_loop(pendulum_dir / "pendulum_example", sy, sy.problem(), sy.settings, x0)
        assert regulation(tr, sy.x_ref, sy.tolerance)[0]


@pytest.mark.parametrize("variant", ["stiff_retries_and_resets", "saturated", "exact_derivative",
                                     "capped_P_time", "many_substeps", "capped_warm_start",
                                     "p_from_model"])
def test_closed_loop_variants_match_python(tmp_path, variant, monkeypatch):
    """Paths the default run does not take: P retries and resets to P0, active input bounds, the
    measured ẋ (the example then feeds ẋ = f(x, u_prev) to sol_step_xdot, as simulate does), and
    both RK4 policies on stiff updates (p_speed 100 makes the pendulum's P-ODE stiff)."""
    sy = get_system("pendulum")
    if variant == "stiff_retries_and_resets":
        monkeypatch.setattr("solcasadi.pupdate.P_LIMIT", 1.0)     # every update implausible: retries, resets
        pr, st = sy.problem(), sy.settings
    elif variant == "capped_P_time":
        pr, st = sy.problem(), sy.settings.with_(p_speed=100.0, p_max_substeps=4)
    elif variant == "capped_warm_start":     # warm updates capped: further updates make up the P-time
        pr, st = sy.problem(), sy.settings.with_(p_warm_time=1.0, p_warm_step=0.25, p_max_substeps=8)
    elif variant == "many_substeps":
        pr, st = sy.problem(), sy.settings.with_(p_speed=100.0, p_max_substeps=4096)
    elif variant == "p_from_model":          # P held at P0 until the first fit
        pr, st = sy.problem(), sy.settings.with_(p_from_model=True)
    elif variant == "exact_derivative":
        pr, st = sy.problem(), sy.settings.with_(derivative="exact")
    else:
        pr = SOLProblem(sy.make_bases(), 1, sy.Q, sy.R, sy.gamma, sy.x_ref, u_min=-0.2, u_max=0.2)
        st = sy.settings
    generate(pr, str(tmp_path), st, prefix="pv", plant=sy.plant(), duration=10.0, domain=sy.domain)
    _make(tmp_path, "pv_example")
    tr, ctrl, _ = _compare_closed_loop(tmp_path / "pv_example", sy, pr, st, sy.paper_x0[0])
    if variant == "stiff_retries_and_resets":
        assert ctrl.stats.stiff_retries > 0 and ctrl.stats.p_resets > 0
    elif variant == "capped_P_time":
        assert ctrl.stats.capped_updates > 0 and ctrl.stats.p_resets == 0
    elif variant == "many_substeps":
        assert ctrl.stats.stiff_updates > 0
    elif variant == "capped_warm_start":
        assert ctrl.stats.extra["warm_starts"] == 1 and ctrl.stats.capped_updates > 0
        assert ctrl._pupdate.last_warm_time == pytest.approx(1.0, rel=1e-6)
    elif variant == "saturated":
        assert np.abs(tr.u).max() == pytest.approx(0.2)


def test_closed_loop_with_numerically_singular_first_fit(pendulum_dir, pendulum_lib):
    """From the paper's second x0 the first fit (20 samples near x1 = 3.27) has cond(Θ'Θ) ~ 1e15.

    There the regression's answer is fixed by rounding: C's STLSQ and Python's (LAPACK) end with
    different active sets, two models that fit the data equally (their difference is invisible to
    the data, 1e-6 relative), and the closed loops part by up to ~1e-2 mid-run.  What must hold:
    both models are least-squares answers of the same data, and both runs regulate.
    """
    import solcasadi.identify as idf
    sy = get_system("pendulum")
    pr = sy.problem()
    x0 = sy.paper_x0[1]
    fits = []
    orig = idf.stlsq_solves

    def spy(G, B, *a, **k):                  # the fit's solves, recording its data and its answer
        fits.append((G.copy(), B.copy()))
        Xi = yield from orig(G, B, *a, **k)
        fits[-1] += (Xi,)
        return Xi

    idf.stlsq_solves = spy
    try:
        tr = simulate(sy.plant(), sy.controller(0), x0, 10.0, h=sy.settings.h, domain=sy.domain)
    finally:
        idf.stlsq_solves = orig
    G, B, Xi_py = fits[0]
    ds = np.sqrt(np.diag(G))
    assert np.linalg.cond(G / np.outer(ds, ds)) > 1e14
    state = ctypes.create_string_buffer(pendulum_lib.shim_size() + 64)
    pendulum_lib.pendulum_sol_init(state)
    Xi_c = np.zeros(pr.n * pr.K)
    pendulum_lib.pendulum_sol_stlsq(state, np.asfortranarray(G).ctypes.data_as(ctypes.c_void_p),
                                    np.asfortranarray(B).ctypes.data_as(ctypes.c_void_p),
                                    Xi_c.ctypes.data_as(ctypes.c_void_p))
    Xi_c = Xi_c.reshape(pr.n, pr.K, order="F")
    D = Xi_c - Xi_py
    visible = np.sqrt(np.diag(D @ G @ D.T)) / np.sqrt(np.diag(Xi_py @ G @ Xi_py.T))
    assert visible.max() < 1e-5
    cost = lambda X: np.diag(X @ G @ X.T - 2 * X @ B)      # least-squares objective minus const
    np.testing.assert_allclose(cost(Xi_c), cost(Xi_py), rtol=1e-9)
    d = _run_example(pendulum_dir / "pendulum_example", x0)
    assert regulation(tr, sy.x_ref, sy.tolerance)[0] and _reg_csv(d, sy)[0]


def _reg_csv(d, sy):
    from solcasadi.simulate import Trajectory
    X = np.column_stack([d[f"x{i + 1}"] for i in range(sy.n)])
    tr = Trajectory(t=d["t"], x=X, u=np.zeros((len(X) - 1, sy.m)), J=d["J"])
    return regulation(tr, sy.x_ref, sy.tolerance)


def test_user_problem_closed_loop_matches_python(tmp_path):
    """Any problem, not only the benchmarks: n = 3, m = 2, a custom basis, x_ref != 0, one bounded
    input, backward differences, ridge, control every 3 samples, 3 RK4 substeps: its functions
    equal CasADi's and its closed loop equals Python's."""
    pr, st, plant = _user_problem()
    x0 = [0.5, 0.0, 0.3]
    generate(pr, str(tmp_path), st, prefix="myctrl", plant=plant, x0=x0, duration=5.0)
    _make(tmp_path, "myctrl_example")
    _check_functions(_shared_lib(tmp_path, "myctrl"), "myctrl", pr, st, plant, trials=2)
    d = _run_example(tmp_path / "myctrl_example", x0, duration=5.0)
    ctrl = SOLController(pr, st)
    tr = simulate(plant, ctrl, x0, 5.0, h=st.h)
    X = np.column_stack([d[f"x{i + 1}"] for i in range(3)])
    U = np.column_stack([d[f"u{j + 1}"] for j in range(2)])[:-1]
    assert ctrl.summary()["fits"] > 3
    assert np.abs(X - tr.x).max() <= 1e-6 and np.abs(U - tr.u).max() <= 1e-6


def _user_problem():
    import casadi as ca
    from solcasadi import Plant
    from solcasadi import bases as B
    x = B.state(3)
    phi = B.constant(3) + B.linear(3) + B.custom([x[0] * ca.cos(x[1])], ["x1*cos(x2)"]) + B.power(3, 2, which=[2])
    pr = SOLProblem(phi, m=2, Q=np.diag([1.0, 2.0, 0.5]), R=[1.0, 3.0], gamma=0.2, x_ref=[0.1, 0.0, -0.2],
                    u_min=[-2.0, -np.inf], u_max=[2.0, np.inf])
    st = flat_settings(h=0.01, control_every=3, threshold=0.02, capacity=80, min_samples=40, derivative="backward",
                     admit_tol=0.05, ridge=1e-6, p_substeps=3, explore_amplitude=0.5, explore_time=2.0, seed=7)
    xs, us = ca.SX.sym("x", 3), ca.SX.sym("u", 2)
    f = ca.Function("f", [xs, us], [ca.vertcat(xs[1], -2 * ca.sin(xs[0]) - 0.3 * xs[1] + us[0],
                                               -xs[2] + 0.5 * us[1] + 0.2 * xs[0])])
    return pr, st, Plant(f, pr.Q, pr.R, pr.gamma, pr.x_ref)


# --- identification in C -----------------------------------------------------------------------
def test_online_identification_matches_python(tmp_path):
    """Admission, FIFO forgetting, normal-equation refresh and STLSQ, sample by sample."""
    sy = get_system("pendulum")
    pr = sy.problem()
    st = sy.settings.with_(capacity=30, min_samples=12, admit_tol=0.02, threshold=0.05)
    generate_files(render(pr, st, prefix="idt"), tmp_path)
    lib = _shared_lib(tmp_path, "idt")
    lib.shim_size.restype = ctypes.c_size_t
    lib.shim_xi.restype = ctypes.POINTER(ctypes.c_double)
    lib.shim_fits.restype = ctypes.c_long
    state = ctypes.create_string_buffer(lib.shim_size() + 64)
    lib.idt_sol_init(state)
    theta_of = lambda z: np.asarray(pr.theta(z[:pr.n], z[pr.n:])).ravel()     # noqa: E731
    ident = OnlineIdentifier(pr.n, pr.K, st.identification, st.database, row=theta_of, width=pr.n + pr.m)
    rng = np.random.default_rng(3)
    Xi_true = np.zeros((pr.n, pr.K))
    Xi_true[0, 2] = -1.0
    Xi_true[1, [2, 3, 5]] = [-1.0, -19.6, 40.0]
    err = ctypes.c_double()
    admitted_c = []
    for k in range(400):
        x = rng.uniform([-3, -6], [3, 6])
        u = rng.uniform(-1, 1, size=1)
        theta = np.asarray(pr.theta(x, u)).ravel()
        drift = 3.0 * np.sin(0.03 * k) * np.array([0.0, 1.0])        # a slowly changing model
        xdot = Xi_true @ theta + drift + 1e-3 * rng.normal(size=pr.n)
        a_py, e_py = ident.observe(theta, xdot, record=np.r_[x, u])
        a_c = lib.idt_sol_observe(state, x.ctypes.data_as(ctypes.c_void_p), u.ctypes.data_as(ctypes.c_void_p),
                                  xdot.ctypes.data_as(ctypes.c_void_p), ctypes.byref(err))
        assert a_c in (0, 1) and bool(a_c) == a_py and err.value == pytest.approx(e_py, rel=1e-9, abs=1e-12)
        admitted_c.append(a_c)
        if k % 2 == 0:
            ident.fit()
            lib.idt_sol_fit(state)
            Xi_c = np.ctypeslib.as_array(lib.shim_xi(state), shape=(pr.n * pr.K,)).reshape(pr.n, pr.K, order="F")
            np.testing.assert_allclose(Xi_c, ident.Xi, rtol=1e-9, atol=1e-9)
    assert lib.shim_fits(state) == ident.fits > 20
    assert ident.db.total_added > 2 * st.database.capacity     # FIFO forgetting and refreshes happened
    assert 0 < sum(admitted_c) < 400                         # the admission rule rejected some samples


def test_overflowing_samples_are_never_stored(tmp_path):
    """As OnlineIdentifier.observe: a sample with an entry beyond 1e150 or not finite is refused
    (admitted 0, error inf, rejected_samples + 1) and the normal equations stay finite."""
    sy = get_system("pendulum")
    pr = sy.problem()
    generate_files(render(pr, sy.settings, prefix="idt"), tmp_path)
    lib = _shared_lib(tmp_path, "idt", "long shim_rej(idt_sol_state* s) { return s->rejected_samples; }\n")
    lib.shim_size.restype = ctypes.c_size_t
    lib.shim_rej.restype = ctypes.c_long
    state = ctypes.create_string_buffer(lib.shim_size() + 64)
    lib.idt_sol_init(state)
    theta_of = lambda z: np.asarray(pr.theta(z[:pr.n], z[pr.n:])).ravel()     # noqa: E731
    ident = OnlineIdentifier(pr.n, pr.K, Identification(threshold=0.05, min_samples=10), FifoDatabase(capacity=50),
                             row=theta_of, width=pr.n + pr.m)
    err = ctypes.c_double()
    good, u = np.array([0.3, -0.2]), np.array([0.5])
    for x, xdot in ((good, np.array([1e151, 0.0])), (np.array([np.inf, 0.0]), np.zeros(2)),
                    (good, np.array([np.nan, 0.0])), (good, np.array([1.0, 2.0]))):
        with np.errstate(invalid="ignore"):
            theta = theta_of(np.r_[x, u])                  # Θ(inf) has inf and NaN entries
        a_py, e_py = ident.observe(theta, xdot, record=np.r_[x, u])
        a_c = lib.idt_sol_observe(state, x.ctypes.data_as(ctypes.c_void_p), u.ctypes.data_as(ctypes.c_void_p),
                                  xdot.ctypes.data_as(ctypes.c_void_p), ctypes.byref(err))
        assert bool(a_c) == a_py and (err.value == e_py or err.value == pytest.approx(e_py))
    assert lib.shim_rej(state) == ident.rejected_samples == 3
    assert lib.shim_db_size(state) == ident.db.size == 1


def test_stlsq_fallback_minimum_norm(tmp_path):
    """An indefinite, numerically singular G: Cholesky fails in both, both take the minimum-norm solve."""
    import scipy.linalg as sla
    sy = get_system("pendulum")
    pr = sy.problem()
    generate_files(render(pr, sy.settings, prefix="idt"), tmp_path)
    lib = _shared_lib(tmp_path, "idt")
    lib.shim_size.restype = ctypes.c_size_t
    state = ctypes.create_string_buffer(lib.shim_size() + 64)
    lib.idt_sol_init(state)
    rng = np.random.default_rng(1)
    V, _ = np.linalg.qr(rng.normal(size=(pr.K, pr.K)))
    lam = np.array([4.0, 3.0, 2.5, 2.0, 1.5, 1.2, 1.0, 0.8, -0.3, 1e-20])
    G = V @ np.diag(lam) @ V.T
    G = 0.5 * (G + G.T)
    assert np.all(np.diag(G) > 0)
    B = rng.normal(size=(pr.K, pr.n))
    d = np.sqrt(np.diag(G))
    with pytest.raises(np.linalg.LinAlgError):                # Python takes its lstsq fallback too
        sla.cho_factor(G / np.outer(d, d))
    ref = stlsq(G, B, 0.05)
    Gf, Bf, Xi = np.asfortranarray(G), np.asfortranarray(B), np.zeros(pr.n * pr.K)
    lib.idt_sol_stlsq(state, Gf.ctypes.data_as(ctypes.c_void_p), Bf.ctypes.data_as(ctypes.c_void_p),
                      Xi.ctypes.data_as(ctypes.c_void_p))
    np.testing.assert_allclose(Xi.reshape(pr.n, pr.K, order="F"), ref, rtol=1e-8, atol=1e-8 * np.abs(ref).max())


# --- valgrind: no errors, no heap -------------------------------------------------------------
def test_valgrind_no_errors_no_heap(pendulum_dir):
    if shutil.which("valgrind") is None:
        pytest.skip("valgrind is not installed, so memory errors and heap use cannot be checked")
    exe = str(pendulum_dir / "pendulum_example")
    r = subprocess.run(["valgrind", "--error-exitcode=1", "--leak-check=full", exe, "2.0"],
                       capture_output=True, text=True)
    assert r.returncode == 0, r.stderr[-2000:]
    assert "ERROR SUMMARY: 0 errors" in r.stderr
    # quiet mode: the whole run (init + 2000 sol_step + plant) without stdio buffers
    r = subprocess.run(["valgrind", "--error-exitcode=1", exe, "-q", "10"], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr[-2000:]
    assert re.search(r"total heap usage: 0 allocs, 0 frees, 0 bytes allocated", r.stderr), r.stderr[-1000:]
    assert "samples=2000" in r.stderr


def test_valgrind_double_pendulum_no_errors_no_heap(tmp_path):
    """The committed double pendulum (1.3 MB state, on main's stack) through its first fit and warm start."""
    if shutil.which("valgrind") is None:
        pytest.skip("valgrind is not installed, so memory errors and heap use cannot be checked")
    shutil.copytree(os.path.join(ROOT, "generated", "double_pendulum"), tmp_path / "dp")
    _make(tmp_path / "dp", "double_pendulum_example")
    x0 = [repr(float(v)) for v in get_system("double_pendulum").sample_x0(0)]
    r = subprocess.run(["valgrind", "--error-exitcode=1", str(tmp_path / "dp" / "double_pendulum_example"), "-q", "0.4",
                        *x0], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr[-2000:]
    assert "ERROR SUMMARY: 0 errors" in r.stderr
    assert re.search(r"total heap usage: 0 allocs, 0 frees, 0 bytes allocated", r.stderr), r.stderr[-1000:]
    assert "samples=400" in r.stderr and "warm_starts=1" in r.stderr


@pytest.mark.parametrize("name", ["lorenz", "cartpole"])
def test_benchmark_closed_loop_matches_python(tmp_path, name):
    """The committed generated/NAME, built with the strict flags, runs the same 10 s closed loop as
    Python (states to 1e-6, u to 1e-6 relative to max|u|, same fits, admissions, stiff updates,
    retries, resets)."""
    sy = get_system(name)
    shutil.copytree(os.path.join(ROOT, "generated", name), tmp_path / name)
    _make(tmp_path / name, f"{name}_example")
    # the cartpole from seed 0's start: its first 10 s take stiffness-chosen substeps (14 updates)
    x0 = sy.paper_x0[0] if sy.paper_x0 else sy.sample_x0(0)
    tr, ctrl, dx = _compare_closed_loop(tmp_path / name / f"{name}_example", sy, sy.problem(), sy.settings, x0,
                                        u_relative=True)
    print(f"{name}: states within {dx:.2g}, max|u| = {np.abs(tr.u).max():.3g}")
    assert ctrl.stats.stiff_updates > 0          # both benchmarks take the stiffness-chosen substeps


def test_zoo_plant_with_suggested_settings_closed_loop_matches_python(tmp_path):
    """A user's plant with no settings (the ball and beam: the linear class until 2K admitted
    samples, a P warm start at the first model, the admission floor and the exploration band of
    its estimated 0.47 s time scale), generated as `solcasadi codegen` writes it: its closed loop
    equals Python's."""
    from solcasadi import load_system
    from solcasadi.codegen import generate_system
    sy = load_system(os.path.join(ROOT, "examples", "systems", "ball_and_beam.py") + ":system")
    assert sy.settings.identification.model_class_until is not None and sy.settings.p_update.warm_time > 0
    generate_system(sy, str(tmp_path))
    _make(tmp_path, f"{sy.name}_example")
    x0 = sy.sample_x0(0)
    tr, ctrl, dx = _compare_closed_loop(tmp_path / f"{sy.name}_example", sy, sy.problem(), sy.settings, x0,
                                        duration=sy.duration, u_relative=True)
    assert ctrl.identifier.db.total_added > sy.settings.identification.model_class_until   # both classes fitted
    assert regulation(tr, sy.x_ref, sy.tolerance)[0]


def test_double_pendulum_closed_loop_matches_python(tmp_path):
    """The committed generated/double_pendulum (h = 1 ms, control every 10 samples, P-ODE at 10x,
    the odd model class model_class='odd', row weights exp(-x'Qx/1.2^2), a 5 s P warm start at the
    first fit) runs the same first 0.5 s as Python: first fit at 0.2 s, a warm start, refits.
    States to 1e-6, u to 1e-6 relative to max|u| (u reaches ~150 N here).  Not bit-identical: C's
    and LAPACK's Cholesky round differently on these ill-conditioned fits (measured with the odd
    model: states 5.2e-12 apart over the 0.5 s; 3.5e-8 with the linear model class used before commit ecaa5ad)."""
    sy = get_system("double_pendulum")
    shutil.copytree(os.path.join(ROOT, "generated", "double_pendulum"), tmp_path / "dp")
    _make(tmp_path / "dp", "double_pendulum_example")
    _, ctrl, _ = _compare_closed_loop(tmp_path / "dp" / "double_pendulum_example", sy, sy.problem(), sy.settings,
                                      sy.sample_x0(0), duration=0.5, u_relative=True)
    assert ctrl.stats.extra.get("warm_starts") == 1 and ctrl.identifier.fits >= 3   # first fit + refits
    assert isinstance(ctrl._pupdate, SampledUpdate)      # the double pendulum ships the sampled-data law


_DP_SHIM = """
double* shim_p(double_pendulum_sol_state* s) { return s->P; }
void shim_hold_u(double_pendulum_sol_state* s, const double* u) { s->u[0] = u[0]; }
long shim_counter(double_pendulum_sol_state* s, int k) {
  return k == 0 ? s->stiff_updates : k == 1 ? s->stiff_retries : k == 2 ? s->p_resets : k == 3 ? s->control_updates
       : k == 4 ? s->fits : k == 5 ? s->warm_starts : s->db_total_added;
}
"""


def test_double_pendulum_lockstep_with_episode_restart(tmp_path):
    """C and SOLController on the same data: the same x every sample (the plant driven by Python's
    u) and the same held input (Python's u is written into the C state after each step, so both
    regressions see identical rows), through the first episode until the pendulum leaves D (0.6 s)
    and 0.3 s of a second one after reset_episode(reset_P=True), which restarts P from P0 and
    warm-starts it again.  Each sample: P to 1e-6 relative to max|P| and u to 1e-6 relative to the
    largest |u| so far (measured: at most 1.4e-11 with the odd model, 6.6e-8 with the linear
    model class; the fits are ill-conditioned, so C's and LAPACK's Cholesky differ slightly in Xi), and the counters (stiff updates,
    retries, resets, updates, fits, warm starts, admissions) equal.  Without the shared held input
    the u differences enter the next rows and the fits amplify them (1e-4 relative by 0.4 s)."""
    sy = get_system("double_pendulum")
    pr, st, plant = sy.problem(), sy.settings, sy.plant()
    shutil.copytree(os.path.join(ROOT, "generated", "double_pendulum"), tmp_path / "dp")
    lib = _shared_lib(tmp_path / "dp", "double_pendulum", _DP_SHIM)
    lib.shim_size.restype = ctypes.c_size_t
    lib.shim_p.restype = ctypes.POINTER(ctypes.c_double)
    lib.shim_counter.restype = ctypes.c_long
    state = ctypes.create_string_buffer(lib.shim_size() + 64)
    lib.double_pendulum_sol_init(state)
    ctrl = SOLController(pr, st)
    lo, hi = sy.domain
    # from sample_x0(0) the first episode now regulates; from sample_x0(1) it leaves D at 0.64 s
    x, uc, p = sy.sample_x0(1), np.zeros(1), pr.p
    restart_at, worst, u_scale = None, 0.0, 1.0
    for k in range(3000):
        u = ctrl.step(x)
        assert lib.double_pendulum_sol_step(state, x.ctypes.data_as(ctypes.c_void_p),
                                            uc.ctypes.data_as(ctypes.c_void_p)) == 0
        Pc = np.ctypeslib.as_array(lib.shim_p(state), shape=(p * p,)).reshape(p, p, order="F")
        u_scale = max(u_scale, np.abs(u).max())
        dP = np.abs(Pc - ctrl.P).max() / max(np.abs(ctrl.P).max(), 1e-300)
        du = np.abs(uc - u).max() / u_scale
        worst = max(worst, dP, du)
        assert dP <= 1e-6 and du <= 1e-6, f"sample {k}: P differs by {dP:.3g}, u by {du:.3g} (relative)"
        c = [lib.shim_counter(state, i) for i in range(7)]
        py = [ctrl.stats.stiff_updates, ctrl.stats.stiff_retries, ctrl.stats.p_resets, ctrl.stats.control_updates,
              ctrl.identifier.fits, ctrl.stats.extra.get("warm_starts", 0), ctrl.identifier.db.total_added]
        assert c == py, f"counters at sample {k}: C {c}, Python {py}"
        lib.shim_hold_u(state, u.ctypes.data_as(ctypes.c_void_p))
        x = np.asarray(plant.step(x, u, k * st.h, st.h)[0]).ravel()
        if restart_at is None and (np.any(x < lo) or np.any(x > hi)):
            restart_at = k
            x = sy.sample_x0(1)
            ctrl.reset_episode(reset_P=True)
            lib.double_pendulum_sol_reset_episode(state, 1)
        elif restart_at is not None and k >= restart_at + 300:
            break
    assert restart_at is not None, "the first episode was expected to leave D (x0 of seed 1 falls at ~0.64 s)"
    assert ctrl.stats.extra["warm_starts"] == 2 and isinstance(ctrl._pupdate, SampledUpdate)
    assert worst > 0      # not bit-identical (the ill-conditioned fits), and the check would see it


@pytest.mark.parametrize("name, duration", [("pendulum", 10.0), ("double_pendulum", 1.0)])
def test_closed_loop_with_a_wrong_prior_matches_python(tmp_path, name, duration):
    """A 30 %-wrong prior baked into the C (Ξ₀, Ĝ₀, the weight rule; a FIFO database for the pendulum,
    the decaying one and the sampled-data law for the double pendulum): the C acts on it from the
    first sample and its closed loop equals Python's (states to 1e-6, the same fits, admissions and
    warm starts); the float build compiles with the strict flags."""
    from solcasadi.runs import with_wrong_prior
    sy = with_wrong_prior(get_system(name), 3, 0.3)
    generate_files(render_system(sy), tmp_path)
    _make(tmp_path, f"{name}_example")
    x0 = sy.paper_x0[0] if sy.paper_x0 else sy.sample_x0(0)
    ctrl = sy.controller(0, native=False)
    tr, ctrl, dx = _compare_closed_loop(tmp_path / f"{name}_example", sy, sy.problem(), sy.settings, x0,
                                        duration=duration, u_relative=True, ctrl=ctrl)
    assert ctrl.prior is not None and ctrl.identifier.fits > 0
    assert np.any(tr.u[:ctrl.settings.identification.min_samples] != 0)     # acting before the first fit
    (tmp_path / "float").mkdir()
    generate_files(render_system(sy), tmp_path / "float")
    _make(tmp_path / "float", f"{name}_example", real="float")


def test_unsupported_settings_are_refused_by_name():
    sy = get_system("pendulum")
    for change, word in (({"derivative": "smoothed"}, "derivative=Smoothed"), ({"forget_tol": 0.1}, "forgetting"),
                         ({"admit_noise": 3.0}, "admit_noise"), ({"law_filter": 10}, "state_filter")):
        with pytest.raises(ParameterError, match=re.escape(word)):
            render(sy.problem(), sy.settings.with_(**change))


def test_exploration_is_baked_into_the_c():
    """The C's 2πf table is the one the controller's multisines draw (every episode's)."""
    from solcasadi.codegen.context import c_array as _array
    from solcasadi.controller import episode_exploration
    sy = get_system("double_pendulum")
    st = sy.settings
    text = "".join(render(sy.problem(), st, prefix="dp", episodes=3).values())
    sines = [episode_exploration(1, st, e) for e in range(3)]      # as the controller draws them
    w = np.concatenate([(2 * np.pi * q.freqs).ravel() for q in sines])
    assert "EXPLORE_W[EXPLORE_EPISODES * NU * N_SINES] = " + _array(w) + ";" in text


def test_tanh_saturation_closed_loop_matches_python(tmp_path):
    sy = get_system("pendulum")
    pr = SOLProblem(sy.make_bases(), 1, sy.Q, sy.R, sy.gamma, sy.x_ref, u_min=-0.3, u_max=0.5)
    st = sy.settings.with_(**{"control.saturation": "tanh"})
    generate(pr, str(tmp_path), st, prefix="pt", plant=sy.plant(), duration=10.0, domain=sy.domain)
    _make(tmp_path, "pt_example")
    tr, _, _ = _compare_closed_loop(tmp_path / "pt_example", sy, pr, st, sy.paper_x0[0])
    assert -0.3 < tr.u.min() < 0 < tr.u.max() < 0.5


# --- stiff P-ODE: substeps from the stiffness bound, plausibility retries, resets --------------
_LOCKSTEP_SHIM = """
double* shim_p({P}_sol_state* s) {{ return s->P; }}
double* shim_xi_rw({P}_sol_state* s) {{ return s->Xi; }}
void shim_learning({P}_sol_state* s, int on) {{ s->learning = on; }}
long shim_counter({P}_sol_state* s, int k) {{
  return k == 0 ? s->stiff_updates : k == 1 ? s->stiff_retries : k == 2 ? s->p_resets : s->control_updates;
}}
"""


def _lockstep_lib(tmp_path, pr, st, prefix):
    generate(pr, str(tmp_path), st, prefix=prefix)
    lib = _shared_lib(tmp_path, prefix, _LOCKSTEP_SHIM.format(P=prefix))
    lib.shim_size.restype = ctypes.c_size_t
    lib.shim_p.restype = ctypes.POINTER(ctypes.c_double)
    lib.shim_xi_rw.restype = ctypes.POINTER(ctypes.c_double)
    lib.shim_counter.restype = ctypes.c_long
    state = ctypes.create_string_buffer(lib.shim_size() + 64)
    getattr(lib, f"{prefix}_sol_init")(state)
    return lib, state


def _lockstep(lib, state, prefix, pr, ctrl, xs_or_plant, nsteps, h=None):
    """Feed the same x to the C controller and to ``ctrl`` each sample; P (relative to max|P|), u and the
    counters must agree at every sample.  ``xs_or_plant``: a fixed x, or a Plant closing the loop on
    Python's u.  Returns the C counters and the states visited."""
    step = getattr(lib, f"{prefix}_sol_step")
    plant = None if isinstance(xs_or_plant, (list, tuple, np.ndarray)) else xs_or_plant
    x = np.array(xs_or_plant if plant is None else [0.3, 0.0], float)
    uc, p = np.zeros(pr.m), pr.p
    visited = []
    for k in range(nsteps):
        u = ctrl.step(x)
        assert step(state, x.ctypes.data_as(ctypes.c_void_p), uc.ctypes.data_as(ctypes.c_void_p)) == 0
        Pc = np.ctypeslib.as_array(lib.shim_p(state), shape=(p * p,)).reshape(p, p, order="F")
        scale = max(np.abs(ctrl.P).max(), 1e-300)
        assert np.abs(Pc - ctrl.P).max() <= 1e-9 * scale, f"P differs at sample {k}"
        assert np.abs(uc - u).max() <= 1e-9 * max(1.0, np.abs(u).max()), f"u differs at sample {k}"
        c = [lib.shim_counter(state, i) for i in range(4)]
        py = [ctrl.stats.stiff_updates, ctrl.stats.stiff_retries, ctrl.stats.p_resets, ctrl.stats.control_updates]
        assert c == py, f"counters (stiff_updates, stiff_retries, p_resets, control_updates) at sample {k}: C {c}, Python {py}"
        visited.append(x.copy())
        if plant is not None:
            x = np.asarray(plant.step(x, u, k * h, h)[0]).ravel()
    return c, np.array(visited)


@pytest.mark.parametrize("b, case", [(1000.0, "stiff_fixed_point"), (0.0, "negative_diagonal")])
def test_stiff_frozen_model_steps_match_python(tmp_path, b, case):
    """A frozen model that makes the P-ODE stiff (as tests/test_controller.py): C chooses the same
    substeps from p_stiffness as SOLController._advance_P and reaches the same P.
    ``stiff_fixed_point``: ẋ = 1000 x + x u, where fixed substeps settle on a spurious fixed point;
    ``negative_diagonal``: ẋ = 1000 x u, whose first RK4 step from P = 0 (rho = 0, one substep)
    overshoots to a finite, bounded P with a negative diagonal, which must be redone finer."""
    import control
    from solcasadi import bases as B
    import solcasadi.pupdate as U
    # Φ = {x, 1}: the constant basis carries the input gain's constant part (0 here); P's x-x
    # entry follows the scalar Riccati ODE of Φ = x exactly, the others stay 0
    pr = SOLProblem(B.linear(1) + B.constant(1), 1, np.eye(1), 1.0)
    st = flat_settings(min_samples=5, capacity=10, p_substeps=1, p_max_substeps=4096)   # a bound that never bites
    Xi = np.array([[b, 0.0, 1.0, 0.0]]) if case == "stiff_fixed_point" else np.array([[0.0, 0.0, 1000.0, 0.0]])
    ctrl = SOLController(pr, st)
    ctrl.identifier.Xi = Xi.copy()
    ctrl.learning = False
    lib, state = _lockstep_lib(tmp_path, pr, st, "stf")
    np.ctypeslib.as_array(lib.shim_xi_rw(state), shape=(Xi.size,))[:] = Xi.ravel(order="F")
    lib.shim_learning(state, 0)
    rejected = []
    orig = U.plausible

    def spy(P, limit=None):
        ok = orig(P, limit)
        if not ok:
            rejected.append(bool(np.isfinite(P).all() and np.abs(P).max() <= U.P_LIMIT and np.diag(P).min() < 0))
        return ok

    U.plausible = spy
    try:
        counters, _ = _lockstep(lib, state, "stf", pr, ctrl, [0.5], 50)
    finally:
        U.plausible = orig
    assert counters[0] > 0, "the case must need more substeps than p_substeps"
    Acl, Bx = np.array([[Xi[0, 0]]]), np.array([[Xi[0, 2] * 0.5]])
    _, S, _ = control.lqr(Acl, Bx, np.eye(1), np.eye(1))
    Pc = np.ctypeslib.as_array(lib.shim_p(state), shape=(4,))
    assert Pc[0] == pytest.approx(S[0, 0], rel=1e-9)       # the true fixed point, in C too
    assert not Pc[1:].any()
    if case == "negative_diagonal":
        assert counters[1] >= 1 and rejected and all(rejected), "the retry must come from the negative diagonal"
        assert counters[2] == 0


@pytest.mark.parametrize("case", ["stiff_substeps", "bounded"])
def test_stiff_closed_loop_steps_match_python(tmp_path, case):
    """Learning on, a fast plant ẋ₂ = −400x₁ − 40x₂ + g u (the bound 2‖A_c‖∞ ≳ 900/s at dt = 10 ms).
    ``stiff_substeps``: g = 100 and bases {1, x}, which represent the plant; nearly every update takes
    doubled substeps (a bound of 4096 that does not bite), and the loop regulates.  ``bounded``: the
    same plant with max_substeps = 2, whose updates cover less P-time.  (Retries and resets in lock step:
    test_closed_loop_variants_match_python.)"""
    import casadi as ca
    from solcasadi import Plant
    from solcasadi import bases as B
    g, bs, T = 100.0, B.constant(2) + B.linear(2), 3.0
    xs, us = ca.SX.sym("x", 2), ca.SX.sym("u", 1)
    f = ca.Function("f", [xs, us], [ca.vertcat(xs[1], -400 * xs[0] - 40 * xs[1] + g * us[0])])
    pr = SOLProblem(bs, 1, np.diag([10.0, 1.0]), 1.0, 0.1)
    st = flat_settings(h=0.005, control_every=2, threshold=0.01, capacity=200, min_samples=10, p_substeps=1,
                     p_max_substeps=2 if case == "bounded" else 4096,
                     explore_amplitude=0.5, explore_time=2.0, seed=3)
    ctrl = SOLController(pr, st)
    lib, state = _lockstep_lib(tmp_path, pr, st, "stc")
    counters, X = _lockstep(lib, state, "stc", pr, ctrl, Plant(f, pr.Q, pr.R, pr.gamma), int(round(T / st.h)), st.h)
    assert counters[0] > 0
    if case == "bounded":
        assert ctrl.stats.capped_updates > 0
    assert np.abs(X[-1]).max() < 1e-3


# --- the C P steps against Python ---------------------------------------------------------------
def _ptr(a):
    return a.ctypes.data_as(ctypes.c_void_p)


def _p_step_lib(tmp_path, pr, st, prefix):
    """The driver alone as a shared library with a shim writing Xi, and an initialised state."""
    generate(pr, str(tmp_path), st, prefix=prefix)
    lib = _shared_lib(tmp_path, prefix, f"double* shim_xi_rw({prefix}_sol_state* s) {{ return s->Xi; }}\n")
    lib.shim_size.restype = ctypes.c_size_t
    lib.shim_xi_rw.restype = ctypes.POINTER(ctypes.c_double)
    state = ctypes.create_string_buffer(lib.shim_size() + 64)
    getattr(lib, f"{prefix}_sol_init")(state)
    return lib, state


@pytest.mark.parametrize("system", ["pendulum", "double_pendulum"])
def test_driver_sampled_p_step_equals_python(tmp_path, system):
    """PREFIX_sol_p_sampled equals solcasadi.sampled.SampledUpdate (the same CasADi functions) on random
    P ⪰ 0 and random Xi, for k = 0, 1, 10 (one by one), 17 and 500 (binary powers) iterations, with
    models whose ZOH needs no squaring and some."""
    from solcasadi.sampled import STEPWISE_MAX, SampledUpdate
    sy = get_system(system)
    pr, st = sy.problem(), sy.settings.with_(law="sampled")
    lib, state = _p_step_lib(tmp_path, pr, st, "ps")
    rng = np.random.default_rng(8)
    p, n, K, m = pr.p, pr.n, pr.K, pr.m
    up = SampledUpdate(pr, st.control_every * st.h)
    squarings = set()
    for trial in range(4):
        A = rng.normal(size=(p, p)) * 0.3
        P = np.asfortranarray(A @ A.T)
        Xi = rng.normal(size=(n, K)) * (0.5 if trial < 2 else 20.0)
        x = rng.normal(size=n) * 0.3
        squarings.add(int(up._f["sd_base"](x, Xi)[2][0, 0]))
        np.ctypeslib.as_array(lib.shim_xi_rw(state), shape=(n * K,))[:] = Xi.ravel(order="F")
        *triple, L = up._zoh(x, Xi)
        for k in (0, 1, 10, STEPWISE_MAX + 1, 500):
            Pr = up.iterate(P.copy(), triple, L, k)
            ur, Vr = up._law(x, Pr, L)
            Pn, u, V = np.zeros(p * p), np.zeros(m), ctypes.c_double()
            assert lib.ps_sol_p_sampled(state, _ptr(x), _ptr(P), ctypes.c_long(k), _ptr(Pn), _ptr(u), ctypes.byref(V)) == 0
            for name, g, r in zip(("P", "u", "V"), (Pn.reshape(p, p, order="F"), u, V.value), (Pr, ur, Vr)):
                scale = max(np.abs(r).max(), 1e-300)
                assert np.abs(np.asarray(g) - r).max() <= 1e-12 * scale, f"{name} differs (trial {trial}, k {k})"
    assert 0 in squarings and max(squarings) > 0


@pytest.mark.parametrize("variant", ["plain", "warm_start", "resets", "p_from_model", "half_speed"])
def test_sampled_law_closed_loop_matches_python(tmp_path, variant, monkeypatch):
    """The pendulum's example with law='sampled' against the Python closed loop (states to 1e-6, the
    counters equal): as shipped, with a warm start (one call of 200 iterations: binary powers), with
    p_limit low enough that updates reset P to P0, with P held until the first fit, and with
    p_speed 0.5 (an iteration every other update).  The float build compiles with -Werror too."""
    sy = get_system("pendulum")
    pr = sy.problem()
    if variant == "resets":
        monkeypatch.setattr("solcasadi.pupdate.P_LIMIT", 1.0)     # updates reset P to P0
    st = sy.settings.with_(law="sampled", **{"plain": {}, "warm_start": {"p_warm_time": 2.0, "p_speed": 5.0},
                                              "resets": {}, "p_from_model": {"p_from_model": True},
                                              "half_speed": {"p_speed": 0.5}}[variant])
    generate(pr, str(tmp_path), st, prefix="pq", plant=sy.plant(), duration=10.0, domain=sy.domain)
    _make(tmp_path, "pq_example")
    tr, ctrl, _ = _compare_closed_loop(tmp_path / "pq_example", sy, pr, st, sy.paper_x0[0])
    if variant == "resets":
        assert ctrl.stats.p_resets > 0
    elif variant == "warm_start":
        assert ctrl.stats.extra["warm_starts"] >= 1 and ctrl._pupdate.last_work in (200, 5)
    elif variant == "plain":
        _make(tmp_path, "clean")
        _make(tmp_path, "pq_example", real="float")


def test_medium_size_lockstep_matches_python(tmp_path):
    """The six-state chain of examples/systems/coupled_pendulums.py (p = 28, m = 3, K = 112; the P
    update is the kernels and a fit can be spread over samples) with its suggested settings: C and
    SOLController on the same x every sample (the plant driven by Python's u) through the first
    fit (224 samples), a warm start over two control updates, and 1.3 s of learning control; P to 1e-9 relative to max|P|, u to 1e-9
    relative to max(1, |u|) and the counters equal at every sample, and every fit adopted at the
    same sample with Xi to 1e-9 relative to max|Xi|.

    After each fit the C's model is set to Python's: these regressions (K = 112 on a few hundred
    samples) are ill-conditioned, and left to themselves the rounding differences of LAPACK's and
    the C's Cholesky (3e-11 relative at the first fits) grow through u and the database by about
    1.5x per sample (u parts by 1.7e-9 at sample 246), with or without FMA."""
    sy = _chain(6)
    pr, st, plant = sy.problem(), sy.settings, sy.plant()
    lib, state = _lockstep_lib(tmp_path, pr, st, "mid")
    lib.shim_fits.restype = ctypes.c_long
    ctrl = SOLController(pr, st, native=True)
    p, n, K, x, uc = pr.p, pr.n, pr.K, sy.sample_x0(3), np.zeros(pr.m)
    worst, warm_samples = 0.0, 0
    for k in range(500):
        fits = ctrl.identifier.fits
        u = ctrl.step(x)
        warm_samples += ctrl._warm_progress[1] > 0       # a warm start under way after this sample
        assert lib.mid_sol_step(state, x.ctypes.data_as(ctypes.c_void_p), uc.ctypes.data_as(ctypes.c_void_p)) == 0
        Pc = np.ctypeslib.as_array(lib.shim_p(state), shape=(p * p,)).reshape(p, p, order="F")
        dP = np.abs(Pc - ctrl.P).max() / max(np.abs(ctrl.P).max(), 1e-300)
        du = np.abs(uc - u).max() / max(1.0, np.abs(u).max())
        worst = max(worst, dP, du)
        assert dP <= 1e-9 and du <= 1e-9, f"sample {k}: P differs by {dP:.3g}, u by {du:.3g} (relative)"
        c = [lib.shim_counter(state, i) for i in range(4)]
        py = [ctrl.stats.stiff_updates, ctrl.stats.stiff_retries, ctrl.stats.p_resets, ctrl.stats.control_updates]
        assert c == py, f"counters at sample {k}: C {c}, Python {py}"
        assert lib.shim_fits(state) == ctrl.identifier.fits, f"fits at sample {k}"
        if ctrl.identifier.fits > fits:
            Xc = np.ctypeslib.as_array(lib.shim_xi_rw(state), shape=(n * K,))
            dXi = np.abs(Xc.reshape(n, K, order="F") - ctrl.Xi).max() / max(np.abs(ctrl.Xi).max(), 1e-300)
            worst = max(worst, dXi)
            assert dXi <= 1e-9, f"sample {k}: the fits differ by {dXi:.3g} (relative)"
            Xc[:] = ctrl.Xi.ravel(order="F")
        x = np.asarray(plant.step(x, u, k * st.h, st.h)[0]).ravel()
    assert ctrl.identifier.fits >= 2 and np.abs(ctrl.P).max() > 0
    # its 50 warm-start updates take two control updates (pupdate.warm_chunk: 27)
    assert ctrl._pupdate.warm_chunk < 50 and warm_samples >= 1 and ctrl.stats.extra["warm_starts"] == 1
    print(f"medium-size lock step: worst relative difference {worst:.2g}")
