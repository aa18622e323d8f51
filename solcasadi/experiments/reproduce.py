"""``solcasadi reproduce``: every result of the paper's Section 4 into one directory.

What it runs (each an independent job, spread over a process pool):

* **benchmarks**: one learning trial of every registered system (x₀ drawn with
  the seed from the system's initial set, the system's default episodes), the
  learned controller run again with model and P frozen, the LQR baseline from
  the same x₀, and the true-model optimum J* (:mod:`solcasadi.optimum`);
  figures: states and control, V / P / prediction error, SOL vs LQR vs the
  optimum, and a GIF for the cartpole and the double pendulum;
* **LQR comparison** from every x₀ the paper gives (the pendulum's two, by
  :func:`solcasadi.runs.compare_lqr`), with J* for the SOL hold
  (``control_every`` samples) and for a per-sample hold (LQR's);
* **Table 1** (:mod:`solcasadi.table1`): pendulum and Lorenz, exact ẋ and
  finite differences.

It writes ``summary.md`` (our numbers next to the paper's), ``summary.json``,
``table1.md`` and ``figures/``.

A cost is compared only when its run was regulated (``cost_comparable``, see
:func:`solcasadi.runs.trajectory_summary`): a run that fell out of
D stops early, and its truncated integral would read as a small cost.  Every
ratio with such a run on either side is null in ``summary.json`` and "n/c" in
``summary.md``; the cost itself is kept as measured and marked "(n/c)".
"""

from __future__ import annotations

import json
import math
import os
import platform
import time
from dataclasses import replace
from concurrent.futures import ProcessPoolExecutor, as_completed

import numpy as np
from threadpoolctl import threadpool_limits

from ..exceptions import ParameterError
from ..systems import SYSTEMS, get_system

__all__ = ["reproduce", "PAPER_SECTION4", "EARLIER"]

#: What the paper's Section 4 states for each benchmark (it reports figures, not costs).
PAPER_SECTION4 = {
    "pendulum": {
        "objective": "regulate to the upright x = 0 (Fig. pend, pend1; LQR comparison from "
                     "[-0.51, -1.18] and [3.27, 1.92])",
        "model": ["ẋ1 = -1.011 x2", "ẋ2 = -0.995 x2 - 19.665 sin(x1) + 40.098 u"],
    },
    "lorenz": {
        "objective": "from x0 in [-40, 40]^3 to (-√72, -√72, 27) (Fig. lorenz_state)",
        "model": ["ẋ1 = -10.070 x1 + 9.973 x2 + 0.989 u",
                  "ẋ2 = 0.993 x1 - 0.997 x2 + 8.483 x3 - 1.000 x1*x3",
                  "ẋ3 = -8.483 x1 - 8.483 x2 - 2.666 x3 + 1.000 x1*x2"],
    },
    "cartpole": {
        "objective": "swing up from angles near ±π to x = 0 and stay (Fig. cartpole_state)",
        "model": ["ẋ1 = 1.000 x2", "ẋ2 = 12.934 sin(x1) + 0.230 sin(x3) - 1.234 cos(x1)*u",
                  "ẋ3 = 0.995 x4", "ẋ4 = 0.926 sin(x1) + 0.953 u"],
    },
    "double_pendulum": {
        "objective": "from random angles near upright to x = 0 (Fig. double_state)",
        "model": ["ẋ1 = 0.998 x4", "ẋ2 = 0.997 x5", "ẋ3 = 0.996 x6",
                  "ẋ4 = 0.238 x1 - 4.569 x2 + 1.245 x3 - 1.891 x4 - 0.908 x6 - 0.105 x2^2 + 5.0131 u - 2.824 x2^2*u",
                  "ẋ5 = 16.718 x2 - 2.328 x3 + 1.558 x4 - 0.598 x5 + 0.130 x6 - 0.114 x2^2 - 4.9911 u "
                  "+ 5.777 x2^2*u - 0.690 x3^2*u",
                  "ẋ6 = 0.123 x1 - 6.721 x2 + 9.032 x3 + 0.191 x5 - 0.358 x6 + 0.969 x3^2 + 0.184 x6^2 "
                  "- 1.898 x2^2*u + 1.431 x3^2*u"],
    },
}

