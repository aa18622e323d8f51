"""``solcasadi bench``: where the time of the online loop goes, as ratios against plain numpy.

For each benchmark system it measures medians of

(a) one control update through our compiled path, called from Python
    (all RK4 substeps of P, the control law, V): ``FastFunction(sol_update)``;
(b) the baseline a user would write: the paper's formulas in numpy
    (Φ and ∂Φ/∂x from a CasADi call, the P-ODE stages as numpy matrix products);
(c) the generated C P step in a C loop, when the code generator is available (what the
    generated ``sol_step`` runs: the sampled-data law's update for the double pendulum, which
    ships it; (a) and (b) are the continuous law's update for every system);
(d) identification per admitted sample and per refit, at N_d = 100, 300, 1000:
    ours (normal equations updated in O(K²), STLSQ on the K×K system) against a
    numpy refit of the whole database (least squares on N_d×K rows per STLSQ pass);
(e) a whole learning run's real-time factor (simulated s per wall s);
(f) the peer's recipe on the same data, in the same run: sindy-rl's ``farsi2020``
    controller, i.e. a pysindy STLSQ refit of the database plus scipy's
    ``solve_ivp`` (RK45, its default tolerances) for P at every update
    (:class:`PeerBaseline`), timed alternately with ours.

Each is printed as a ratio against the numpy baseline of the same run: absolute
times are noisy on shared machines.  ``speedup_vs_numpy`` compares one online
control update, identification included: ours (one sample added + refit on the
normal equations + compiled P step) against numpy (full refit + numpy P step).

The numpy and peer baselines live here, not in the library.
"""

from __future__ import annotations

import json
import os
import time

import casadi as ca
import numpy as np

from solcasadi.fastcall import FastFunction, native_available
from solcasadi.identify import Database, stlsq
from solcasadi.systems import SYSTEMS, get_system

__all__ = ["report", "bench_system", "bench_all", "scaling_study", "sweep_speedup", "PeerBaseline",
           "record_sampled_updates", "sampled_update_cost"]


def _median_time(fn, repeat: int, inner: int = 1) -> float:
    """Median seconds per call over ``repeat`` batches of ``inner`` calls."""
    ts = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        for _ in range(inner):
            fn()
        ts.append((time.perf_counter() - t0) / inner)
    return float(np.median(ts))


# --- the numpy baseline ---------------------------------------------------------------
class NumpyBaseline:
    """The paper's formulas in numpy: what a user would write without solcasadi's symbolic path."""

    def __init__(self, problem):
        self.pr = problem
        self.phi_G = ca.Function("phi_G", [problem.bases.x], [problem.bases.phi, problem.bases.jacobian])

    def update(self, x, P, Xi, dt, substeps):
        pr = self.pr
        phi, G = (np.asarray(a) for a in self.phi_G(x))
        phi = phi.ravel()
        p, m = pr.p, pr.m
        W = Xi[:, :p]
        S = sum(np.outer(Xi[:, p * (j + 1):p * (j + 2)] @ phi, Xi[:, p * (j + 1):p * (j + 2)] @ phi) / pr.r[j]
                for j in range(m))

        def rhs(P):
            return pr.Qbar + P @ G @ W + W.T @ G.T @ P - pr.gamma * P - P @ G @ S @ G.T @ P

        h = dt / substeps
        for _ in range(substeps):
            k1 = rhs(P); k2 = rhs(P + h / 2 * k1); k3 = rhs(P + h / 2 * k2); k4 = rhs(P + h * k3)
            P = P + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
            P = 0.5 * (P + P.T)
        u = np.array([-phi @ P @ G @ Xi[:, p * (j + 1):p * (j + 2)] @ phi / pr.r[j] for j in range(m)])
        return P, u, phi @ P @ phi

    @staticmethod
    def refit(T, Y, lam, max_iter=20):
        """STLSQ by least squares on the whole database (numpy lstsq per pass and output)."""
        n, K = Y.shape[1], T.shape[1]
        Xi = np.zeros((n, K))
        for i in range(n):
            active = np.ones(K, bool)
            for _ in range(max_iter):
                c = np.zeros(K)
                c[active] = np.linalg.lstsq(T[:, active], Y[:, i], rcond=None)[0]
                new = active & (np.abs(c) >= lam)
                if np.array_equal(new, active):
                    break
                active = new
            Xi[i] = np.where(active, c, 0.0)
        return Xi


