"""Runs on a system: learning runs with episodes, frozen re-runs, the LQR comparison, seed sweeps.

Every function takes a :class:`~solcasadi.System`, a benchmark name or a user
file ``FILE.py:NAME`` (:func:`~solcasadi.systems.load_system`).  Results are
plain dicts shaped like the JSON contract of docs/contract.md (the CLI only
prints them), returned in the named tuples below beside the controller and the
trajectories.

A cost is *comparable* only when its run was regulated (which also means it
never left the domain D): a run stopped early by D, or one that never settled,
has a truncated or meaningless integral.  Every summary carries
``cost_comparable``, and every ratio of costs (:func:`cost_ratio`) is None
unless both sides are comparable.
"""

from __future__ import annotations

import copy
import math
import multiprocessing
import os
import time
from concurrent.futures import ProcessPoolExecutor
from typing import NamedTuple

import numpy as np
from threadpoolctl import threadpool_limits

from .controller import SOLController
from .diagnosis import diagnose
from .prior import scaled_prior
from .problem import collinear_bases
from .settings import SOLSettings
from . import validate
from .exceptions import DimensionError, ParameterError
from .simulate import Trajectory, regulation, simulate
from .systems import System, load_system

__all__ = ["run_learning", "run_frozen", "run_closed_loop", "compare_lqr", "sweep", "summarize_sweep",
           "trajectory_summary", "run_episodes", "cost_ratio", "with_wrong_prior", "LearningRun", "FrozenRun",
           "LQRComparison"]


class LearningRun(NamedTuple):
    """What :func:`run_learning` returns (unpacks as ``result, controller, trajectory``)."""

    #: The JSON contract's fields of ``solcasadi run`` (see :func:`run_learning`).
    result: dict
    #: The controller as learned, still learning (:meth:`~solcasadi.SOLController.freeze` it to run it again).
    controller: SOLController
    #: The last episode.
    trajectory: Trajectory


class FrozenRun(NamedTuple):
    """What :func:`run_frozen` returns (unpacks as ``result, trajectory``)."""

    #: :func:`trajectory_summary` of the run.
    result: dict
    #: The run.
    trajectory: Trajectory


class LQRComparison(NamedTuple):
    """What :func:`compare_lqr` returns (unpacks as ``result, trajectories``)."""

    #: The JSON of ``solcasadi compare-lqr`` (see :func:`compare_lqr`).
    result: dict
    #: The three runs, keyed ``lqr``, ``sol_online`` and ``sol`` like ``result``.
    trajectories: dict


def cost_ratio(a: dict, b: dict) -> float | None:
    """a's cost over b's, or None unless both summaries are ``cost_comparable`` (and b's cost > 0)."""
    if not (a.get("cost_comparable") and b.get("cost_comparable")):
        return None
    ca_, cb = a["cost"], b["cost"]
    if not (math.isfinite(ca_) and math.isfinite(cb)) or cb <= 0:
        return None
    return ca_ / cb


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
    """cost, cost_comparable, regulated, time_to_regulate, duration, steps, stop, final_state and peak |u|.

    ``cost_comparable`` is True only for a regulated run (regulated implies it
    stayed in D and ran to the end): the cost of a run that fell or diverged is
    a truncated integral, kept as measured but not to be compared.
    """
    reg, t_reg = regulation(traj, system.x_ref, system.tolerance)
    return {
        "cost": traj.cost,
        "cost_comparable": bool(reg and traj.stop == "timeout" and math.isfinite(traj.cost)),
        "regulated": reg,
        "time_to_regulate": t_reg if reg else None,
        "duration": traj.duration,
        "steps": int(len(traj.t) - 1),
        "stop": traj.stop,
        "final_state": traj.x[-1].tolist(),
        "peak_abs_u": float(np.abs(traj.u).max(initial=0.0)),
    }