#: Costs measured by an independent implementation that preceded this package (the
#: reference the ≤ 1.02 target was set against), pendulum from [3.27, 1.92], γ = 0.1, T = 10 s.
EARLIER = {"pendulum": {(3.27, 1.92): {"J*": 10.82, "sol": 10.89, "lqr": 12.24, "sol_online": 13.97}}}

ANIMATED = ("cartpole", "double_pendulum")
OPT_MAX_ITER = 1000
#: IPOPT CPU seconds per J* solve, so heavy swing-ups cannot blow the time budget
#: (a capped solve is reported as not converged, without ratios).  The cartpole's
#: swing-up, warm-started from the SOL trial of seed 0, needs 156 iterations and
#: about 30 s (:mod:`solcasadi.experiments.optimum`).
OPT_CPU_TIME = 300.0


def _ratio(run: dict, jstar):
    """J_run / J*, or None when the run's cost is not comparable or there is no J*."""
    a = run["cost"]
    if not run.get("cost_comparable") or jstar is None or not jstar or not math.isfinite(a):
        return None
    return a / jstar


def _opt(system, x0, trajs, hold=None):
    """J* with warm starts from the given trajectories (and LQR); a dict for JSON and the trajectory."""
    from .optimum import optimal_cost
    full = int(round(system.duration / system.settings.h))
    starts = {k: v for k, v in trajs.items() if v is not None and len(v.t) == full + 1}
    r = optimal_cost(system, x0, hold=hold, warm_starts=starts, max_iter=OPT_MAX_ITER, max_cpu_time=OPT_CPU_TIME)
    return r.as_dict(), r.trajectory


def _job_benchmark(name, seed, figdir, gif_frames):
    """Stage 1: learning trial, frozen rerun and LQR; J* and the figures follow as two stage-2 jobs."""
    from ..runs import _check_x0, run_frozen, run_learning, trajectory_summary
    from ..simulate import simulate
    t0 = time.perf_counter()
    system = get_system(name)
    res, ctrl, traj = run_learning(system, None, seed)
    x0 = _check_x0(system, res["x0"])
    learned, tr_learned = run_frozen(system, ctrl, x0)
    tr_lqr = simulate(system.plant(), system.lqr(), x0, system.duration, h=system.settings.h, domain=system.domain)
    lqr = trajectory_summary(system, tr_lqr)
    out = {k: res[k] for k in ("system", "x0", "seed", "regulated", "time_to_regulate", "cost", "cost_comparable",
                               "duration", "episodes_used", "peak_abs_u", "stop", "identified", "value_function",
                               "wall_time")}
    out.update({"learned": learned, "lqr": lqr, "job_wall_time": time.perf_counter() - t0})
    lean = {k: replace(v, P=None, V=None, pred_error=None)       # only x, u, J travel to the J* job
            for k, v in {"SOL (online)": traj, "SOL learned": tr_learned, "LQR": tr_lqr}.items()}
    follow = [("optimum", (name, x0.tolist(), lean,
                           {"SOL (online)": res["cost"] if res["cost_comparable"] else None,
                            "LQR": lqr["cost"] if lqr["cost_comparable"] else None}, figdir)),
              ("figures", (name, seed, x0.tolist(), traj, figdir, gif_frames))]
    return "benchmark", name, out, follow


def _job_figures(name, seed, x0, traj, figdir, gif_frames):
    """Stage 2 of a benchmark: the paper's figures of its learning trial and, for some, a GIF."""
    from ..animate import animate
    from ..plots import plot_run
    figs = plot_run(traj, figdir, f"{name}", f"{name}: SOL, x0 = {np.round(x0, 2).tolist()}")
    if name in ANIMATED:
        figs.append(animate(name, traj, os.path.join(figdir, f"{name}.gif"), frames=gif_frames,
                            title=f"{name}: SOL, seed {seed}"))
    return "figures", name, {"figures": figs}, None


