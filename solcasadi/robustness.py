"""Robustness measurements: measurement noise, a plant fault mid-run, actuator limits.

Each measurement takes a system (a :class:`~solcasadi.System`, a benchmark name or
``FILE.py:NAME``) and returns a plain dict (JSON-ready).  Run them from the shell::

    solcasadi robustness noise pendulum lorenz --seeds 20 --plot docs/figures --data docs/data
    solcasadi robustness fault pendulum --fault mass --seeds 20 --plot docs/figures
    solcasadi robustness limits pendulum --bound 1.0 --seeds 20
    solcasadi robustness limits cartpole --bound 30 --seeds 10 --saturation clip --episodes 5

Definitions (also in docs/robustness.md):

* **State scale** of a system (:func:`state_scale`): the RMS of x − x_ref per
  state over noise-free LQR runs from fixed seeds (the SINDy convention of
  noise relative to the signal's RMS); noise σ is a fraction of it.  The first
  definition, half the width of the initial set, is ``kind='initial'``.
* **Success**: the run regulates by the system's own rule
  (:func:`solcasadi.simulate.regulation` on the *true* state: ‖x − x_ref‖ below
  the system's tolerance for the last second, never leaving D).
* Noise runs use the noise settings of :func:`noise_settings`; the noise seed
  is the run's seed, so every row is reproducible.
"""

from __future__ import annotations

import time

import casadi as ca
import numpy as np

from .controller import SOLController
from .settings import SATURATIONS, Forgetting, Smoothed, SOLSettings
from .exceptions import ParameterError
from .runs import run_episodes
from .simulate import Plant, regulation, simulate
from .systems import System, load_system

__all__ = ["state_scale", "noise_settings", "NOISE_LEVELS", "NOISE_DEFAULTS", "NOISE_SYSTEM", "NOISE_VARIANTS", "run_noisy",
           "noise_sweep", "noise_table", "plot_noise",
           "faulted_plant", "run_fault", "fault_sweep", "FORGET_DEFAULTS", "with_input_bound", "run_limited", "limits_sweep",
           ]

NOISE_LEVELS = (0.0, 0.001, 0.01, 0.05)

#: The documented noise default (every system), on top of the system's own settings:
#:
#:
#: * a :class:`~solcasadi.settings.Smoothed` derivative, the least-squares slope over 20
#:   intervals (100 ms at h = 5 ms; its white-noise gain is 0.036 against √2 for one difference);
#: * the first fit after 200 samples (1 s; an early fit on 20 noisy samples threw the
#:   pendulum out of D), a database of 1000;
#: * ``identification.admit_noise = 3``: a sample is admitted only if its prediction error
#:   exceeds 3× the noise of the derivative sample, estimated from the measurements
#:   (otherwise the database fills with samples at rest whose "error" is noise);
#: * ``control.state_filter = 10``: the law sees the causal least-squares line through the
#:   last 10 measured states (50 ms), its noise cut by 0.59.
NOISE_DEFAULTS = {"derivative": Smoothed(window=20), "identification.min_samples": 200,
                  "database.capacity": 1000, "identification.admit_noise": 3.0, "control.state_filter": 10}

#: Per-system additions to :data:`NOISE_DEFAULTS`: the pendulum's λ goes from 0.05 to 0.2 under
#: noise (at σ = 5 %: 74/100 tuning seeds against 45/100; unchanged at 0 and 1 %); on Lorenz
#: λ = 0.2 lost a seed at 1 % (49/50), so it keeps its 0.1.
NOISE_SYSTEM = {"pendulum": {"identification.threshold": 0.2}}


def _system(system) -> System:
    return load_system(system)


#: Seeds of the noise-free LQR runs that define :func:`state_scale` (tuning seeds,
#: never reported ones).
SCALE_SEEDS = tuple(range(1000, 1020))
_SCALE_CACHE: dict = {}


