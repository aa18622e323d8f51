"""Experiments on the benchmarks: learning runs with episodes, the LQR comparison, seed sweeps.

Everything here returns plain dicts shaped like the JSON contract of docs/contract.md,
so the CLI only prints them.
"""

from __future__ import annotations

import os
import time
from concurrent.futures import ProcessPoolExecutor

import numpy as np
from threadpoolctl import threadpool_limits

from ..controller import SOLController, SOLSettings
from ..exceptions import ParameterError
from ..simulate import Trajectory, regulation, simulate
from ..systems import System, get_system

__all__ = ["run_learning", "run_frozen", "compare_lqr", "sweep", "trajectory_summary", "run_episodes"]


def _progress_bar(total: int, desc: str, enabled):
    if not enabled:
        return None, None
    from tqdm.auto import tqdm
    bar = tqdm(total=total, desc=desc, unit="sample", leave=False, disable=None if enabled is True else False)
    state = {"done": 0}

    def cb(k):
        if k - state["done"] >= 50 or k == total:
            bar.update(k - state["done"])
            state["done"] = k
    return bar, cb


def trajectory_summary(system: System, traj: Trajectory) -> dict:
    """cost, regulated, time_to_regulate, duration, steps, final_state and peak |u| of one run."""
    reg, t_reg = regulation(traj, system.x_ref, system.tolerance)
    return {
        "cost": traj.cost,
        "regulated": reg,
        "time_to_regulate": t_reg if reg else None,
        "duration": traj.duration,
        "steps": int(len(traj.t) - 1),
        "stop": traj.stop,
        "final_state": traj.x[-1].tolist(),
        "peak_abs_u": float(np.abs(traj.u).max(initial=0.0)),
    }


def _simulate(system, ctrl, x0, duration, h, exact, progress, desc):
    bar, cb = _progress_bar(int(round(duration / h)), desc, progress)
    try:
        traj = simulate(system.plant(), ctrl, x0, duration, h=h, domain=system.domain,
                        exact_derivative=exact, progress=cb)
        traj.info["state_labels"], traj.info["input_labels"] = system.labels()
        if hasattr(ctrl, "problem"):
            traj.info["basis_names"] = list(ctrl.problem.bases.names)
        return traj
    finally:
        if bar is not None:
            bar.close()


def run_episodes(system: System, ctrl: SOLController, episode, episodes: int):
    """The episode rule: up to ``episodes`` runs of ``episode(ep) -> (trajectory, summary)``.

    Stops at the first episode whose summary says ``regulated``.  Before each later
    episode the controller keeps its database and model and resets P by the
    system's ``reset_P`` rule (:meth:`SOLController.reset_episode`).  Returns
    (episodes used, last trajectory, last summary).
    """
    for ep in range(1, episodes + 1):
        if ep > 1:
            ctrl.reset_episode(reset_P=system.reset_P)
        traj, summ = episode(ep)
        if summ["regulated"]:
            break
    return ep, traj, summ


def run_learning(system: System | str, x0=None, seed: int = 0, episodes: int | None = None,
                 duration: float | None = None, exact_derivative: bool = False,
                 settings: SOLSettings | None = None, progress=False):
    """One learning trial of up to ``episodes`` episodes from x0; stops at the first regulated episode.

    Returns
    -------
    result : dict
        The JSON contract's fields (system, x0, seed, regulated, time_to_regulate,
        cost, duration, steps, wall_time, episodes_used, identified, value_function,
        final_state) plus ``stop``, ``peak_abs_u``, ``controller`` counters and ``settings``.
    controller : SOLController
        The controller as learned.
    trajectory : Trajectory
        The last episode.
    """
    system = get_system(system) if isinstance(system, str) else system
    x0 = system.sample_x0(seed) if x0 is None else _check_x0(system, x0)
    K = system.episodes if episodes is None else int(episodes)
    if K < 1:
        raise ParameterError(f"episodes must be >= 1, got {K}")
    T = system.duration if duration is None else float(duration)
    if not T > 0:
        raise ParameterError(f"duration must be > 0 seconds, got {T}")
    s = (settings or system.settings).with_(seed=seed)
    if exact_derivative:
        s = s.with_(derivative="exact")
    ctrl = system.controller(seed, s)
    t0 = time.perf_counter()

    def episode(ep):
        traj = _simulate(system, ctrl, x0, T, s.h, exact_derivative, progress, f"{system.name} episode {ep}/{K}")
        return traj, trajectory_summary(system, traj)
    ep, traj, summ = run_episodes(system, ctrl, episode, K)
    result = {
        "system": system.name, "x0": np.asarray(x0).tolist(), "seed": seed,
        **summ,
        "wall_time": time.perf_counter() - t0,
        "episodes_used": ep,
        "identified": ctrl.equations(),
        "value_function": ctrl.value_function(),
        "derivative": s.derivative,
        "controller": ctrl.summary(),
        "settings": s.as_dict(),
    }
    return result, ctrl, traj