def _job_optimum(name, x0, trajs, costs, figdir):
    """Stage 2 of a benchmark: J* warm-started from its runs, and the SOL / LQR / optimum figure."""
    from ..plots import plot_comparison
    t0 = time.perf_counter()
    system = get_system(name)
    opt, tr_opt = _opt(system, x0, {k: v for k, v in trajs.items()})
    shown = {"SOL (online)": trajs["SOL (online)"], "LQR": trajs["LQR"], "J* (optimum)": tr_opt}
    fig = plot_comparison(shown, os.path.join(figdir, f"{name}_vs_lqr_optimum.png"),
                          f"{name}, x0 = {np.round(x0, 2).tolist()}", {**costs, "J* (optimum)": opt["cost"]})
    opt["job_wall_time"] = time.perf_counter() - t0
    return "optimum", name, {"optimum": opt, "figure": fig}, None


def _job_compare(name, x0, seed, figdir):
    from ..plots import plot_comparison, plot_learning
    from ..runs import compare_lqr
    t0 = time.perf_counter()
    system = get_system(name)
    res, trajs = compare_lqr(system, x0, seed)
    opt, tr_opt = _opt(system, x0, trajs)
    opt1, _ = _opt(system, x0, trajs, hold=1)
    tag = "_".join(f"{v:g}" for v in res["x0"])
    costs = {label: (res[k]["cost"] if res[k]["cost_comparable"] else None) for label, k in
             (("LQR", "lqr"), ("SOL (learned)", "sol"), ("SOL (online trial)", "sol_online"))}
    costs["J* (optimum)"] = opt["cost"]
    figs = [
        plot_comparison({"LQR": trajs["lqr"], "SOL (learned)": trajs["sol"], "J* (optimum)": tr_opt},
                        os.path.join(figdir, f"{name}_compare_lqr_{tag}.png"), f"{name}, x0 = {res['x0']}", costs),
        plot_comparison({"SOL (online trial)": trajs["sol_online"]},
                        os.path.join(figdir, f"{name}_online_trial_{tag}.png"), f"{name}, x0 = {res['x0']}", costs),
        plot_learning(trajs["sol_online"], os.path.join(figdir, f"{name}_online_trial_vpe_{tag}.png"),
                      f"{name} online trial, x0 = {res['x0']}: V, P, prediction error"),
    ]
    for k in ("sol_online",):
        res[k] = {kk: v for kk, v in res[k].items() if kk not in ("settings", "controller")}
    res.update({"optimum": opt, "optimum_hold1": opt1, "figures": figs, "job_wall_time": time.perf_counter() - t0})
    return "compare", name, res, None


def _job_table1(name, derivative, seed):
    from .table1 import table1_run
    return "table1", name, table1_run(name, derivative, seed=seed), None


def _run(job):
    kind, args = job
    return {"benchmark": _job_benchmark, "optimum": _job_optimum, "figures": _job_figures,
            "compare": _job_compare, "table1": _job_table1}[kind](*args)