def state_scale(system, kind: str = "rms") -> np.ndarray:
    """Per-state scale σ is a fraction of.

    ``kind='rms'`` (the default, the SINDy convention of noise relative to the
    signal's RMS): the RMS of x_i − x_ref,i over the noise-free runs of the LQR
    baseline (true linearisation, :meth:`System.lqr`) from the x₀ of
    :data:`SCALE_SEEDS`, each over the system's run length, all samples pooled.
    It is fixed per system and does not depend on the controller under test (the
    same LQR runs for every SOL variant); x − x_ref makes it independent of where
    the origin of the coordinates is.  A run that leaves D counts up to where it
    stops.

    ``kind='initial'`` (the first definition, kept to compare): half the width of
    the initial set per state (pendulum [π, 4]); a state whose initial interval is
    a point gets max(‖x_ref − c‖/√n, tolerance), c the centre of the initial set.
    """
    s = _system(system)
    if kind == "initial":
        lo, hi = np.asarray(s.initial_low, float), np.asarray(s.initial_high, float)
        w = 0.5 * (hi - lo)
        move = np.linalg.norm(np.asarray(s.x_ref, float) - 0.5 * (lo + hi)) / np.sqrt(s.n)
        return np.where(w > 0, w, max(move, s.tolerance))
    if kind != "rms":
        raise ParameterError(f"state scale kind must be 'rms' or 'initial', got {kind!r}")
    key = (s.name, s.n, tuple(np.asarray(s.x_ref, float)), tuple(s.initial_low), tuple(s.initial_high), s.duration)
    if key not in _SCALE_CACHE:
        plant, lqr = s.plant(), s.lqr()
        dev = [simulate(plant, lqr, s.sample_x0(seed), s.duration, h=s.settings.h, domain=s.domain).x - s.x_ref
               for seed in SCALE_SEEDS]
        rms = np.sqrt(np.mean(np.vstack(dev) ** 2, axis=0))
        _SCALE_CACHE[key] = np.maximum(rms, 1e-3 * s.tolerance)     # a state LQR never moves keeps a floor
    return _SCALE_CACHE[key].copy()


def noise_settings(system, **overrides) -> SOLSettings:
    """The system's settings with :data:`NOISE_DEFAULTS`, :data:`NOISE_SYSTEM` (and any overrides) applied."""
    s = _system(system)
    return s.settings.with_(**{**NOISE_DEFAULTS, **NOISE_SYSTEM.get(s.name, {}), **overrides})


def _summary(system: System, traj, ctrl=None) -> dict:
    reg, t_reg = regulation(traj, system.x_ref, system.tolerance)
    out = {"regulated": reg, "time_to_regulate": t_reg if reg else None, "cost": traj.cost,
           "stop": traj.stop, "duration": traj.duration,
           "final_error": float(np.linalg.norm(traj.x[-1] - system.x_ref)),
           "last_second_max_error": float(np.linalg.norm(
               traj.x[traj.t >= traj.t[-1] - 1.0] - system.x_ref, axis=1).max()),
           "peak_abs_u": float(np.abs(traj.u).max(initial=0.0))}
    if ctrl is not None:
        out["controller"] = ctrl.summary()
    return out


def _bar(total, desc, progress):
    if not progress:
        return None
    from tqdm.auto import tqdm
    return tqdm(total=total, desc=desc, unit="run", leave=False, disable=None)


# --- 1. measurement noise ---------------------------------------------------------
def run_noisy(system, sigma: float, seed: int = 0, settings: SOLSettings | None = None,
              duration: float | None = None, scale: str = "rms"):
    """One learning run with measurement noise σ (fraction of :func:`state_scale` of kind ``scale``).

    Returns (summary dict, controller, trajectory).
    """
    s = _system(system)
    if not (np.isfinite(sigma) and sigma >= 0):
        raise ParameterError(f"sigma must be a finite fraction >= 0, got {sigma!r}")
    st = (settings or noise_settings(s)).with_(seed=seed)
    ctrl = s.controller(seed, st)          # native code when a compiler is there: same results, faster
    x0 = s.sample_x0(seed)
    traj = simulate(s.plant(), ctrl, x0, duration or s.duration, h=st.h, domain=s.domain,
                    noise=sigma * state_scale(s, scale), noise_seed=seed)
    out = {"system": s.name, "seed": seed, "sigma": sigma, "x0": x0.tolist(), **_summary(s, traj, ctrl)}
    return out, ctrl, traj