def _alternating(fns, repeat: int, inner: int = 1) -> list[float]:
    """Median seconds per call of each of ``fns``, their batches interleaved (A B A B ...) so that
    a burst of load on a shared machine hits all of them alike."""
    ts = [[] for _ in fns]
    for _ in range(repeat):
        for k, fn in enumerate(fns):
            t0 = time.perf_counter()
            for _ in range(inner):
                fn()
            ts[k].append((time.perf_counter() - t0) / inner)
    return [float(np.median(t)) for t in ts]


class PeerBaseline:
    """The peer's recipe (sindy-rl's ``Farsi2020Controller``): a pysindy STLSQ refit of the whole
    database, then ``scipy.integrate.solve_ivp`` (RK45, default tolerances) of the P-ODE over dt with
    its right-hand side in numpy (the peer's ``pDot``).  Φ and ∂Φ/∂x come from one CasADi call (the
    peer lambdifies its library; the P-ODE stages dominate either way)."""

    def __init__(self, problem, threshold: float, ridge: float = 0.0):
        import pysindy as ps
        self.pr = problem
        self.np = NumpyBaseline(problem)
        self.optimizer = ps.STLSQ(threshold=threshold, alpha=ridge, max_iter=20)

    def refit(self, T, Y):
        """Ξ (n × K) by pysindy's STLSQ on the database rows T (N × K), Y (N × n)."""
        self.optimizer.fit(T, Y)
        return self.optimizer.coef_

    def update(self, x, P, Xi, dt):
        from scipy.integrate import solve_ivp
        pr, p, m = self.pr, self.pr.p, self.pr.m
        phi, G = (np.asarray(a) for a in self.np.phi_G(x))
        phi = phi.ravel()
        W = Xi[:, :p]
        S = sum(np.outer(Xi[:, p * (j + 1):p * (j + 2)] @ phi, Xi[:, p * (j + 1):p * (j + 2)] @ phi) / pr.r[j]
                for j in range(m))

        def rhs(t, y):
            P = y.reshape(p, p)
            return (pr.Qbar + P @ G @ W + W.T @ G.T @ P - pr.gamma * P - P @ G @ S @ G.T @ P).ravel()

        P = solve_ivp(rhs, (0.0, dt), P.ravel()).y[:, -1].reshape(p, p)
        u = np.array([-phi @ P @ G @ Xi[:, p * (j + 1):p * (j + 2)] @ phi / pr.r[j] for j in range(m)])
        return P, u, phi @ P @ phi


def _c_step_time(system_name: str) -> float | None:
    """Median seconds of the generated C control update (P step + control law) in a C loop, or None without gcc."""
    import shutil
    if shutil.which("gcc") is None or shutil.which("make") is None:
        return None
    from solcasadi.codegen import render_system
    from benchmarks.codegen import measure
    from solcasadi.exceptions import SolcasadiError
    try:
        files = render_system(system_name)
    except SolcasadiError:        # settings the C driver does not implement: no C number
        return None
    return measure(files, system_name)["p_step_us"][0] * 1e-6      # (median, min, max) over runs