def run_frozen(system: System, ctrl: SOLController, x0, duration: float | None = None, progress=False):
    """Run a learned controller again with its model and P frozen; returns (summary, trajectory)."""
    ctrl.reset_episode()
    learning, adapt = ctrl.learning, ctrl.adapt_P
    ctrl.learning, ctrl.adapt_P = False, False
    try:
        traj = _simulate(system, ctrl, x0, duration or system.duration, ctrl.settings.h, False, progress, f"{system.name} learned")
    finally:
        ctrl.learning, ctrl.adapt_P = learning, adapt
    return trajectory_summary(system, traj), traj


def compare_lqr(system: System | str, x0, seed: int = 0, duration: float | None = None, progress=False):
    """SOL and LQR from the same x0 on the same plant, costs computed the same way.

    Returns a dict with ``lqr`` (python-control's gain on the true linearisation),
    ``sol_online`` (the learning trial from P₀ = 0 and W = 0) and ``sol`` (the
    controller as learned in that trial, model and P frozen, run again from x0),
    and the trajectories keyed the same way.
    """
    system = get_system(system) if isinstance(system, str) else system
    x0 = _check_x0(system, x0)
    T = system.duration if duration is None else float(duration)
    online, ctrl, tr_online = run_learning(system, x0, seed, episodes=1, duration=T, progress=progress)
    sol, tr_sol = run_frozen(system, ctrl, x0, T, progress)
    lqr_ctrl = system.lqr()
    tr_lqr = _simulate(system, lqr_ctrl, x0, T, system.settings.h, False, progress, f"{system.name} LQR")
    lqr = trajectory_summary(system, tr_lqr)
    lqr["gain"] = lqr_ctrl.K.tolist()
    out = {
        "system": system.name, "x0": np.asarray(x0).tolist(), "seed": seed, "gamma": system.gamma,
        "lqr": lqr, "sol_online": online, "sol": sol,
        "identified": online["identified"], "value_function": ctrl.value_function(),
    }
    return out, {"lqr": tr_lqr, "sol_online": tr_online, "sol": tr_sol}