def reproduce(out: str, systems=None, seed: int = 0, workers: int | None = None, progress: bool = True,
              gif_frames: int = 40) -> dict:
    """Run every Section-4 result into ``out``; returns the summary dict (also written as summary.json).

    Parameters
    ----------
    out : str
        Output directory (created).
    systems : sequence of str, optional
        Benchmarks to include (default: every registered one, :data:`solcasadi.systems.SYSTEMS`).
    seed : int
        Seed of the benchmark runs (x0 and exploration).
    workers : int, optional
        Processes (default: min(2, cores)); jobs are independent and seeded, so
        results do not depend on it.
    gif_frames : int
        Frames per GIF.
    """
    from .table1 import PAPER_TABLE1, table1_markdown
    names = list(SYSTEMS if systems is None else systems)
    for n in names:
        get_system(n)
    if not names:
        raise ParameterError("systems must name at least one benchmark")
    workers = workers or min(2, os.cpu_count() or 1)
    if workers < 1:
        raise ParameterError(f"workers must be >= 1, got {workers}")
    figdir = os.path.join(out, "figures")
    os.makedirs(figdir, exist_ok=True)
    jobs = []
    # heaviest first so the pool stays busy
    def weight(n):      # samples x states x episodes: a rough cost of the learning trial
        sy = get_system(n)
        return sy.duration / sy.settings.h * sy.n * sy.episodes
    order = sorted(names, key=lambda n: -weight(n))
    for n in order:
        jobs.append(("benchmark", (n, seed, figdir, gif_frames)))
    for n in names:
        for x0 in get_system(n).paper_x0:
            jobs.append(("compare", (n, list(x0), seed, figdir)))
    for n in names:
        if n in PAPER_TABLE1:
            for d in ("exact", "backward", "midpoint"):
                jobs.append(("table1", (n, d, seed)))
    t0 = time.perf_counter()
    results = []
    bar = None
    n_follow = 2 * sum(1 for k, _ in jobs if k == "benchmark")
    if progress:
        from tqdm.auto import tqdm
        bar = tqdm(total=len(jobs) + n_follow, desc="reproduce", unit="job")

    def done(r):
        results.append(r[:3])
        if bar:
            bar.set_postfix_str(f"{r[0]} {r[1]}")
            bar.update(1)
        return r[3] or []

    # A job's follow-ups (a benchmark's J*, the longest jobs) go to the front of the queue: the
    # longest chain then starts first and ends with the run.
    queue = list(jobs)
    if workers == 1:
        while queue:
            queue[:0] = done(_run(queue.pop(0)))
    else:
        # one BLAS thread, set before the fork (as runs.sweep: inherited OpenBLAS threads spin)
        with threadpool_limits(limits=1), ProcessPoolExecutor(max_workers=workers) as ex:
            pending = set()
            while queue or pending:
                while queue and len(pending) < workers:
                    pending.add(ex.submit(_run, queue.pop(0)))
                f = next(as_completed(pending))
                pending.remove(f)
                queue[:0] = done(f.result())
    if bar:
        bar.close()
    for k, n, r in results:
        if k == "benchmark":
            figs = next(rr for kk, nn, rr in results if kk == "figures" and nn == n)["figures"]
            opt = next(rr for kk, nn, rr in results if kk == "optimum" and nn == n)
            r.update({"optimum": opt["optimum"], "figures": figs + [opt["figure"]]})
    bench = {n: r for k, n, r in results if k == "benchmark"}
    compares = [r for k, _, r in results if k == "compare"]
    compares.sort(key=lambda r: (r["system"], r["x0"]))
    t1_runs = [r for k, _, r in results if k == "table1"]
    dorder = {"exact": 0, "backward": 1, "midpoint": 2}
    t1_runs.sort(key=lambda r: (list(PAPER_TABLE1).index(r.system), dorder[r.derivative]))
    t1_md, t1_comp = table1_markdown(t1_runs)
    with open(os.path.join(out, "table1.md"), "w") as fh:
        fh.write(t1_md)
    wall = time.perf_counter() - t0
    summary = {
        "systems": names, "seed": seed, "workers": workers, "wall_time": wall,
        "python": platform.python_version(),
        "benchmarks": {n: _with_ratios(bench[n]) for n in names if n in bench},
        "lqr_comparison": [_compare_ratios(r) for r in compares],
        "table1": [{k: v for k, v in c.items() if k not in ("model_rows", "value_rows")} for c in t1_comp],
        "table1_rows": t1_comp,
    }
    with open(os.path.join(out, "summary.json"), "w") as fh:
        json.dump(summary, fh, indent=1, default=_json_default)
    with open(os.path.join(out, "summary.md"), "w") as fh:
        fh.write(_markdown(summary, out))
    return summary