def _run_lqr_noisy(s: System, sigma: float, seed: int, duration=None, scale: str = "rms") -> dict:
    """Reference ceiling: LQR on the TRUE linearisation under the same noise (not a SOL run)."""
    x0 = s.sample_x0(seed)
    traj = simulate(s.plant(), s.lqr(), x0, duration or s.duration, h=s.settings.h, domain=s.domain,
                    noise=sigma * state_scale(s, scale), noise_seed=seed)
    return {"seed": seed, "sigma": sigma, **_summary(s, traj)}


def _rate(rows):
    return sum(r["regulated"] for r in rows) / len(rows)


NOISE_VARIANTS = ("sol", "midpoint", "lqr")


def _variant_settings(s: System, variant: str) -> SOLSettings | None:
    if variant == "sol":
        return noise_settings(s)
    if variant == "midpoint":
        return s.settings
    if variant == "lqr":
        return None
    raise ParameterError(f"noise variant must be one of {NOISE_VARIANTS}, got {variant!r}")


def noise_sweep(system, sigmas=NOISE_LEVELS, seeds: int = 20, first_seed: int = 0,
                variants=("sol", "lqr"), duration: float | None = None, progress=False,
                scale: str = "rms") -> dict:
    """Success rate against noise level σ (fraction of :func:`state_scale` of kind ``scale``).

    Variants: ``sol`` is SOL with the documented noise settings (:func:`noise_settings`);
    ``midpoint`` is SOL with the system's own (noise-free) settings; ``lqr`` is
    not SOL but the reference of what feedback on these measurements can do:
    python-control's LQR on the true linearisation, fed the same noisy measurements.
    """
    s = _system(system)
    for v in variants:
        _variant_settings(s, v)
    table = []
    bar = _bar(len(sigmas) * seeds * len(variants), f"noise {s.name}", progress)
    t0 = time.perf_counter()
    for var in variants:
        st = _variant_settings(s, var)
        for sg in sigmas:
            rows = []
            for seed in range(first_seed, first_seed + seeds):
                r = (_run_lqr_noisy(s, sg, seed, duration, scale) if var == "lqr"
                     else run_noisy(s, sg, seed, st, duration, scale)[0])
                rows.append(r)
                if bar:
                    bar.update(1)
            ok = [r for r in rows if r["regulated"]]
            table.append({"variant": var, "sigma": sg, "seeds": seeds, "success_rate": _rate(rows),
                          "regulated": len(ok),
                          "median_last_second_max_error": float(np.median([r["last_second_max_error"] for r in rows])),
                          "median_time_to_regulate": float(np.median([r["time_to_regulate"] for r in ok])) if ok else None,
                          "median_final_error": float(np.median([r["final_error"] for r in rows])),
                          "failed_seeds": [r["seed"] for r in rows if not r["regulated"]],
                          "failed_stops": [r["stop"] for r in rows if not r["regulated"]]})
    if bar:
        bar.close()
    return {"system": s.name, "scale": scale, "state_scale": state_scale(s, scale).tolist(),
            "tolerance": s.tolerance, "noise_settings": {k: v for k, v in noise_settings(s).as_dict().items()},
            "first_seed": first_seed, "table": table, "wall_time": time.perf_counter() - t0}