def _check_x0(system: System, x0) -> np.ndarray:
    try:
        a = np.asarray(x0, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise ParameterError(f"x0 must be {system.n} numbers, got {x0!r}") from None
    if a.shape != (system.n,):
        raise ParameterError(f"x0 for {system.name} must have {system.n} entries, got {a.size}")
    if not np.all(np.isfinite(a)):
        raise ParameterError(f"x0 must be finite, got {a}")
    return a


#: One System per name and process, whose problem (and compiled functions) every seed reuses.
_SWEEP_SYSTEMS: dict = {}


def _sweep_system(name: str) -> System:
    """The cached System for a sweep; built in the parent before the pool forks, so the
    workers inherit the symbolic problem instead of each building it again."""
    if name not in _SWEEP_SYSTEMS:
        system = get_system(name)
        problem, plant, make_plant = system.problem(), system.plant(), system.plant
        system.problem = lambda: problem       # both are stateless between runs: share them across seeds
        system.plant = lambda native=None: plant if native is None else make_plant(native)
        _SWEEP_SYSTEMS[name] = system
    return _SWEEP_SYSTEMS[name]


def _sweep_one(args):
    name, seed, episodes, duration, with_lqr = args
    system = _sweep_system(name)
    res, _, _ = run_learning(system, None, seed, episodes, duration)
    row = {k: res[k] for k in ("seed", "x0", "regulated", "time_to_regulate", "cost", "episodes_used",
                                "peak_abs_u", "stop", "wall_time")}
    if with_lqr:
        tr = simulate(system.plant(), system.lqr(), res["x0"], duration or system.duration,
                      h=system.settings.h, domain=system.domain)
        lq = trajectory_summary(system, tr)
        row["lqr_cost"], row["lqr_regulated"] = lq["cost"], lq["regulated"]
    return row


def sweep(system: str, seeds: int = 20, first_seed: int = 0, episodes: int | None = None,
          duration: float | None = None, workers: int | None = None, with_lqr: bool = True,
          progress=False, scheduler=None) -> dict:
    """Success rate over seeded x0 drawn from the system's initial set.

    Seeds ``first_seed .. first_seed+seeds-1``; each seed draws x0 and drives the
    exploration.  Runs in a process pool of ``workers`` (default: every core), or
    on a ``dask.distributed`` cluster when ``scheduler`` is given (an address such
    as ``tcp://host:8786``, or a ``distributed.Client``/``LocalCluster``; needs the
    ``dask`` extra).  Results are identical to a serial run, seed for seed.
    """
    _sweep_system(system)  # validate the name early, and build the problem once before any fork
    if seeds < 1:
        raise ParameterError(f"seeds must be >= 1, got {seeds}")
    jobs = [(system, s, episodes, duration, with_lqr) for s in range(first_seed, first_seed + seeds)]
    workers = workers or os.cpu_count() or 1
    t0 = time.perf_counter()
    rows = []
    bar = None
    if progress:
        from tqdm.auto import tqdm
        bar = tqdm(total=len(jobs), desc=f"sweep {system}", unit="seed", disable=None)
    if scheduler is not None:
        rows = _sweep_dask(jobs, scheduler, bar)
        workers = len(rows) and _dask_workers(scheduler)
    elif workers == 1:
        with threadpool_limits(limits=1):
            for j in jobs:
                rows.append(_sweep_one(j))
                if bar:
                    bar.update(1)
    else:
        # One BLAS thread, set in the parent *before* the fork: a seed's matrices are
        # small, and a worker forked from a multi-threaded OpenBLAS starts two OpenBLAS
        # threads of its own that spin beside the main one (30 ms of CPU each in the
        # first seed, measured), which doubled each worker's first seed; a limit set
        # in the worker after the fork came too late (docs/notes/2026-12-16-sweep-scaling.md).
        with threadpool_limits(limits=1), ProcessPoolExecutor(max_workers=workers) as ex:
            for r in ex.map(_sweep_one, jobs):
                rows.append(r)
                if bar:
                    bar.update(1)
    if bar:
        bar.close()
    return summarize_sweep(system, rows, time.perf_counter() - t0, workers)


def _client(scheduler):
    try:
        from distributed import Client
    except ImportError:
        raise ParameterError("--scheduler needs dask.distributed: pip install 'solcasadi[dask]'") from None
    if isinstance(scheduler, Client):
        return scheduler, False
    try:
        return Client(scheduler), True
    except (OSError, TimeoutError, ValueError) as e:
        raise ParameterError(f"cannot reach the dask scheduler {scheduler!r}: {e}") from None


def _sweep_dask(jobs, scheduler, bar):
    client, own = _client(scheduler)
    try:
        futures = client.map(_sweep_one, jobs, pure=False)
        rows = []
        for f in futures:                       # in seed order, whatever finishes first
            rows.append(f.result())
            if bar:
                bar.update(1)
        return rows
    finally:
        if own:
            client.close()


def _dask_workers(scheduler) -> int:
    client, own = _client(scheduler)
    try:
        return len(client.scheduler_info().get("workers", {}))
    finally:
        if own:
            client.close()


def summarize_sweep(system: str, rows: list[dict], wall: float, workers: int) -> dict:
    """Aggregate per-seed rows into the sweep report."""
    ok = [r for r in rows if r["regulated"]]
    ratios = [r["cost"] / r["lqr_cost"] for r in ok if r.get("lqr_regulated") and r.get("lqr_cost")]
    out = {
        "system": system, "seeds": len(rows),
        "success_rate": len(ok) / len(rows),
        "regulated": len(ok),
        "median_time_to_regulate": float(np.median([r["time_to_regulate"] for r in ok])) if ok else None,
        "median_cost_ratio_vs_lqr": float(np.median(ratios)) if ratios else None,
        "lqr_success_rate": (sum(bool(r.get("lqr_regulated")) for r in rows) / len(rows)
                             if "lqr_regulated" in rows[0] else None),
        "peak_abs_u": float(max(r["peak_abs_u"] for r in rows)),
        "median_episodes_used": float(np.median([r["episodes_used"] for r in rows])),
        "wall_time": wall, "workers": workers,
        "failed_seeds": [r["seed"] for r in rows if not r["regulated"]],
        "runs": rows,
    }
    return out