def _json_default(o):
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    raise TypeError(f"not JSON serialisable: {type(o).__name__}")


def _jstar(opt):
    return opt["cost"] if opt["success"] else None


def _with_ratios(b):
    js = _jstar(b["optimum"])
    b["ratios"] = {"sol_online": _ratio(b, js), "sol_learned": _ratio(b["learned"], js),
                   "lqr": _ratio(b["lqr"], js)}
    # J* bounds only costs that are comparable; a truncated cost says nothing about it
    costs = [r["cost"] for r in (b, b["learned"], b["lqr"]) if r.get("cost_comparable")]
    b["optimum_below_controllers"] = (None if js is None or not costs else
                                      bool(js <= min(costs) * (1 + 1e-9)))
    return b


def _compare_ratios(r):
    js, js1 = _jstar(r["optimum"]), _jstar(r["optimum_hold1"])
    r["ratios"] = {"sol": _ratio(r["sol"], js), "sol_online": _ratio(r["sol_online"], js),
                   "lqr": _ratio(r["lqr"], js1), "lqr_vs_sol_hold_optimum": _ratio(r["lqr"], js)}
    r["earlier"] = EARLIER.get(r["system"], {}).get(tuple(round(v, 6) for v in r["x0"]))
    return r


def _f(v, d=4):
    return "–" if v is None else (f"{v:.{d}f}" if isinstance(v, float) else str(v))


def _cost(run: dict, d=4) -> str:
    """A run's cost, marked (n/c) when it is not comparable."""
    return _f(run["cost"], d) + ("" if run.get("cost_comparable") else " (n/c)")


def _q(v, run: dict, d=3) -> str:
    """A ratio of ``run``'s cost: n/c if the run is not comparable, – if there is no J*."""
    return "n/c" if not run.get("cost_comparable") else _f(v, d)


def _md_list(eqs):
    return "<br>".join(f"`{e}`" for e in eqs)