def bench_system(name: str, repeat: int = 30, database_sizes=(100, 300, 1000), seed: int = 0) -> dict:
    """All medians (in µs) and ratios for one benchmark system."""
    system = get_system(name)
    pr = system.problem()
    s = system.settings
    rng = np.random.default_rng(seed)
    native = native_available()
    x0 = system.sample_x0(seed) - pr.x_ref
    # a realistic model and P: the end of a short learning run
    from solcasadi.runs import run_learning
    _, ctrl, _ = run_learning(system, x0 + pr.x_ref, seed, episodes=1, duration=min(2.0, system.duration))
    Xi, P = ctrl.Xi.copy(), ctrl.P.copy()
    if not np.any(Xi):
        Xi = rng.normal(size=Xi.shape) * 0.1
    x = x0 * 0.1
    dt = s.control_every * s.h * s.p_update.speed
    sub = getattr(s.p_update, "substeps", 2)           # the sampled-data law has none: the default's
    thr, ridge = s.identification.threshold, s.identification.ridge

    fast = FastFunction(pr.stepper(sub), native)
    base = NumpyBaseline(pr)
    ours_P, ours_u = (np.array(a) for a in fast(x, P, Xi, dt)[:2])
    np_P, np_u, _ = base.update(x, P, Xi, dt, sub)
    agree = float(np.abs(ours_P - np_P).max() / max(1.0, np.abs(np_P).max()))

    t_a = _median_time(lambda: fast(x, P, Xi, dt), repeat, 20)
    t_b = _median_time(lambda: base.update(x, P, Xi, dt, sub), repeat, 5)
    t_c = _c_step_time(name)

    # identification on synthetic rows of the right width (cost depends on sizes only)
    ident = {}
    K, n = pr.K, pr.n
    for N in database_sizes:
        T = rng.normal(size=(N, K))
        Y = T @ rng.normal(size=(K, n)) + 1e-3 * rng.normal(size=(N, n))
        db = Database(K, n, N)
        for t, y in zip(T, Y):
            db.add(t, y)
        row_t, row_y = rng.normal(size=K), rng.normal(size=n)
        add = _median_time(lambda: db.add(row_t, row_y), repeat, 50)
        refit = _median_time(lambda: stlsq(db.G, db.B, thr, ridge), repeat, 3)
        full = _median_time(lambda: NumpyBaseline.refit(T, Y, thr), max(5, repeat // 3), 1)
        ident[str(N)] = {"add_sample_us": add * 1e6, "refit_us": refit * 1e6, "numpy_full_refit_us": full * 1e6,
                         "refit_speedup": full / (add + refit)}

    # (f) the peer's recipe against ours, alternated, on the same database and P data
    peer = PeerBaseline(pr, thr, ridge)
    N = s.database.capacity
    T = rng.normal(size=(N, K))
    Y = T @ rng.normal(size=(K, n)) + 1e-3 * rng.normal(size=(N, n))
    db = Database(K, n, N)
    for t, y in zip(T, Y):
        db.add(t, y)
    row_t, row_y = T[0].copy(), Y[0].copy()

    def ours_online():
        db.add(row_t, row_y)
        stlsq(db.G, db.B, thr, ridge)
        fast(x, P, Xi, dt)

    def peer_online():
        peer.refit(T, Y)
        peer.update(x, P, Xi, dt)

    t_ours, t_peer = _alternating([ours_online, peer_online], max(5, repeat // 3))
    peer_P = peer.update(x, P, Xi, dt)[0]

    # (e) real-time factor of a whole learning run
    t0 = time.perf_counter()
    res, _, _ = run_learning(system, None, seed, episodes=1)
    wall = time.perf_counter() - t0
    rtf = res["duration"] / wall

    Nd = str(min(database_sizes, key=lambda v: abs(v - s.database.capacity)))
    ours_update = t_a + (ident[Nd]["add_sample_us"] + ident[Nd]["refit_us"]) * 1e-6
    numpy_update = t_b + ident[Nd]["numpy_full_refit_us"] * 1e-6
    out = {
        "p": pr.p, "K": pr.K, "native": native, "substeps": sub,
        "control_update_us": t_a * 1e6,
        "numpy_control_update_us": t_b * 1e6,
        "control_update_ratio_vs_numpy": t_b / t_a,
        "c_step_us": None if t_c is None else t_c * 1e6,
        # the C times the update sol_step runs: a ratio against the numpy continuous update only
        # where that is the same update
        "c_step_law": s.p_update.kind,
        "c_step_ratio_vs_numpy": None if t_c is None or s.p_update.kind != "continuous" else t_b / t_c,
        "max_rel_diff_vs_numpy": agree,
        "identification": ident,
        "identification_database_size": int(Nd),
        "online_update_us": ours_update * 1e6,
        "numpy_online_update_us": numpy_update * 1e6,
        "speedup_vs_numpy": numpy_update / ours_update,
        "learning_run_wall_s": wall,
        "learning_run_simulated_s": res["duration"],
        "real_time_factor": rtf,
        "peer_database_size": N,
        "ours_online_update_alternated_us": t_ours * 1e6,
        "peer_online_update_us": t_peer * 1e6,
        "speedup_vs_peer": t_peer / t_ours,
        "peer_max_rel_diff_P": float(np.abs(peer_P - ours_P).max() / max(1.0, np.abs(ours_P).max())),
    }
    return out


def scaling_study(ps=(5, 10, 15, 20, 30, 40, 60), repeat: int = 15, plot: str | None = None) -> dict:
    """P-update cost against p, beside one recursive-least-squares update on the same L = p(p+1)/2 parameters.

    Returns the times and the fitted log-log exponents (in p and in L).
    """
    from solcasadi import bases as B
    from solcasadi.problem import SOLProblem
    native = native_available()
    rng = np.random.default_rng(0)
    rows = []
    for p in ps:
        x = B.state(2)
        extra = [ca.sin((k + 1) * x[0]) * ca.cos((k // 2 + 1) * x[1]) for k in range(p - 3)]
        bases = B.constant(2) + B.linear(2) + B.custom(extra, names=[f"b{k}" for k in range(p - 3)])
        pr = SOLProblem(bases, 1, np.eye(2), 1.0, gamma=0.1)
        f = FastFunction(pr.stepper(1), native)
        xv = rng.normal(size=2) * 0.1
        Xi = rng.normal(size=(2, pr.K)) * 0.1
        A = rng.normal(size=(p, p)) * 0.01
        P = A @ A.T
        t_sol = _median_time(lambda: f(xv, P, Xi, 0.01), repeat, 10)
        L = p * (p + 1) // 2
        Pc = np.eye(L)
        th = np.zeros(L)
        phi = rng.normal(size=L)

        def rls():
            # one RLS update of L parameters: gain, estimate, covariance (the L² outer product dominates)
            nonlocal Pc, th
            Pphi = Pc @ phi
            k = Pphi / (1.0 + phi @ Pphi)
            th = th + k * (1.0 - phi @ th)
            Pc = Pc - np.outer(k, Pphi)

        t_rls = _median_time(rls, repeat, 3)
        rows.append({"p": p, "L": L, "sol_p_update_us": t_sol * 1e6, "rls_update_us": t_rls * 1e6})
    lp = np.log([r["p"] for r in rows]); lL = np.log([r["L"] for r in rows])
    ls = np.log([r["sol_p_update_us"] for r in rows]); lr = np.log([r["rls_update_us"] for r in rows])
    # fit on the upper half, where arithmetic (not call overhead) dominates
    half = slice(len(rows) // 2, None)
    out = {
        "rows": rows, "native": native,
        "sol_exponent_in_p": float(np.polyfit(lp[half], ls[half], 1)[0]),
        "sol_exponent_in_L": float(np.polyfit(lL[half], ls[half], 1)[0]),
        "rls_exponent_in_L": float(np.polyfit(lL[half], lr[half], 1)[0]),
    }
    if plot:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
        fig, ax = plt.subplots(figsize=(6, 4.5))
        Ls = [r["L"] for r in rows]
        ax.loglog(Ls, [r["sol_p_update_us"] for r in rows], "o-",
                  label=f"SOL P update (fitted L^{out['sol_exponent_in_L']:.2f})")
        ax.loglog(Ls, [r["rls_update_us"] for r in rows], "s-",
                  label=f"RLS update, numpy (fitted L^{out['rls_exponent_in_L']:.2f})")
        ax.set_xlabel("L = p(p+1)/2 value parameters")
        ax.set_ylabel("time per update [µs]")
        ax.set_title("Cost of one update against the number of value parameters")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend()
        fig.tight_layout()
        fig.savefig(plot, dpi=110)
        plt.close(fig)
        out["plot"] = plot
    return out


def _process_tree_cpu() -> float:
    """CPU seconds of this process plus its waited-for children (the pool's workers, once joined)."""
    t = os.times()
    return t.user + t.system + t.children_user + t.children_system


def _steal_seconds():
    """The host's steal time so far, all vCPUs (Linux /proc/stat, USER_HZ = 100); None elsewhere."""
    try:
        with open("/proc/stat") as fh:
            return int(fh.readline().split()[8]) / 100.0
    except (OSError, IndexError, ValueError):
        return None


def _timed_sweep(system, seeds, workers):
    from solcasadi.runs import sweep
    c0, s0 = _process_tree_cpu(), _steal_seconds()
    r = sweep(system, seeds, 0, workers=workers, with_lqr=False)
    c1, s1 = _process_tree_cpu(), _steal_seconds()
    return r, c1 - c0, (None if s0 is None or s1 is None else s1 - s0)


def sweep_speedup(system: str = "pendulum", seeds: int = 20, workers: int = 2, repeat: int = 7) -> dict:
    """Wall time of a sweep on ``workers`` processes against the serial run, and that the results agree.

    Serial and pooled sweeps alternate ``repeat`` times and the medians are
    compared, so a burst of load on the shared machine hits both sides alike.
    ``ratio_range`` gives the smallest and largest per-pair ratio: on a shared
    VM a 1.5 s pendulum sweep varies by tens of percent from run to run
    (lab/records/2026-12-16-sweep-scaling.md), so one pair says little.

    Two fields say how much of a ratio is the machine: ``cpu_ratio``, the
    median over pairs of the CPU time the pooled sweep's processes used
    against the serial sweep's for the same seeds (1 when two busy cores run
    as fast as one), and ``steal_s``, the host's steal time during the serial
    and the pooled runs in total (Linux; None elsewhere).
    """
    strip = lambda r: [{k: v for k, v in row.items() if k != "wall_time"} for row in r["runs"]]  # noqa: E731
    serial, pooled, cpu, steal, identical = [], [], [], [[], []], True
    for _ in range(repeat):
        a, ca_, sa = _timed_sweep(system, seeds, 1)
        b, cb, sb = _timed_sweep(system, seeds, workers)
        serial.append(a["wall_time"])
        pooled.append(b["wall_time"])
        cpu.append(cb / ca_ if ca_ > 0 else float("nan"))
        steal[0].append(sa)
        steal[1].append(sb)
        identical = identical and strip(a) == strip(b)
    s, p = float(np.median(serial)), float(np.median(pooled))
    pair = np.array(pooled) / np.array(serial)
    st = None if None in steal[0] + steal[1] else [float(sum(steal[0])), float(sum(steal[1]))]
    return {"system": system, "seeds": seeds, "workers": workers, "repeat": repeat, "serial_s": s,
            "parallel_s": p, "ratio": p / s, "ratio_range": [float(pair.min()), float(pair.max())],
            "cpu_ratio": float(np.median(cpu)), "steal_s": st, "identical": identical}


def _one_blas_thread():
    """Both sides single-threaded: a BLAS thread pool fighting for 2 loaded cores distorts small solves."""
    from threadpoolctl import threadpool_limits
    return threadpool_limits(limits=1)


def bench_all(systems=None, repeat: int = 30, progress: bool = False) -> dict:
    """``{"systems": {NAME: {...}}}`` for every registered benchmark (or the ones named)."""
    names = list(systems or SYSTEMS)
    it = names
    if progress:
        from tqdm.auto import tqdm
        it = tqdm(names, desc="bench", unit="system", disable=None)
    with _one_blas_thread():
        return {"systems": {n: bench_system(n, repeat) for n in it}}


# --- the P-update methods on recorded runs ------------------------------------------------------
def _build_harness(d: str, files: dict, prefix: str, template: str, cc: str, cflags: str) -> str:
    """Write the rendered ``files`` and the harness ``template`` into ``d``, compile them; the executable's path."""
    import subprocess
    from solcasadi.codegen.renderer import fill
    for fn, text in files.items():
        with open(os.path.join(d, fn), "w") as fh:
            fh.write(text)
    with open(os.path.join(d, "harness.c"), "w") as fh:
        fh.write(fill(template, {"P": prefix, "UP": prefix.upper()}))
    exe = os.path.join(d, "harness")
    subprocess.run([cc, *cflags.split(), "-I", d, os.path.join(d, "harness.c"), os.path.join(d, f"{prefix}_sol.c"),
                    os.path.join(d, f"{prefix}_kernels.c"), os.path.join(d, f"{prefix}_funcs.c"), "-o", exe, "-lm"],
                   check=True, capture_output=True)
    return exe


def record_sampled_updates(run) -> list[dict]:
    """Every update of :class:`~solcasadi.sampled.SampledUpdate` (control updates and warm starts) made
    while ``run()`` runs: its inputs (x − x_ref, P, Ξ, iterations k)."""
    from solcasadi.sampled import SampledUpdate
    recs = []
    orig = SampledUpdate._iterate

    def _iterate(self, xt, P, Xi, k, stats):
        recs.append({"x": np.array(xt, float), "P": np.array(P, float), "Xi": np.array(Xi, float), "k": int(k)})
        return orig(self, xt, P, Xi, k, stats)

    SampledUpdate._iterate = _iterate
    try:
        run()
    finally:
        SampledUpdate._iterate = orig
    return recs


def _sampled_case(case: str, seed: int):
    """(problem, settings, records) of one learning run with the sampled-data law: a benchmark by
    its own settings, or a gymnasium env by :func:`solcasadi.gym.learn`'s defaults (10 episodes,
    stopping at the first full one)."""
    if case in SYSTEMS:
        from solcasadi.runs import run_learning
        system = get_system(case)
        s = system.settings.with_(law="sampled")
        return system.problem(), s, record_sampled_updates(lambda: run_learning(system, None, seed, settings=s))
    import gymnasium as gym
    from solcasadi.gym import learn
    out = {}

    def run():
        env = gym.make(case)
        try:
            out["r"] = learn(env, episodes=10, seed=seed, stop_on_success=True)
        finally:
            env.close()
    recs = record_sampled_updates(run)
    return out["r"].problem, out["r"].settings, recs


def sampled_update_cost(cases=("double_pendulum", "InvertedDoublePendulum-v5"), seed: int = 0,
                        repeat: int = 3, cc: str = "gcc", cflags: str = "-std=c99 -O3 -ffp-contract=fast") -> dict:
    """The cost of the sampled-data law's updates over one recorded learning run per case.

    Python: each recorded update replayed through a fresh :class:`~solcasadi.sampled.SampledUpdate`
    (the minimum of ``repeat`` calls, seconds). C: the instructions (valgrind callgrind) of
    ``PREFIX_sol_p_sampled`` on the host build; the cost depends only on the number of squarings s
    and of iterations k, so one update per distinct (s, k) is counted and the counts are spread
    over the run.  Each is reported as median and worst over the control updates, over the warm
    starts (k > :data:`~solcasadi.sampled.STEPWISE_MAX`), and the worst over the median control update.
    """
    import re
    import shutil
    import subprocess
    import tempfile
    from solcasadi.codegen import render
    from solcasadi.sampled import STEPWISE_MAX, SampledUpdate
    if shutil.which("valgrind") is None or shutil.which(cc) is None:
        raise RuntimeError("sampled_update_cost needs valgrind and a C compiler")
    out = {}
    for case in cases:
        pr, s, recs = _sampled_case(case, seed)
        up = SampledUpdate(pr, s.control_every * s.h, native=native_available())
        sq = np.array([int(up._f["sd_base"](r["x"], r["Xi"])[2][0, 0]) for r in recs])
        ks = np.array([r["k"] for r in recs])
        secs = []
        for r in recs:
            best = np.inf
            for _ in range(repeat):
                t0 = time.perf_counter()
                up._iterate(r["x"], r["P"], r["Xi"], r["k"], None)
                best = min(best, time.perf_counter() - t0)
            secs.append(best)
        secs = np.array(secs)
        instr = {}
        with tempfile.TemporaryDirectory() as d:
            exe = _build_harness(d, render(pr, s, prefix="sc"), "sc", "p_sampled_harness.c.in", cc, cflags)
            for key in sorted(set(zip(sq.tolist(), ks.tolist()))):
                r = recs[int(np.flatnonzero((sq == key[0]) & (ks == key[1]))[0])]
                path = os.path.join(d, "rec.bin")
                np.concatenate([r["x"], r["P"].ravel(order="F"), r["Xi"].ravel(order="F"),
                                [r["k"]]]).astype(np.float64).tofile(path)
                run = subprocess.run(["valgrind", "--tool=callgrind", "--toggle-collect=sc_sol_p_sampled",
                                      "--callgrind-out-file=/dev/null", exe, path], capture_output=True, text=True)
                m = re.search(r"Collected\s*:\s*(\d+)", run.stderr)
                instr[key] = int(m.group(1)) if m else np.nan
        ci = np.array([instr[(a, b)] for a, b in zip(sq, ks)], float)
        warm = ks > STEPWISE_MAX

        def stat(v):
            return None if v.size == 0 else {"median": float(np.median(v)), "worst": float(np.max(v))}
        res = {"updates": int((~warm).sum()), "warm_starts": int(warm.sum()), "p": pr.p, "m": pr.m,
               "hold": s.control_every * s.h, "squarings": {"median": float(np.median(sq)), "worst": int(sq.max())},
               "python_s": {"control": stat(secs[~warm]), "warm": stat(secs[warm])},
               "c_instructions": {"control": stat(ci[~warm]), "warm": stat(ci[warm])}}
        for k in ("python_s", "c_instructions"):
            c, w = res[k]["control"], res[k]["warm"]
            res[k]["worst_over_median"] = max(c["worst"], w["worst"] if w else 0.0) / c["median"]
        out[case] = res
    return out


def report(a) -> int:
    """``solcasadi bench``: run the measurements its options ask for and print them (or their JSON)."""
    res = bench_all(a.systems, a.repeat, progress=not a.json)
    if a.scaling or a.plot:
        plot = os.path.join(a.plot, "scaling.png") if a.plot else None
        if plot:
            os.makedirs(a.plot, exist_ok=True)
        res["scaling"] = scaling_study(plot=plot)
    if getattr(a, "scale", False):
        from benchmarks.scale import SIZES, scale_study
        plot = os.path.join(a.plot, "scale.png") if a.plot else None
        res["scale"] = scale_study(a.scale_sizes or SIZES, plot=plot)
    if a.sweep:
        res["sweep"] = {name: sweep_speedup(name) for name in ("pendulum", "lorenz")}
    if a.sampled:
        res["sampled"] = sampled_update_cost(("double_pendulum", "InvertedDoublePendulum-v5"), seed=100)
    if a.json:
        print(json.dumps(res))
        return 0
    print("medians; ratios are numpy baseline time / ours, measured in the same run")
    for name, r in res["systems"].items():
        print(f"{name} (p = {r['p']}, K = {r['K']}, native = {r['native']}):")
        print(f"  (a) control update, compiled from Python  {r['control_update_us']:9.1f} µs   "
              f"×{r['control_update_ratio_vs_numpy']:.1f} vs numpy")
        print(f"  (b) control update, numpy                 {r['numpy_control_update_us']:9.1f} µs")
        if r["c_step_us"] is not None and r["c_step_ratio_vs_numpy"] is not None:
            print(f"  (c) generated C step in a C loop          {r['c_step_us']:9.3f} µs   "
                  f"×{r['c_step_ratio_vs_numpy']:.0f} vs numpy")
        elif r["c_step_us"] is not None:
            print(f"  (c) generated C step in a C loop          {r['c_step_us']:9.3f} µs   "
                  f"(its {r['c_step_law']} law's update: not the one (a) and (b) time)")
        for N, d in r["identification"].items():
            print(f"  (d) N_d = {N:>4}: add {d['add_sample_us']:6.1f} µs, refit {d['refit_us']:7.1f} µs; "
                  f"numpy full refit {d['numpy_full_refit_us']:8.1f} µs (×{d['refit_speedup']:.1f})")
        print(f"  (e) learning run: {r['learning_run_simulated_s']:.1f} s simulated in "
              f"{r['learning_run_wall_s']:.2f} s wall = {r['real_time_factor']:.0f}× real time")
        print(f"  online control update with identification: ×{r['speedup_vs_numpy']:.1f} vs numpy "
              f"(N_d = {r['identification_database_size']})")
        print(f"  (f) peer (pysindy STLSQ refit + solve_ivp RK45 for P), N_d = {r['peer_database_size']}: "
              f"{r['peer_online_update_us']:.0f} µs against ours {r['ours_online_update_alternated_us']:.1f} µs, "
              f"alternated: ×{r['speedup_vs_peer']:.0f} vs peer")
    if "scaling" in res:
        sc = res["scaling"]
        print(f"scaling: SOL P update ~ p^{sc['sol_exponent_in_p']:.2f} = L^{sc['sol_exponent_in_L']:.2f}; "
              f"RLS update ~ L^{sc['rls_exponent_in_L']:.2f}")
        for row in sc["rows"]:
            print(f"  p = {row['p']:3d}  L = {row['L']:5d}  SOL {row['sol_p_update_us']:9.1f} µs   "
                  f"RLS {row['rls_update_us']:9.1f} µs")
        if sc.get("plot"):
            print(f"  wrote {sc['plot']}")
    if "scale" in res:
        from benchmarks.scale import print_scale
        print_scale(res["scale"])
    if "sweep" in res:
        for name, sw in res["sweep"].items():
            print(f"sweep of {sw['seeds']} {name} seeds (median of {sw['repeat']}): {sw['workers']} workers "
                  f"{sw['parallel_s']:.2f} s vs serial {sw['serial_s']:.2f} s (×{sw['ratio']:.2f}, pairs "
                  f"×{sw['ratio_range'][0]:.2f}–{sw['ratio_range'][1]:.2f}); identical results: {sw['identical']}")
            steal = "" if sw["steal_s"] is None else (f"; host steal {sw['steal_s'][0]:.2f} s serial, "
                                                      f"{sw['steal_s'][1]:.2f} s pooled")
            print(f"  CPU of the pooled processes / serial: ×{sw['cpu_ratio']:.2f} (1 if two busy cores ran as "
                  f"fast as one){steal}")
    for case, r in res.get("sampled", {}).items():
        py, c = r["python_s"], r["c_instructions"]
        warm = (f"; warm starts ({r['warm_starts']}) {py['warm']['worst'] * 1e3:.2f} ms, "
                f"{c['warm']['worst'] / 1e6:.2f} M" if r["warm_starts"] else "")
        print(f"sampled-data law, {case} (p = {r['p']}, T = {r['hold'] * 1e3:g} ms, {r['updates']} updates, "
              f"squarings median {r['squarings']['median']:g}, worst {r['squarings']['worst']}): Python median "
              f"{py['control']['median'] * 1e3:.3f} ms, worst {py['control']['worst'] * 1e3:.3f} ms; C (host "
              f"instructions) median {c['control']['median'] / 1e6:.2f} M, worst {c['control']['worst'] / 1e6:.2f} M"
              f"{warm}; worst over median: Python ×{py['worst_over_median']:.2f}, C ×{c['worst_over_median']:.2f}")
    return 0