def run_closed_loop(system: System | str, ctrl, x0, duration: float | None = None,
                    exact_derivative: bool = False, progress=False):
    """One run of any controller (``step(x) -> u``) on the system's true plant, inside its domain D.

    Parameters
    ----------
    system : System or str
        A System, a benchmark name or ``FILE.py:NAME``.
    ctrl : SOLController, LQRController or any object with ``step(x[, xdot]) -> u``
    x0 : array_like, shape (n,)
    duration : float, optional
        Seconds (default: the system's).
    exact_derivative : bool
        Hand the plant's exact ẋ to ``ctrl.step`` (``derivative='exact'``).
    progress : bool
        A progress bar.

    Returns
    -------
    Trajectory
        Sampled at the system's ``settings.h``; it stops early when x leaves D.
    """
    system = load_system(system)
    x0 = _check_x0(system, x0)
    T = system.duration if duration is None else float(duration)
    if not T > 0:
        raise ParameterError(f"duration must be > 0 seconds, got {T}")
    return _simulate(system, ctrl, x0, T, system.settings.h, exact_derivative, progress, f"{system.name}")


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


def with_wrong_prior(system: System | str, seed: int, spread: float) -> System:
    """A copy of ``system`` whose prior is its own physics with every parameter wrong.

    Each of ``system.parameters`` is scaled by its own factor, uniform in
    [1 − ``spread``, 1 + ``spread``], drawn with the seed sequence ``[seed, 1]``
    (:func:`solcasadi.prior.scaled_prior`): independent of the x₀ and the
    exploration the same seed draws.  The copy shares the system's cached
    problem and plant (a sweep's).
    """
    system = load_system(system)
    out = copy.copy(system)
    out.prior, _ = scaled_prior(system, seed, spread)
    return out


def _prior_fields(ctrl: SOLController) -> dict:
    """``prior_used`` and ``prior_residual`` (None without a prior) of a run's report."""
    pp = ctrl.prior
    if pp is None:
        return {"prior_used": False, "prior_residual": None}
    return {"prior_used": True, **pp.summary(), "prior_weight": ctrl.identifier.prior_weight}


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
                 settings: SOLSettings | None = None, progress=False) -> LearningRun:
    """One learning trial of up to ``episodes`` episodes from x0; stops at the first regulated episode.

    Parameters
    ----------
    system : System or str
        A System, a benchmark name or ``FILE.py:NAME``.
    x0 : array_like, optional
        Initial state (default: drawn from the system's initial set with ``seed``).
    seed : int
        Seed of the x0 draw and of the exploration.
    episodes, duration : optional
        Default: the system's.
    exact_derivative : bool
        Identify from the plant's exact ẋ.
    settings : SOLSettings, optional
        Default: the system's ``settings``.

    Returns
    -------
    LearningRun
        ``(result, controller, trajectory)``.  ``result`` has the JSON
        contract's fields (system, x0, seed, regulated, time_to_regulate, cost,
        cost_comparable, duration, steps, wall_time, episodes_used, identified,
        value_function, final_state, prior_used, prior_residual) plus ``stop``,
        ``peak_abs_u``, ``derivative``, ``controller`` counters and ``settings``
        (with a prior also ``prior_row_residuals`` and ``prior_weight``, the
        prior's weight in samples at the last fit); ``controller``
        is the controller as learned; ``trajectory`` the last episode.
    """
    system = load_system(system)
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
        "diagnosis": diagnose(system, summ, traj, ctrl),
        "wall_time": time.perf_counter() - t0,
        "episodes_used": ep,
        "identified": ctrl.equations(),
        "value_function": ctrl.value_function(),
        "collinear_bases": [list(c) for c in collinear_bases(ctrl.problem.bases)],
        **_prior_fields(ctrl),
        "derivative": s.derivative.kind,
        "controller": ctrl.summary(),
        "settings": s.as_dict(),
    }
    return LearningRun(result, ctrl, traj)