def _markdown(s, out) -> str:
    rel = lambda p: os.path.relpath(p, out)  # noqa: E731
    L = ["# solcasadi reproduce: Section 4 of Farsi & Liu (IFAC 2020)", "",
         f"Systems: {', '.join(s['systems'])}; seed {s['seed']}; {s['workers']} worker(s); "
         f"wall time {s['wall_time']:.1f} s.", "",
         "The paper reports figures and identified models, not costs; where a number is not in the paper "
         "the paper column says what it shows. J* is the true-model optimum by direct multiple shooting "
         "(same h, zero-order hold of `control_every` samples, horizon, γ and RK4 cost; IPOPT; a local "
         "optimum, best of the warm starts). Ratios are only given when IPOPT reported success (else –).", "",
         "A cost marked (n/c) is not comparable: its run was not regulated (it left D, which stops the "
         "run early and truncates the integral, or never settled). Its ratios read n/c.", "",
         f"Each benchmark row is one run, from seed {s['seed']}'s x0; a seed may fail where most succeed. "
         "Success rates over many seeds are measured by `solcasadi sweep SYSTEM --seeds N`, not here.", ""]
    if s["benchmarks"]:
        L += ["## Benchmarks", "",
              "| system | x0 | regulated | t_reg [s] | episodes | J_SOL online | J_SOL learned | J_LQR | J* | "
              "J_SOL/J* (online, learned) | J_LQR/J* | peak abs(u) | paper |",
              "|---|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---|"]
        for n, b in s["benchmarks"].items():
            o, r = b["optimum"], b["ratios"]
            jst = _f(o["cost"]) + ("" if o["success"] else f" ({o['status']})")
            L.append(f"| {n} | {np.round(b['x0'], 3).tolist()} | {b['regulated']} (LQR {b['lqr']['regulated']}) | "
                     f"{_f(b['time_to_regulate'], 2)} | {b['episodes_used']} | {_cost(b)} | "
                     f"{_cost(b['learned'])} | {_cost(b['lqr'])} | {jst} | "
                     f"{_q(r['sol_online'], b)}, {_q(r['sol_learned'], b['learned'])} | {_q(r['lqr'], b['lqr'])} | "
                     f"{b['peak_abs_u']:.3g} | {PAPER_SECTION4.get(n, {}).get('objective', '')} |")
            if b["optimum_below_controllers"] is False:
                L.append("| | | | | | | | | | | | | **J* above a controller's cost: a local optimum, not a bound** |")
        L.append("")
        L += ["### Identified models", "", "| system | ours (last episode) | paper |", "|---|---|---|"]
        for n, b in s["benchmarks"].items():
            L.append(f"| {n} | {_md_list(b['identified'])} | {_md_list(PAPER_SECTION4.get(n, {}).get('model', []))} |")
        L.append("")
    if s["lqr_comparison"]:
        L += ["## LQR comparison (the paper's Fig. pend / pend1)", "",
              "J*₁: the optimum with the input held one sample (LQR's hold), the bound for J_LQR; "
              "J*: held `control_every` samples (SOL's hold), the bound for J_SOL. The paper shows these "
              "runs as figures only; the last column is an earlier, independent implementation's measurement.", "",
              "| x0 | J* | J*₁ | J_SOL learned | J_SOL online | J_LQR | J_SOL/J* | J_online/J* | J_LQR/J*₁ | "
              "earlier implementation (J*, SOL, LQR, online) |", "|---|---:|---:|---:|---:|---:|---:|---:|---:|---|"]
        for r in s["lqr_comparison"]:
            q, p = r["ratios"], r["earlier"]
            ptxt = "–" if not p else f"{p['J*']}, {p['sol']}, {p['lqr']}, {p['sol_online']}"
            L.append(f"| {r['system']} {r['x0']} | {_f(_jstar(r['optimum']))} | {_f(_jstar(r['optimum_hold1']))} | "
                     f"{_cost(r['sol'])} | {_cost(r['sol_online'])} | {_cost(r['lqr'])} | "
                     f"{_q(q['sol'], r['sol'], 4)} | {_q(q['sol_online'], r['sol_online'], 4)} | "
                     f"{_q(q['lqr'], r['lqr'], 4)} | {ptxt} |")
        L += ["", "Target: J_SOL/J* ≤ 1.02 for the learned controller from [3.27, 1.92].", ""]
    if s["table1"]:
        L += ["## Table 1 (full tables in [table1.md](table1.md))", "",
              "| system | ẋ | model max rel. diff | model ‖Δ‖/‖paper‖ | max abs(Ξ − Ξ_true) | V max rel. diff | "
              "½∇²V(x_ref) rel. diff |", "|---|---|---:|---:|---:|---:|---:|"]
        pct = lambda v: "–" if v is None else f"{100 * v:.3g} %"  # noqa: E731
        for c in s["table1"]:
            te = c["model_max_abs_err_vs_true"]
            L.append(f"| {c['system']} | {c['derivative']} | {pct(c['model_max_rel'])} | {pct(c['model_rel_norm'])} | "
                     f"{'–' if te is None else f'{te:.2g}'} | {pct(c['value_max_rel'])} | {pct(c['value_hessian_rel'])} |")
        L.append("")
    missing = [f"{n} ({'not selected' if n in SYSTEMS else 'not registered in solcasadi.systems'})"
               for n in PAPER_SECTION4 if n not in s["systems"]]
    if missing:
        L += [f"Not included in this run: {', '.join(missing)}.", ""]
    figs = [f for b in s["benchmarks"].values() for f in b["figures"]] + \
           [f for r in s["lqr_comparison"] for f in r["figures"]]
    if figs:
        L += ["## Figures", ""]
        for f in figs:
            L.append(f"![{os.path.basename(f)}]({rel(f)})")
        L.append("")
    return "\n".join(L)