def noise_table(results) -> str:
    """A markdown table: one row per (system, variant), one column per σ, cells 'regulated/seeds (median error)'."""
    results = [results] if isinstance(results, dict) else list(results)
    sigmas = list(dict.fromkeys(r["sigma"] for res in results for r in res["table"]))
    head = "| system | variant | " + " | ".join(f"σ = {100 * sg:g} %" for sg in sigmas) + " |"
    lines = [head, "|" + "---|" * (2 + len(sigmas))]
    names = {"sol": "SOL (noise default)", "midpoint": "SOL (noise-free settings)", "lqr": "LQR, true model (reference)"}
    for res in results:
        for var in dict.fromkeys(r["variant"] for r in res["table"]):
            cells = []
            for sg in sigmas:
                r = next((r for r in res["table"] if r["variant"] == var and r["sigma"] == sg), None)
                cells.append("—" if r is None else f"{r['regulated']}/{r['seeds']} ({r['median_last_second_max_error']:.3g})")
            lines.append(f"| {res['system']} | {names.get(var, var)} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


# --- 2. a fault mid-run -------------------------------------------------------------
def faulted_plant(system, fault: str = "gain") -> Plant:
    """The system's plant after a fault, with the same cost.

    ``gain``: the input gain halves, f(x, u/2) (any system).
    ``mass``: the pendulum's mass doubles (damping k/m and input gain 1/(m l²) halve).
    """
    s = _system(system)
    x, u = ca.SX.sym("x", s.n), ca.SX.sym("u", s.m)
    if fault == "gain":
        f = s.dynamics(x, 0.5 * u)
    elif fault == "mass":
        if s.name != "pendulum":
            raise ParameterError(f"fault 'mass' is defined for the pendulum only, got {s.name!r}; use 'gain'")
        from .systems import pendulum as pd
        m2 = 2 * pd.M
        f = ca.vertcat(-x[1], -pd.G / pd.L * ca.sin(x[0]) - pd.KF / m2 * x[1] + u[0] / (m2 * pd.L ** 2))
    else:
        raise ParameterError(f"fault must be 'gain' or 'mass', got {fault!r}")
    fun = ca.Function(f"{s.name}_{fault}_fault", [x, u], [f], ["x", "u"], ["xdot"])
    return Plant(fun, s.Q, np.diag(s.R), s.gamma, s.x_ref)


def run_fault(system, fault: str = "gain", seed: int = 0, t_fault: float = 5.0, duration: float = 15.0,
              settings: SOLSettings | None = None):
    """One learning run in which the plant switches to :func:`faulted_plant` at ``t_fault``.

    Success is regulation at the end of the run (after the fault).  The summary
    also gives the identified input coefficients before the fault and at the end,
    next to the faulted plant's true ∂f/∂u at x_ref.
    """
    s = _system(system)
    st = (settings or s.settings).with_(seed=seed)
    ctrl = SOLController(s.problem(), st)
    x0 = s.sample_x0(seed)
    fp = faulted_plant(s, fault)
    snap = {}

    class _Spy:           # records Ξ at the fault without touching the controller
        P = property(lambda self: ctrl.P)
        V = property(lambda self: ctrl.V)
        last_error = property(lambda self: ctrl.last_error)

        def step(self, xm, xd=None):
            if "Xi" not in snap and ctrl._t_total >= t_fault - 1e-12:
                snap["Xi"] = ctrl.Xi.copy()
            return ctrl.step(xm, xd)

    traj = simulate(s.plant(), _Spy(), x0, duration, h=st.h, domain=s.domain, events=[(t_fault, fp)])
    from .lqr import linearize
    _, B_true = linearize(fp.f, s.x_ref)
    _, B_before = linearize(s.f(), s.x_ref)
    B_id = _model_B(ctrl, ctrl.Xi)
    out = {"system": s.name, "fault": fault, "seed": seed, "t_fault": t_fault, "x0": x0.tolist(),
           **_summary(s, traj, ctrl),
           "B_true_before": B_before.ravel().tolist(), "B_true_after": B_true.ravel().tolist(),
           "B_identified_before": _model_B(ctrl, snap["Xi"]).ravel().tolist() if "Xi" in snap else None,
           "B_identified_end": B_id.ravel().tolist(),
           "B_error_end": float(np.linalg.norm(B_id - B_true) / max(np.linalg.norm(B_true), 1e-12))}
    return out, ctrl, traj


def _model_B(ctrl: SOLController, Xi) -> np.ndarray:
    """∂(ΞΘ)/∂u at x̃ = 0 of the identified model."""
    pr = ctrl.problem
    x, u = ca.SX.sym("x", pr.n), ca.SX.sym("u", pr.m)
    J = ca.Function("jb", [x, u], [ca.jacobian(pr.model(x, u, ca.DM(Xi)), u)])
    return J(np.zeros(pr.n), np.zeros(pr.m)).full()


def fault_sweep(system, fault: str = "gain", seeds: int = 20, first_seed: int = 0, t_fault: float = 5.0,
                duration: float = 15.0, forgetting=(False, True), progress=False) -> dict:
    """Success rate over seeds with a fault at ``t_fault``: FIFO only, and with forgetting on large error.

    Forgetting uses :data:`FORGET_DEFAULTS`.
    """
    s = _system(system)
    table = []
    bar = _bar(seeds * len(forgetting), f"fault {s.name}", progress)
    t0 = time.perf_counter()
    for forget in forgetting:
        st = s.settings.with_(**FORGET_DEFAULTS) if forget else s.settings
        rows = []
        for seed in range(first_seed, first_seed + seeds):
            r, _, _ = run_fault(s, fault, seed, t_fault, duration, st)
            rows.append(r)
            if bar:
                bar.update(1)
        table.append({"forgetting": forget, "seeds": seeds, "success_rate": _rate(rows),
                      "median_B_error_end": float(np.median([r["B_error_end"] for r in rows])),
                      "median_forgets": float(np.median([r["controller"]["forgets"] for r in rows])),
                      "failed_seeds": [r["seed"] for r in rows if not r["regulated"]]})
    if bar:
        bar.close()
    return {"system": s.name, "fault": fault, "t_fault": t_fault, "duration": duration,
            "first_seed": first_seed, "table": table, "wall_time": time.perf_counter() - t0}


#: Forgetting on large error used by :func:`fault_sweep`: clear the database when
#: 20 consecutive samples (0.1 s) have a relative prediction error above 20 %,
#: then explore again for 1 s.
FORGET_DEFAULTS = {"identification.forgetting": Forgetting(tol=0.2, after=20, explore_time=1.0)}


# --- 3. actuator limits --------------------------------------------------------------
def with_input_bound(system, bound) -> System:
    """The system with |u_j| ≤ bound_j (its u_min/u_max replaced; a scalar bounds every input)."""
    s = _system(system)
    b = np.broadcast_to(np.asarray(bound, float), (s.m,))
    if not np.all(np.isfinite(b)) or np.any(b <= 0):
        raise ParameterError(f"bound must be finite and > 0, got {bound!r}")
    from dataclasses import replace
    return replace(s, u_min=-b.copy(), u_max=b.copy())


def run_limited(system, bound, seed: int = 0, saturation: str = "clip", duration: float | None = None,
                episodes: int = 1):
    """One learning run with |u_j| ≤ bound_j (the problem's u_min/u_max) and the given saturated law.

    ``episodes`` > 1: up to that many episodes (as :func:`solcasadi.runs.run_learning`,
    stopping at the first regulated one; the system's ``reset_P`` rule); the summary
    is of the last episode plus ``episodes_used``.
    """
    s = _system(system)
    sl = with_input_bound(s, bound)
    if isinstance(episodes, bool) or not isinstance(episodes, (int, np.integer)) or episodes < 1:
        raise ParameterError(f"episodes must be an int >= 1, got {episodes!r}")
    st = s.settings.with_(**{"seed": seed, "control.saturation": saturation})
    ctrl = sl.controller(seed, st)
    x0 = s.sample_x0(seed)
    def episode(_):
        traj = simulate(sl.plant(), ctrl, x0, duration or s.duration, h=st.h, domain=s.domain)
        return traj, _summary(s, traj, ctrl)
    ep, traj, summ = run_episodes(s, ctrl, episode, episodes)
    out = {"system": s.name, "seed": seed, "bound": sl.u_max.tolist(), "saturation": saturation, "x0": x0.tolist(),
           "episodes_used": ep, **summ}
    return out, ctrl, traj


def limits_sweep(system, bounds, seeds: int = 20, first_seed: int = 0, saturations=SATURATIONS,
                 duration: float | None = None, progress=False, episodes: int = 1) -> dict:
    """Success rate against the input bound, for each saturated law."""
    s = _system(system)
    table = []
    bar = _bar(len(bounds) * seeds * len(saturations), f"limits {s.name}", progress)
    t0 = time.perf_counter()
    for sat in saturations:
        for b in bounds:
            rows = []
            for seed in range(first_seed, first_seed + seeds):
                r, _, _ = run_limited(s, b, seed, sat, duration, episodes)
                rows.append(r)
                if bar:
                    bar.update(1)
            ok = [r for r in rows if r["regulated"]]
            table.append({"saturation": sat, "bound": b, "seeds": seeds, "success_rate": _rate(rows),
                          "median_time_to_regulate": float(np.median([r["time_to_regulate"] for r in ok])) if ok else None,
                          "median_cost": float(np.median([r["cost"] for r in ok])) if ok else None,
                          "median_episodes_used": float(np.median([r["episodes_used"] for r in rows])),
                          "peak_abs_u": float(max(r["peak_abs_u"] for r in rows)),
                          "failed_seeds": [r["seed"] for r in rows if not r["regulated"]]})
    if bar:
        bar.close()
    return {"system": s.name, "first_seed": first_seed, "episodes": episodes, "table": table,
            "wall_time": time.perf_counter() - t0}


# --- plots ---------------------------------------------------------------------------
def plot_noise(results, path: str) -> str:
    """Success rate against σ, one panel per system, one line per variant (SOL solid, LQR dashed)."""
    from .plots import _save, plt
    results = [results] if isinstance(results, dict) else list(results)
    fig, axes = plt.subplots(1, len(results), figsize=(5.5 * len(results), 4), squeeze=False)
    names = {"sol": "SOL, noise default", "midpoint": "SOL, noise-free settings",
             "lqr": "LQR on the true model (reference, not SOL)"}
    for ax, res in zip(axes[0], results):
        for var in dict.fromkeys(r["variant"] for r in res["table"]):
            rows = [r for r in res["table"] if r["variant"] == var]
            x = [max(r["sigma"], 1e-4) * 100 for r in rows]
            if var == "lqr":      # hollow and larger, so a SOL curve on top of it stays visible
                ax.plot(x, [100 * r["success_rate"] for r in rows], "s--", mfc="none", ms=10, label=names[var])
            else:
                ax.plot(x, [100 * r["success_rate"] for r in rows], "o-", label=names.get(var, var))
        ax.set_xscale("log")
        ax.set_xlabel(f"noise σ [% of state {'RMS' if res.get('scale', 'rms') == 'rms' else 'scale'}]"
                      " (σ = 0 drawn at 0.01 %)")
        ax.set_ylabel("success rate [%]")
        ax.set_ylim(-5, 105)
        ax.set_title(f"{res['system']} ({res['table'][0]['seeds']} seeds from {res['first_seed']})")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8, loc="lower left")
    fig.suptitle("Success rate against measurement noise")
    return _save(fig, path)


def plot_fault(traj, result: dict, path: str) -> str:
    """States, input and prediction error of one fault run, the fault time marked."""
    from .plots import _save, plt
    fig, (a, b, c) = plt.subplots(3, 1, figsize=(7, 7), sharex=True)
    for i in range(traj.x.shape[1]):
        a.plot(traj.t, traj.x[:, i], label=f"x{i + 1}")
    a.set_ylabel("state")
    a.legend(loc="upper right", fontsize=8)
    for j in range(traj.u.shape[1]):
        b.step(traj.t[:-1], traj.u[:, j], where="post")
    b.set_ylabel("u")
    if traj.pred_error is not None:
        c.semilogy(traj.t, traj.pred_error)
    c.set_ylabel("‖ẋ − ΞΘ‖")
    c.set_xlabel("t [s]")
    for ax in (a, b, c):
        ax.axvline(result["t_fault"], color="r", ls="--", lw=1)
        ax.grid(True, alpha=0.3)
    a.set_title(f"{result['system']}: {result['fault']} fault at t = {result['t_fault']} s (seed {result['seed']}), "
                f"{'regulated' if result['regulated'] else 'NOT regulated'}")
    return _save(fig, path)