def run_frozen(system: System | str, ctrl: SOLController, x0, duration: float | None = None,
               progress=False) -> FrozenRun:
    """Run a learned controller again from x0 with model and P frozen and no exploration.

    The run uses :meth:`SOLController.freeze`'s copy, so ``ctrl`` itself is not
    changed and may go on learning.

    Parameters
    ----------
    system : System or str
        A System, a benchmark name or ``FILE.py:NAME``.
    ctrl : SOLController
        A controller as learned (for example ``run_learning(...).controller``,
        or :func:`solcasadi.io.load`).
    x0 : array_like, shape (n,)
    duration : float, optional
        Default: the system's.

    Returns
    -------
    FrozenRun
        ``(result, trajectory)``, ``result`` from :func:`trajectory_summary`.
    """
    system = load_system(system)
    if not isinstance(ctrl, SOLController):
        raise ParameterError(f"ctrl must be a SOLController, got {type(ctrl).__name__}")
    x0 = _check_x0(system, x0)
    T = system.duration if duration is None else float(duration)
    if not T > 0:
        raise ParameterError(f"duration must be > 0 seconds, got {T}")
    policy = ctrl.freeze()
    traj = _simulate(system, policy, x0, T, ctrl.settings.h, False, progress, f"{system.name} learned")
    summ = trajectory_summary(system, traj)
    summ["diagnosis"] = diagnose(system, summ, traj, policy)
    return FrozenRun(summ, traj)


def compare_lqr(system: System | str, x0=None, seed: int = 0, duration: float | None = None,
                progress=False, episodes: int = 1) -> LQRComparison:
    """SOL and LQR from the same x0 on the same plant, costs computed the same way.

    Parameters
    ----------
    system : System or str
        A System, a benchmark name or ``FILE.py:NAME``.
    x0 : array_like, optional
        Default: drawn from the system's initial set with ``seed`` (as :func:`run_learning`).
    seed : int
        Seed of the x0 draw and of the exploration.
    duration : float, optional
        Default: the system's.
    episodes : int
        Episodes of the online trial (default 1; the trial stops at the first regulated
        one, as :func:`run_learning`), after which the learned policy is frozen.

    Returns
    -------
    LQRComparison
        ``(result, trajectories)``.  ``result`` has ``system``, ``x0``,
        ``seed``, ``gamma``, ``identified``, ``value_function`` and three run
        objects: ``lqr`` (python-control's gain on the true linearisation,
        with its ``gain``), ``sol_online`` (the learning trial from P₀ = 0 and
        W = 0, a whole :func:`run_learning` result) and ``sol`` (the controller
        as learned in that trial, frozen, run again from x0); each has ``cost``
        and ``cost_comparable``.  ``cost_ratio_vs_lqr`` and
        ``online_cost_ratio_vs_lqr`` are J_sol/J_lqr and J_sol_online/J_lqr,
        None unless both runs are comparable.  ``trajectories`` holds the three
        runs under the same keys.
    """
    system = load_system(system)
    x0 = system.sample_x0(seed) if x0 is None else _check_x0(system, x0)
    T = system.duration if duration is None else float(duration)
    online, ctrl, tr_online = run_learning(system, x0, seed, episodes=episodes, duration=T, progress=progress)
    sol, tr_sol = run_frozen(system, ctrl, x0, T, progress)
    lqr_ctrl = system.lqr()
    tr_lqr = _simulate(system, lqr_ctrl, x0, T, system.settings.h, False, progress, f"{system.name} LQR")
    lqr = trajectory_summary(system, tr_lqr)
    lqr["diagnosis"] = diagnose(system, lqr, tr_lqr)
    lqr["gain"] = lqr_ctrl.K.tolist()
    out = {
        "system": system.name, "x0": np.asarray(x0).tolist(), "seed": seed, "gamma": system.gamma,
        "lqr": lqr, "sol_online": online, "sol": sol,
        "cost_ratio_vs_lqr": cost_ratio(sol, lqr), "online_cost_ratio_vs_lqr": cost_ratio(online, lqr),
        "identified": online["identified"], "value_function": ctrl.value_function(),
        "diagnosis": online["diagnosis"],
    }
    return LQRComparison(out, {"lqr": tr_lqr, "sol_online": tr_online, "sol": tr_sol})


def _check_x0(system: System, x0) -> np.ndarray:
    """x0 as a vector of the system's length, inside its domain D (naming the component and the bound)."""
    a = np.asarray(validate._array("x0", x0)).reshape(-1)
    if a.shape != (system.n,):
        raise DimensionError(f"x0 for {system.name} must have {system.n} entries, got {a.size}")
    a = validate.vector("x0", a, system.n)
    validate.inside_box("x0", a, system.domain_low, system.domain_high, f"{system.name}'s domain D")
    return a


#: One prepared System per key and process, whose problem (and compiled functions) every seed
#: reuses; a key is a benchmark name, ``FILE.py:NAME``, or a token for a System object.
_SWEEP_SYSTEMS: dict = {}


def _object_key(system: System) -> str:
    # not a name nor a file spec (no ".py:"), so it cannot be mistaken for one
    return f"<System {system.name!r} #{id(system)}>"


def _sweep_system(spec) -> tuple[str, System]:
    """(key, the cached System for a sweep); built in the parent before the pool forks, so the
    workers inherit the symbolic problem instead of each building it again.  A System object is
    copied, so the caller's object keeps its own methods."""
    key = _object_key(spec) if isinstance(spec, System) else spec
    hit = _SWEEP_SYSTEMS.get(key)
    if hit is not None and (not isinstance(spec, System) or hit[0] is spec):
        return key, hit[1]
    if isinstance(spec, str) and spec.startswith("<System "):
        raise ParameterError(f"{spec} is not known in this process: a sweep of a System object "
                             "needs workers forked from the caller (or workers=1)")
    original = load_system(spec)
    system = copy.copy(original)
    problem, plant, make_plant = system.problem(), system.plant(), system.plant
    system.problem = lambda: problem       # both are stateless between runs: share them across seeds
    system.plant = lambda native=None: plant if native is None else make_plant(native)
    _SWEEP_SYSTEMS[key] = (spec if isinstance(spec, System) else None, system)
    return key, system


#: The controller's P-update counters kept per seed of a sweep (``runs[i]["p_updates"]``).
_P_COUNTERS = ("stiff_updates", "capped_updates", "stiff_retries", "p_resets")


def _sweep_one(args):
    spec, seed, episodes, duration, with_lqr, frozen, spread = args
    _, system = _sweep_system(spec)
    truth = system
    if spread is not None:
        system = with_wrong_prior(system, seed, spread)
    res, ctrl, _ = run_learning(system, None, seed, episodes, duration)
    row = {k: res[k] for k in ("seed", "x0", "regulated", "time_to_regulate", "cost", "cost_comparable",
                                "episodes_used", "peak_abs_u", "stop", "wall_time", "diagnosis",
                                "prior_used", "prior_residual")}
    row["p_updates"] = {k: res["controller"][k] for k in _P_COUNTERS}
    T = duration or system.duration
    if spread is not None:       # the baselines an engineer with this prior would try, from the same x0
        tr = simulate(system.plant(), system.lqr(system.prior), res["x0"], T, h=system.settings.h,
                      domain=system.domain)
        lp = trajectory_summary(system, tr)
        row["lqr_prior_regulated"], row["lqr_prior_cost"] = lp["regulated"], lp["cost"]
        bare, _, _ = run_learning(truth, None, seed, episodes, duration)
        row["no_prior_regulated"], row["no_prior_episodes_used"] = bare["regulated"], bare["episodes_used"]
        row["no_prior_cost"] = bare["cost"]
    if with_lqr:
        tr = simulate(system.plant(), system.lqr(), res["x0"], T, h=system.settings.h, domain=system.domain)
        lq = trajectory_summary(system, tr)
        row["lqr_cost"], row["lqr_regulated"] = lq["cost"], lq["regulated"]
        row["lqr_cost_comparable"] = lq["cost_comparable"]
        row["cost_ratio_vs_lqr"] = cost_ratio(res, lq)
    if frozen:                   # the learned policy, frozen, from the same x0 (the cost of learning, removed)
        fr, _ = run_frozen(system, ctrl, res["x0"], duration)
        row["frozen_cost"], row["frozen_regulated"] = fr["cost"], fr["regulated"]
        if with_lqr:
            row["frozen_cost_ratio_vs_lqr"] = cost_ratio(fr, lq)
    return row


def sweep(system: System | str, seeds: int = 20, first_seed: int = 0, episodes: int | None = None,
          duration: float | None = None, workers: int | None = None, with_lqr: bool = True,
          progress=False, scheduler=None, frozen: bool = False, prior_spread: float | None = None) -> dict:
    """Success rate over seeded x0 drawn from the system's initial set.

    Seeds ``first_seed .. first_seed+seeds-1``; each seed draws x0 and drives the
    exploration.  Runs in a process pool of ``workers`` (default: every core), or
    on a ``dask.distributed`` cluster when ``scheduler`` is given (an address such
    as ``tcp://host:8786``, or a ``distributed.Client``/``LocalCluster``; needs the
    ``dask`` extra).  Results are identical to a serial run, seed for seed.

    Parameters
    ----------
    system : System or str
        A System, a benchmark name or ``FILE.py:NAME``.  A System object is
        handed to the pool's workers by forking (and to a dask cluster by
        pickling it, which its functions must allow).
    frozen : bool
        Also run each seed's learned controller again from its x0 with model and P
        frozen (:func:`run_frozen`): the rows get ``frozen_cost``,
        ``frozen_regulated`` and ``frozen_cost_ratio_vs_lqr``, the report
        ``frozen_regulated`` and ``median_frozen_cost_ratio_vs_lqr``.
    prior_spread : float, optional
        Run each seed with a wrong prior (:func:`with_wrong_prior`: every physical
        parameter scaled by its own factor in [1 − s, 1 + s]; the system needs
        ``parameters``), beside the baselines from the same x₀: LQR designed on
        the prior's linearisation and SOL without the prior.  The rows get
        ``lqr_prior_regulated``, ``lqr_prior_cost``, ``no_prior_regulated``,
        ``no_prior_episodes_used``, ``no_prior_cost``, the report
        ``prior_spread``, ``lqr_prior_regulated`` and ``no_prior_regulated``
        (with ``first_episode_regulated`` for each, see :func:`summarize_sweep`).

    Returns
    -------
    dict
        :func:`summarize_sweep`'s report: ``system``, ``seeds``,
        ``success_rate``, ``regulated``, ``median_time_to_regulate``,
        ``median_cost_ratio_vs_lqr`` (over the seeds where both costs are
        comparable, None if there is none), ``cost_ratio_seeds`` (how many),
        ``lqr_success_rate``, ``peak_abs_u``, ``median_episodes_used``,
        ``wall_time``, ``workers``, ``failed_seeds`` and the per-seed ``runs``.
    """
    key, prepared = _sweep_system(system)  # validate early, and build the problem once before any fork
    if seeds < 1:
        raise ParameterError(f"seeds must be >= 1, got {seeds}")
    if prior_spread is not None:
        if not (0 <= prior_spread < 1):
            raise ParameterError(f"prior_spread must be in [0, 1), got {prior_spread!r}")
        scaled_prior(prepared, first_seed, prior_spread)     # a system without parameters fails here, not per seed
    # a System object travels to forked workers by its key, to a dask cluster as itself
    spec = system if (scheduler is not None and isinstance(system, System)) else key
    jobs = [(spec, s, episodes, duration, with_lqr, frozen, prior_spread) for s in range(first_seed, first_seed + seeds)]
    workers = workers or os.cpu_count() or 1
    t0 = time.perf_counter()
    rows = []
    bar = None
    if progress:
        from tqdm.auto import tqdm
        bar = tqdm(total=len(jobs), desc=f"sweep {prepared.name}", unit="seed", disable=None)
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
        # in the worker after the fork came too late.
        with threadpool_limits(limits=1), ProcessPoolExecutor(max_workers=workers, mp_context=_fork_context(key)) as ex:
            for r in ex.map(_sweep_one, jobs):
                rows.append(r)
                if bar:
                    bar.update(1)
    if bar:
        bar.close()
    if isinstance(system, System):      # the workers are done with it: do not keep the caller's object alive
        _SWEEP_SYSTEMS.pop(key, None)
    out = summarize_sweep(prepared.name, rows, time.perf_counter() - t0, workers)
    if prior_spread is not None:
        out["prior_spread"] = float(prior_spread)
    return out


def _fork_context(key: str):
    """Fork for a System object (the workers find it in the inherited cache); the default otherwise."""
    if key.startswith("<System ") and "fork" in multiprocessing.get_all_start_methods():
        return multiprocessing.get_context("fork")
    return None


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
    """Aggregate per-seed rows into the sweep report (see :func:`sweep`).

    The median J_SOL/J_LQR is over the seeds whose two costs are both
    comparable (``cost_ratio_vs_lqr`` of the row not None); the others are
    counted out, never averaged in.  ``first_episode_regulated`` counts the
    seeds regulated in their first episode, ``lqr_regulated`` those the LQR
    baseline regulated; a sweep with a wrong prior adds the counts of its two
    baselines and ``median_prior_residual``.
    """
    ok = [r for r in rows if r["regulated"]]
    ratios = [r["cost_ratio_vs_lqr"] for r in rows if r.get("cost_ratio_vs_lqr") is not None]
    out = {
        "system": system, "seeds": len(rows),
        "success_rate": len(ok) / len(rows),
        "regulated": len(ok),
        "median_time_to_regulate": float(np.median([r["time_to_regulate"] for r in ok])) if ok else None,
        "median_cost_ratio_vs_lqr": float(np.median(ratios)) if ratios else None,
        "cost_ratio_seeds": len(ratios),
        "lqr_success_rate": (sum(bool(r.get("lqr_regulated")) for r in rows) / len(rows)
                             if "lqr_regulated" in rows[0] else None),
        "peak_abs_u": float(max(r["peak_abs_u"] for r in rows)),
        "median_episodes_used": float(np.median([r["episodes_used"] for r in rows])),
        "wall_time": wall, "workers": workers,
        "failed_seeds": [r["seed"] for r in rows if not r["regulated"]],
        "runs": rows,
    }
    out["first_episode_regulated"] = sum(bool(r["regulated"]) and r["episodes_used"] == 1 for r in rows)
    if "lqr_prior_regulated" in rows[0]:
        out["lqr_prior_regulated"] = sum(bool(r["lqr_prior_regulated"]) for r in rows)
        out["no_prior_regulated"] = sum(bool(r["no_prior_regulated"]) for r in rows)
        out["no_prior_first_episode_regulated"] = sum(bool(r["no_prior_regulated"]) and r["no_prior_episodes_used"] == 1
                                                      for r in rows)
        res = [r["prior_residual"] for r in rows if r.get("prior_residual") is not None]
        out["median_prior_residual"] = float(np.median(res)) if res else None
    if "lqr_regulated" in rows[0]:
        out["lqr_regulated"] = sum(bool(r["lqr_regulated"]) for r in rows)
    if "frozen_cost" in rows[0]:
        fr = [r["frozen_cost_ratio_vs_lqr"] for r in rows if r.get("frozen_cost_ratio_vs_lqr") is not None]
        out["frozen_regulated"] = sum(bool(r["frozen_regulated"]) for r in rows)
        out["median_frozen_cost_ratio_vs_lqr"] = float(np.median(fr)) if fr else None
    return out
