"""solcasadi beside sindy-rl's Farsi2020Controller: time per update and closed-loop cost.

sindy-rl (``nzolman/sindy-rl`` on GitHub; ``sindy_rl/farsi2020/`` in its history,
e.g. at commit 050cb52) implements the same SOL method as solcasadi: a pysindy
affine library for the model, sympy-lambdified Φ and ∂Φ/∂x, the P-ODE integrated
by ``scipy.integrate.solve_ivp`` (RK45) over each update, and the law
u_j = −r_j⁻¹ Φ'P(∂Φ/∂x)W_jΦ.  Its checkout is passed with ``--peer``; it is
imported from there and never copied into this repository.

Peer dependencies (a venv of their own, not the package's dependencies)::

    python3 -m venv /work/venv-peerdeps && . /work/venv-peerdeps/bin/activate
    grep -v '^pysindy==' requirements/ci.lock > /tmp/ci-peer.lock && pip install -r /tmp/ci-peer.lock
    pip install pysindy==1.7.5 scikit-learn==1.5.2 sympy gym==0.26.2
    pip install --no-deps -e .

(pysindy 1.7.5 is the release of the peer's time; it fails on scikit-learn >= 1.6,
whose estimator tags it predates.  gymnasium comes with the lock.  Instead of the
last line, ``PYTHONPATH=.`` in the checkout runs the script against its source.)
No test imports this script: the peer and its dependencies are not CI's.

Run (from the checkout; a peer round on the double pendulum takes minutes)::

    python benchmarks/peer_sindy_rl.py --peer /path/to/sindy-rl --systems pendulum --rounds 3
    python benchmarks/peer_sindy_rl.py --peer /path/to/sindy-rl --systems double_pendulum --rounds 2 --seeds 0
    python benchmarks/peer_sindy_rl.py --peer /path/to/sindy-rl --systems double_pendulum --rounds 1 --seeds 0 \
        --set p_update.max_substeps=4096 --json out.json

What is compared, and how it is kept fair:

* **One recorded run, replayed into every implementation.**  solcasadi's Python
  controller runs the system in closed loop once (seed, x₀); the run records the
  measured states, the samples its database admitted, the sample index and the
  database window of every refit, and the state and P-time of every P update.
  The timing rounds then replay that record into (a) a fresh ``SOLController``
  with CasADi's virtual machine, (b) the same with its functions compiled to
  native code, (c) the current generated C (``solcasadi.codegen``, as
  ``solcasadi codegen SYSTEM``, built with its Makefile's flags), run by a small
  C program written here in closed loop with the generated plant over the
  recorded episodes (same x₀, lengths and P resets; fed the recorded states
  instead, its own held inputs and rounding lead the double pendulum's
  admission decisions elsewhere within a second), and
  (d) the peer: at every refit solcasadi made, pysindy fits the peer's affine
  library on exactly the samples solcasadi's database held; at every P update
  ``Farsi2020Controller.update_P`` integrates the P-time solcasadi covered at the
  same state and the law is evaluated.  One update is one control period: solcasadi's time
  is every ``step`` call in the period (admission and database work of each
  sample, the refit, the P update and the law, the exploration); the peer's is
  its refit, P update and law only, so the comparison is conservative for
  solcasadi.  The implementations alternate within each round and the ratios
  are taken round by round (the machine is shared; absolute times are not facts).
  Times are CPU times (``time.process_time``; in C the process clock around
  untimed calls, less the plant's, for the mean, and a monotonic clock per call
  for the median), with one BLAS thread everywhere.
* **Closed loop.**  The peer runs inside ``SOLController``'s own loop with its
  refit replaced by the pysindy fit and its P update by ``Farsi2020Controller``,
  so the sampling, admission rule, database, update schedule, warm start,
  episodes, exploration signal and saturation are the same code for both, on the
  same plant (RK4, zero-order hold) and cost; J and regulation are compared
  per seed.
* **The same problem.**  Φ is built in pysindy to match solcasadi's bases and
  checked numerically (Φ and ∂Φ/∂x at random states); Q̄ is passed explicitly
  (the peer's default puts Q on the first n bases, which here are 1 and x₁);
  STLSQ gets solcasadi's threshold and no ridge (``alpha=0``).

Differences in the peer's code that the harness works around (each stated in
the output): its ``get_affine_lib_from_base`` library also has the bare inputs
u_j beside the products Φ·u_j (1·u_j repeats them), so ``set_weights_`` cannot
reshape the coefficients; the library's bare-input part is excluded
(``exclude_libs_ = [1]``), leaving [Φ, Φ⊗u], the layout ``set_weights_`` reads.
The double pendulum's regression mask (the odd model class and the invariant
cart position) has no counterpart in the peer's affine library: its fit then runs
pysindy's STLSQ (with the unbiasing refit ``SINDy.fit`` uses) on the masked
columns of the peer's library, and the coefficients go to ``set_weights_`` in the
full layout.  The peer's ``solve_ivp`` integrates the whole interval asked, while
solcasadi's ``p_update.max_substeps`` (8 RK4 steps) caps the P-time of a stiff
update: the replay gives the peer the P-time solcasadi covered; in the closed loop
each integrates as it does by itself (``--set p_update.max_substeps=4096`` makes
the cap too large to bind on these runs).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import os
import shutil
import subprocess
import sys
import tempfile
import time
import warnings
from types import SimpleNamespace

import numpy as np
from threadpoolctl import threadpool_limits

from solcasadi.codegen import generate_system
from solcasadi.controller import model_class_columns
from solcasadi.runs import run_episodes, trajectory_summary
from solcasadi.settings import RK4, FifoDatabase, Midpoint, parse_assignment
from solcasadi.simulate import simulate
from solcasadi.systems import get_system

#: Per system: the settings both implementations run with and the default seeds of the closed loop.
#: The pendulum runs its shipped settings.  The double pendulum's shipped settings use levers of
#: solcasadi that the peer has no counterpart for; they are replaced by the paper's forms: the
#: sampled-data law (``SampledData``) by the continuous P-ODE and law (``RK4``, the peer's method)
#: with the same P-time speed and warm start, done in two updates of 2.5 s of P-time; the
#: exponentially weighted normal equations (``DecayingDatabase``) by the FIFO database of the
#: same length (the peer fits samples); no row weights and no ridge (pysindy's ridge acts on the
#: raw columns, solcasadi's on the unit-norm ones).  The odd model class and the invariant cart
#: position stay (the fit without them fails on the tuning seeds); the peer's fit gets the same
#: column mask (module docstring).
COMPARISONS = {
    "pendulum": {"changes": {}, "seeds": list(range(10))},
    "double_pendulum": {"changes": {"p_update": RK4(speed=10.0, warm_time=5.0, warm_step=2.5),
                                    "database": FifoDatabase(capacity=5000), "identification.ridge": 0.0,
                                    "identification.row_weight": None}, "seeds": [0, 1, 2, 3]},
}


def comparison_system(name: str, extra: dict | None = None):
    """The benchmark with the settings of :data:`COMPARISONS` and ``extra`` changes (a System)."""
    sy = get_system(name)
    changes = {**COMPARISONS[name]["changes"], **(extra or {})}
    return dataclasses.replace(sy, settings=sy.settings.with_(**changes)) if changes else sy


# --- the peer ---------------------------------------------------------------------------------
class Peer:
    """The peer's modules, imported from its checkout, and what builds its pieces for a problem."""

    def __init__(self, path: str):
        path = os.path.abspath(path)
        if not os.path.isfile(os.path.join(path, "sindy_rl", "farsi2020", "controller.py")):
            raise SystemExit(f"--peer {path}: no sindy_rl/farsi2020/controller.py there")
        sys.path.insert(0, path)
        warnings.simplefilter("ignore")          # gym's notice, pysindy's convergence warnings
        import pysindy
        from sindy_rl.farsi2020.controller import Farsi2020Controller
        from sindy_rl.farsi2020.utils import uOpt
        from sindy_rl.sindy_utils import get_affine_lib_from_base
        self.ps, self.Controller, self.uOpt = pysindy, Farsi2020Controller, uOpt
        self.affine_lib_from_base = get_affine_lib_from_base
        self.path = path

    def base_library(self, problem):
        """The pysindy library of Φ, in solcasadi's order ({1, x, sin x} or {1, x, x²})."""
        ps, n = self.ps, problem.n
        names = list(problem.bases.names)
        lin = [f"x{i + 1}" for i in range(n)]
        if names == ["1"] + lin + [f"sin({v})" for v in lin]:
            return ps.CustomLibrary(library_functions=[lambda x: x, lambda x: np.sin(x)],
                                    function_names=[lambda s: s, lambda s: f"sin({s})"], include_bias=True)
        if names == ["1"] + lin + [f"{v}^2" for v in lin]:
            return ps.PolynomialLibrary(degree=2, include_interaction=False, include_bias=True)
        raise SystemExit(f"no pysindy library for the bases {names}")

    def affine_library(self, problem):
        """The peer's affine library of Φ, without its bare inputs (see the module docstring)."""
        lib = self.affine_lib_from_base(self.base_library(problem), n_state=problem.n, n_control=problem.m)
        lib.exclude_libs_ = [1]
        return lib

    def controller(self, problem, settings):
        """A Farsi2020Controller for the problem: Q̄, r, γ given, P₀ = 0, W = W_j = 0 until a fit."""
        s = settings
        c = self.Controller({"n_state": problem.n, "n_control": problem.m,
                             "affine_lib": self.affine_library(problem),
                             "P0": np.zeros((problem.p, problem.p)), "r": np.asarray(problem.r, float),
                             "Q": np.asarray(problem.Qbar, float), "gamma": problem.gamma,
                             "dt": s.control_every * s.h * s.p_update.speed})
        c.W = np.zeros((problem.n, problem.p))
        c.Wj = np.zeros((problem.m, problem.n, problem.p))
        _check_phi(c, problem)
        return c

    def fitter(self, problem, settings):
        """A function (X, U, Ẋ, controller) -> Ξ (solcasadi's layout) that refits the peer's model."""
        ps, s = self.ps, settings.identification
        lib = self.affine_library(problem)
        n, m, p = problem.n, problem.m, problem.p
        columns = model_class_columns(problem, settings)
        if columns is None:
            model = ps.SINDy(feature_library=lib, optimizer=ps.STLSQ(threshold=s.threshold, alpha=s.ridge))

            def fit(X, U, Xd, c):
                model.fit(X, u=U, x_dot=Xd)
                c.set_weights_(SimpleNamespace(model=model))
                return model.optimizer.coef_
        else:
            keep = _peer_columns(columns, p, m)
            opt = ps.optimizers.SINDyOptimizer(ps.STLSQ(threshold=s.threshold, alpha=s.ridge), unbias=True)
            full = np.zeros((n, p * (1 + m)))
            lib.fit(np.zeros((1, n + m)))

            def fit(X, U, Xd, c):
                T = lib.transform(np.hstack([X, U]))
                opt.fit(np.asarray(T)[:, keep], Xd)
                full[:] = 0.0
                full[:, keep] = opt.coef_
                c.set_weights_(SimpleNamespace(model=SimpleNamespace(optimizer=SimpleNamespace(coef_=full))))
                return full
        return lambda X, U, Xd, c: _to_xi(fit(X, U, Xd, c), p, m)


def _peer_columns(columns, p, m):
    """solcasadi's column mask (Ξ = [W, W_1, ..., W_m]) in the peer's layout [Φ, Φ⊗u] (Φ_i u_j at p + i m + j)."""
    keep = np.zeros(p * (1 + m), bool)
    keep[:p] = columns[:p]
    for j in range(m):
        keep[p + np.arange(p) * m + j] = columns[p * (j + 1):p * (j + 2)]
    return keep


def _to_xi(coef, p, m):
    """The peer's coefficients [W, Φ⊗u] as solcasadi's Ξ = [W, W_1, ..., W_m]."""
    coef = np.asarray(coef, float)
    Xi = np.empty_like(coef)
    Xi[:, :p] = coef[:, :p]
    for j in range(m):
        Xi[:, p * (j + 1):p * (j + 2)] = coef[:, p + j::m][:, :p]
    return Xi


def _check_phi(c, problem):
    """The peer's lambdified Φ and ∂Φ/∂x equal solcasadi's at random states (same bases, same order)."""
    rng = np.random.default_rng(0)
    for x in rng.uniform(-1.0, 1.0, (5, problem.n)):
        a = np.asarray(c.phi_fn(x), float).ravel()
        b = np.asarray(problem.phi(x)).ravel()
        da = np.asarray(c.dphi_fn(x), float)
        db = np.asarray(problem.dphi(x))
        if not (np.allclose(a, b, rtol=1e-12, atol=1e-12) and np.allclose(da, db, rtol=1e-12, atol=1e-12)):
            raise SystemExit(f"the peer's Φ differs from solcasadi's: {c.phi_feature_names} vs {problem.bases.names}")


class PeerPUpdate:
    """``Farsi2020Controller.update_P`` and its law in the place of solcasadi's P update (closed loop)."""

    def __init__(self, c, problem):
        self.c, self.problem = c, problem
        self.last_reset, self.last_tau, self.last_work, self.last_warm_time = False, 0.0, 0, 0.0

    def advance(self, xt, P, Xi, dt, rho=None, stats=None):
        c = self.c
        c.P = np.array(P, dtype=float)
        xt = np.asarray(xt, float)
        P_next = c.update_P(xt, dt)
        u = np.atleast_1d(np.asarray(c.compute_action(xt, update_P=False), float))
        phi = np.asarray(c.phi_fn(xt), float).ravel()
        self.last_tau = dt
        return P_next, u, float(phi @ P_next @ phi), None

    def control(self, xt, P, Xi):
        self.c.P = np.array(P, dtype=float)
        return np.atleast_1d(np.asarray(self.c.compute_action(np.asarray(xt, float), update_P=False), float))

    def warm_start(self, xt, P, Xi, total, step, stats=None):
        n = max(1, int(math.ceil(total / step)))
        for _ in range(n):
            P = self.advance(xt, P, Xi, total / n)[0]
        self.last_warm_time = total
        return P, None, False


def peer_sol_controller(peer, system, settings, seed):
    """A SOLController whose refit is the peer's pysindy fit and whose P update is the peer's.

    Everything else (sampling, admission, database, schedule, warm start,
    exploration, saturation, episodes) is SOLController's own loop.
    """
    problem = system.problem()
    ctrl = system.controller(seed, settings, problem=problem, native=False)
    c = peer.controller(problem, settings)
    fit_peer = peer.fitter(problem, settings)
    ident = ctrl.identifier
    n = problem.n

    def fit(start=True):
        # the four benchmarks' fits are never spread over samples (identify.FIT_BUDGET): one call fits
        if not start or not ident._dirty or ident.db.size < ident.min_samples:
            return False
        ident._dirty = False
        size = ident.db.size
        R, Xd = ident.db.records[:size], ident.db.xdot[:size]
        Xi = fit_peer(R[:, :n], R[:, n:], Xd, c)
        if not np.all(np.isfinite(Xi)):
            ident.rejected_fits += 1
            return False
        ident.Xi = Xi
        ident.fits += 1
        ident._refilling = False
        return True

    ident.fit = fit
    ctrl._pupdate = PeerPUpdate(c, problem)
    return ctrl


# --- the recorded run -------------------------------------------------------------------------
def _check_settings(settings):
    """Refuse settings the comparison cannot give the peer: the replay reads the database as a FIFO of
    (x, u) records with unweighted ẋ, the peer has only the continuous law and one model class for the
    whole run, and pysindy's ridge is not solcasadi's (raw columns against unit-norm ones)."""
    s, ident = settings, settings.identification
    plain = {"database": (s.database, isinstance(s.database, FifoDatabase)),
             "derivative": (s.derivative, isinstance(s.derivative, Midpoint)),
             "p_update": (s.p_update, isinstance(s.p_update, RK4)),
             "identification.row_weight": (ident.row_weight, ident.row_weight is None),
             "identification.forgetting": (ident.forgetting, ident.forgetting is None),
             "identification.model_class_until": (ident.model_class_until, ident.model_class_until is None),
             "identification.ridge": (ident.ridge, ident.ridge == 0.0),
             "control.state_filter": (s.control.state_filter, s.control.state_filter == 1)}
    bad = {k: v for k, (v, ok) in plain.items() if not ok}
    if bad:
        raise SystemExit(f"settings not supported by the replay: {bad}")


def learning_trial(system, ctrl, x0):
    """Up to ``system.episodes`` episodes from x0 (the runner's episode rule); returns the last summary."""
    plant = system.plant()
    s = ctrl.settings

    def episode(ep):
        traj = simulate(plant, ctrl, x0, system.duration, h=s.h, domain=system.domain)
        return traj, trajectory_summary(system, traj)
    ep, traj, summ = run_episodes(system, ctrl, episode, system.episodes)
    summ["episodes_used"] = ep
    summ["capped_updates"] = ctrl.stats.capped_updates
    return summ


def record_run(system, seed, x0):
    """One closed-loop learning trial of solcasadi's Python controller, with what the replays need."""
    s = system.settings.with_(seed=seed)
    _check_settings(s)
    ctrl = system.controller(seed, s, native=False)
    rec = SimpleNamespace(x=[], resets=[], admitted=[], fits=[], advances=[])
    ident, db, pu = ctrl.identifier, ctrl.identifier.db, ctrl._pupdate
    step, fit, add, advance, reset = ctrl.step, ident.fit, db.add, pu.advance, ctrl.reset_episode

    def step_(x, xdot=None):
        rec.x.append(np.array(x, float))
        return step(x, xdot)

    def fit_(start=True):
        changed = fit(start)
        if changed:
            rec.fits.append((ctrl.stats.samples, db.total_added, db.size, ident.Xi.copy()))
        return changed

    def add_(theta, xdot, record=None):
        rec.admitted.append((np.array(record, float), np.array(xdot, float)))
        add(theta, xdot, record)

    def advance_(xt, P, Xi, dt, rho=None, stats=None):
        out = advance(xt, P, Xi, dt, rho, stats)
        rec.advances.append((ctrl.stats.samples, np.array(xt, float), float(pu.last_tau), out[1].copy(),
                             out[0].copy(), float(dt), bool(pu.last_reset)))
        return out

    def reset_(reset_P=False):
        rec.resets.append((ctrl.stats.samples, bool(reset_P)))
        reset(reset_P=reset_P)

    ctrl.step, ident.fit, db.add, pu.advance, ctrl.reset_episode = step_, fit_, add_, advance_, reset_
    summary = learning_trial(system, ctrl, x0)
    rec.x = np.array(rec.x)
    rec.summary, rec.settings, rec.seed, rec.x0 = summary, s, seed, np.asarray(x0, float)
    rec.records = np.array([a for a, _ in rec.admitted])
    rec.xdot = np.array([b for _, b in rec.admitted])
    rec.update_samples = np.array(sorted({a[0] for a in rec.advances}))
    return rec


def _periods(rec, samples):
    """Index of the control period (the update it belongs to) of each sample index."""
    return np.searchsorted(rec.update_samples, samples, side="right") - 1


# --- the replays ------------------------------------------------------------------------------
def replay_solcasadi(system, rec, native):
    """Step a fresh SOLController through the recorded states; per-update times and its u."""
    ctrl = system.controller(rec.seed, rec.settings, native=native)
    ident, pu = ctrl.identifier, ctrl._pupdate
    fit, advance = ident.fit, pu.advance
    clock = time.process_time
    spent = {"fit": 0.0, "p": 0.0}

    def fit_(start=True):
        t = clock()
        r = fit(start)
        spent["fit"] += clock() - t
        return r

    def advance_(*a, **k):
        t = clock()
        r = advance(*a, **k)
        spent["p"] += clock() - t
        return r
    ident.fit, pu.advance = fit_, advance_
    resets = dict(rec.resets)
    N = len(rec.x)
    T = np.zeros(N)
    U = np.zeros((N, system.m))
    for k in range(N):
        if k in resets:
            ctrl.reset_episode(reset_P=resets[k])
        t = clock()
        U[k] = ctrl.step(rec.x[k])
        T[k] = clock() - t
    per = np.bincount(_periods(rec, np.arange(N)), weights=T, minlength=len(rec.update_samples))
    return {"per_update": per, "fit_total": spent["fit"], "p_total": spent["p"], "u": U}


def replay_peer(peer, system, rec):
    """The peer's refits and P updates at solcasadi's schedule, on the recorded samples and states."""
    problem = system.problem()
    s = rec.settings
    c = peer.controller(problem, s)
    fit = peer.fitter(problem, s)
    n = problem.n
    ev = ([(k, 0, "reset", rp) for k, rp in rec.resets]
          + [(a[0], 1, "p", i) for i, a in enumerate(rec.advances)]
          + [(f[0], 2, "fit", i) for i, f in enumerate(rec.fits)])
    ev.sort(key=lambda e: (e[0], e[1]))
    clock = time.process_time
    t_upd = np.zeros(len(rec.update_samples))
    t_fit = t_p = 0.0
    xi_err, support_same, u_peer, p_err = [], [], [], []
    for k, _, kind, arg in ev:
        if kind == "reset":
            if arg:
                c.P = np.zeros_like(c.P)
            continue
        if kind == "fit":
            _, total, size, Xi_sol = rec.fits[arg]
            X = rec.records[total - size:total]
            t = clock()
            Xi = fit(X[:, :n], X[:, n:], rec.xdot[total - size:total], c)
            dt = clock() - t
            t_fit += dt
            xi_err.append(np.linalg.norm(Xi - Xi_sol) / max(np.linalg.norm(Xi_sol), 1e-300))
            support_same.append(bool(np.array_equal(Xi != 0, Xi_sol != 0)))
        else:
            _, xt, h = rec.advances[arg][:3]
            t = clock()
            c.update_P(xt, h)
            u = c.compute_action(xt, update_P=False)
            dt = clock() - t
            t_p += dt
            u_peer.append(np.atleast_1d(u))
            P_sol = rec.advances[arg][4]
            p_err.append(np.linalg.norm(c.P - P_sol) / max(np.linalg.norm(P_sol), 1e-300))
        t_upd[_periods(rec, k)] += dt
    u_sol = np.array([a[3] for a in rec.advances])
    u_peer = np.array(u_peer).reshape(u_sol.shape)
    du = np.abs(u_peer - u_sol).max(axis=1) / np.maximum(np.abs(u_sol).max(axis=1), 1e-3)
    return {"per_update": t_upd, "fit_total": t_fit, "p_total": t_p,
            "xi_rel_err": np.array(xi_err), "support_same": np.array(support_same),
            "u_rel_err": du, "P_rel_err": np.array(p_err)}


_HARNESS = r"""/* The generated controller in closed loop with the generated plant (RK4, zero-order hold), over
   the recorded run's episodes (same x0, same lengths, same P resets), three times from a fresh
   state: (A) untimed, between two reads of the process CPU clock, keeping the trajectory; (P) the
   plant alone over A's trajectory, likewise, so that A - P is the controller's CPU time; (B) a
   monotonic-clock read before and after every controller call, less the cost of one read. */
#define _POSIX_C_SOURCE 199309L
#include <stdio.h>
#include <stdlib.h>
#include <time.h>
#include "@P@_sol.h"
#include "@P@_plant.h"

static double clk(clockid_t id) {
  struct timespec t;
  clock_gettime(id, &t);
  return (double)t.tv_sec + 1e-9 * (double)t.tv_nsec;
}

static int cmp(const void* a, const void* b) {
  double x = *(const double*)a, y = *(const double*)b;
  return (x > y) - (x < y);
}

static @P@_sol_state s;
static casadi_real pw[65536];
static casadi_int piw[1024];

static void plant(const casadi_real* x, const casadi_real* u, casadi_real t, casadi_real h, casadi_real* xn) {
  const casadi_real* arg[16];
  casadi_real* res[16];
  casadi_real dJ;
  arg[0] = x; arg[1] = u; arg[2] = &t; arg[3] = &h;
  res[0] = xn; res[1] = &dJ;
  @P@_plant_rk4(arg, res, piw, pw, 0);
}

/* argv: x0.bin episodes.txt (lines: samples reset_P) h out.bin.  out.bin, per sample of the run:
   flag (1: the call ran a control update), flag (1: the call refitted), u (NU), x (NX), B's seconds
   of the call; then A's and P's CPU seconds, the cost of one clock read, and A's counts of
   refits, admitted samples, capped P updates and P resets. */
int main(int argc, char** argv) {
  long ne = 0, len[4096], N = 0, k, e, n, j;
  int rp[4096], i, run;
  double x0[@U@_NX], h, *O, cpu[2] = {0.0, 0.0}, cal[1001], c0 = 0.0, t1, counts[4];
  casadi_int a1, a2, a3, a4;
  FILE* f;
  const long W = 3 + @U@_NU + @U@_NX;
  if (argc != 5) return 2;
  @P@_plant_rk4_work(&a1, &a2, &a3, &a4);
  if (a1 > 16 || a2 > 16 || a3 > 1024 || a4 > 65536) return 8;
  f = fopen(argv[1], "rb");
  if (!f || fread(x0, sizeof(double), @U@_NX, f) != @U@_NX) return 4;
  fclose(f);
  f = fopen(argv[2], "r");
  if (!f) return 5;
  while (ne < 4096 && fscanf(f, "%ld %d", &len[ne], &rp[ne]) == 2) N += len[ne++];
  fclose(f);
  h = atof(argv[3]);
  O = malloc(sizeof(double) * (size_t)(N * W));
  if (!O) return 3;
  for (j = 0; j < 1001; j++) { c0 = clk(CLOCK_MONOTONIC); cal[j] = clk(CLOCK_MONOTONIC) - c0; }
  qsort(cal, 1001, sizeof(double), cmp);
  for (run = 0; run < 3; run++) {
    @P@_sol_init(&s);
    n = 0;
    c0 = clk(CLOCK_PROCESS_CPUTIME_ID);
    for (e = 0; e < ne; e++) {
      casadi_real x[@U@_NX], xn[@U@_NX], u[@U@_NU];
      if (e > 0 && run != 1) @P@_sol_reset_episode(&s, rp[e]);
      for (i = 0; i < @U@_NX; i++) x[i] = (casadi_real)x0[i];
      for (k = 0; k < len[e]; k++, n++) {
        double* o = O + n * W;
        if (run == 1) {             /* the plant alone over A's trajectory */
          plant(o + 2 + @U@_NU, o + 2, (casadi_real)((double)k * h), (casadi_real)h, xn);
          continue;
        }
        if (run == 0) {
          long cu = s.control_updates, fits = s.fits;
          for (i = 0; i < @U@_NX; i++) o[2 + @U@_NU + i] = (double)x[i];
          if (@P@_sol_step(&s, x, u) != 0) return 6;
          o[0] = s.control_updates > cu;
          o[1] = s.fits > fits;
          for (i = 0; i < @U@_NU; i++) o[2 + i] = (double)u[i];
        } else {
          c0 = clk(CLOCK_MONOTONIC);
          if (@P@_sol_step(&s, x, u) != 0) return 6;
          t1 = clk(CLOCK_MONOTONIC);
          o[W - 1] = t1 - c0 - cal[500];
        }
        plant(x, u, (casadi_real)((double)k * h), (casadi_real)h, xn);
        for (i = 0; i < @U@_NX; i++) x[i] = xn[i];
      }
    }
    if (run < 2) cpu[run] = clk(CLOCK_PROCESS_CPUTIME_ID) - c0;
    if (run == 0) {
      counts[0] = (double)s.fits;
      counts[1] = (double)s.db_total_added;
      counts[2] = (double)s.capped_updates;
      counts[3] = (double)s.p_resets;
    }
  }
  f = fopen(argv[4], "wb");
  if (!f) return 7;
  fwrite(O, sizeof(double), (size_t)(N * W), f);
  fwrite(cpu, sizeof(double), 2, f);
  fwrite(&cal[500], sizeof(double), 1, f);
  fwrite(counts, sizeof(double), 4, f);
  fclose(f);
  return 0;
}
"""


def build_c(system, rec, out_dir):
    """Generate the current C for the comparison system (as ``solcasadi codegen``), build it, write the inputs."""
    if os.path.isdir(out_dir):
        shutil.rmtree(out_dir)
    generate_system(system, out_dir, seed=rec.seed)
    pfx = system.name
    make = ["make", "-s", "-C", out_dir]
    objects = [f"{pfx}_funcs.o", f"{pfx}_kernels.o", f"{pfx}_sol.o", f"{pfx}_plant.o"]
    subprocess.run(make + objects, check=True)
    flags = subprocess.run(make + ["--eval", "peer-flags: ; @echo $(CPPFLAGS) $(CFLAGS) $(ARCH)", "peer-flags"],
                           check=True, capture_output=True, text=True).stdout.split()
    with open(os.path.join(out_dir, "replay.c"), "w") as fh:
        fh.write(_HARNESS.replace("@P@", pfx).replace("@U@", pfx.upper()))
    subprocess.run(["cc", *flags, "replay.c", *objects, "-o", "replay", "-lm"], cwd=out_dir, check=True)
    rec.x0.astype(np.float64).tofile(os.path.join(out_dir, "x0.bin"))
    starts = [0] + [k for k, _ in rec.resets] + [len(rec.x)]
    flags_P = [0] + [int(rp) for _, rp in rec.resets]
    with open(os.path.join(out_dir, "episodes.txt"), "w") as fh:
        fh.writelines(f"{b - a} {r}\n" for a, b, r in zip(starts[:-1], starts[1:], flags_P))
    return " ".join(flags)


def replay_c(system, rec, out_dir):
    """One run of the C program: the controller's mean CPU time per update, per-update times, u and x."""
    N, n, m = len(rec.x), system.n, system.m
    W = 3 + m + n
    subprocess.run(["./replay", "x0.bin", "episodes.txt", repr(rec.settings.h), "out.bin"], cwd=out_dir, check=True)
    raw = np.fromfile(os.path.join(out_dir, "out.bin"))
    O = raw[:N * W].reshape(N, W)
    (cpu_a, cpu_p), read, counts = raw[N * W:N * W + 2], raw[N * W + 2], raw[N * W + 3:].astype(int)
    upd, fit = O[:, 0] > 0, O[:, 1] > 0
    period = np.cumsum(upd) - 1
    per = np.bincount(period[period >= 0], weights=O[period >= 0, -1], minlength=int(upd.sum()))
    return {"per_update": per, "u": O[:, 2:2 + m], "x": O[:, 2 + m:2 + m + n], "updates": int(upd.sum()),
            "cpu_total": cpu_a - cpu_p, "clock_read": read, "fit_step_total": O[fit, -1].sum(),
            "counts": dict(zip(("refits", "admitted", "capped", "p_resets"), counts.tolist()))}


# --- the report -------------------------------------------------------------------------------
def timing(peer, system, rec, rounds, c_dir, with_c):
    """``rounds`` rounds of every replay, alternating; per round the mean and median time per update."""
    names = ["peer", "python", "python_native"] + (["c"] if with_c else [])
    rows = {k: [] for k in names}
    extra = {}
    for i in range(rounds):
        wall = []
        for name in names:
            t = time.perf_counter()
            if name == "peer":
                r = replay_peer(peer, system, rec)
                extra["agreement"] = r
            elif name == "c":
                r = replay_c(system, rec, c_dir)
                extra["u_c"], extra["c_counts"], extra["c_updates"] = r["u"], r["counts"], r["updates"]
                extra["c_max_dx"] = float(np.abs(r["x"] - rec.x).max())
            else:
                r = replay_solcasadi(system, rec, native=(name == "python_native"))
                extra["u_" + name] = r["u"]
            rows[name].append(r)
            wall.append(f"{name} {time.perf_counter() - t:.0f} s")
        print(f"  round {i + 1}/{rounds}: " + ", ".join(wall), flush=True)
    out = {}
    U = len(rec.update_samples)
    for name, rs in rows.items():
        mean = np.array([r.get("cpu_total", r["per_update"].sum()) / U for r in rs])
        med = np.array([np.median(r["per_update"]) for r in rs])
        out[name] = {"mean_us": mean * 1e6, "median_us": med * 1e6}
        if "fit_total" in rs[0]:
            fit, p = (np.array([r[k] for r in rs]) for k in ("fit_total", "p_total"))
            out[name]["fit_us_per_fit"] = fit / max(len(rec.fits), 1) * 1e6
            out[name]["p_us_per_update"] = p / U * 1e6
            out[name]["parts_us_per_update"] = (fit + p) / U * 1e6
        if name == "c":
            refits = np.array([r["counts"]["refits"] for r in rs])
            per_fit = np.array([r["fit_step_total"] for r in rs]) / np.maximum(refits, 1)
            out[name]["fit_us_per_fit"] = per_fit * 1e6
            # the mean had the C refit as often as the recorded run did (its replay's decisions differ)
            out[name]["mean_us_at_recorded_refits"] = (mean + (len(rec.fits) - refits) * per_fit / U) * 1e6
    for name in names[1:]:
        out[name]["ratio_mean"] = out["peer"]["mean_us"] / out[name]["mean_us"]
        out[name]["ratio_median"] = out["peer"]["median_us"] / out[name]["median_us"]
        if "mean_us_at_recorded_refits" in out[name]:
            out[name]["ratio_mean_at_recorded_refits"] = out["peer"]["mean_us"] / out[name]["mean_us_at_recorded_refits"]
        if "parts_us_per_update" in out[name]:
            out[name]["ratio_parts"] = out["peer"]["parts_us_per_update"] / out[name]["parts_us_per_update"]
    u_ref = extra["u_python"]
    checks = {"max_abs_du": {k[2:]: float(np.abs(extra[k] - u_ref).max())
                             for k in ("u_python_native", "u_c") if k in extra},
              "recorded_counts": {"refits": len(rec.fits), "admitted": len(rec.admitted),
                                  "capped": sum(a[2] < a[5] for a in rec.advances),
                                  "p_resets": sum(a[6] for a in rec.advances)}}
    if with_c:
        checks["c_counts"] = dict(extra["c_counts"], updates=extra["c_updates"])
        checks["c_max_abs_dx"] = extra["c_max_dx"]
    return out, extra["agreement"], checks


def closed_loop(peer, system, seeds):
    """Per seed: solcasadi's and the peer's learning trial from the same x₀ with the same exploration."""
    rows = []
    for seed in seeds:
        x0 = system.sample_x0(seed)
        s = system.settings.with_(seed=seed)
        t = time.perf_counter()
        a = learning_trial(system, system.controller(seed, s, native=False), x0)
        ta = time.perf_counter() - t
        t = time.perf_counter()
        b = learning_trial(system, peer_sol_controller(peer, system, s, seed), x0)
        tb = time.perf_counter() - t
        both = a["cost_comparable"] and b["cost_comparable"]
        rows.append({"seed": seed, "x0": x0.tolist(),
                     "sol": {k: a[k] for k in ("regulated", "episodes_used", "cost", "stop", "capped_updates")},
                     "peer": {k: b[k] for k in ("regulated", "episodes_used", "cost", "stop")},
                     "wall_s": [ta, tb],
                     "J_rel_diff": (b["cost"] - a["cost"]) / a["cost"] if both else None})
        print(f"  seed {seed}: solcasadi {_trial(a)} | peer {_trial(b)}"
              + (f" | J_peer/J_sol - 1 = {rows[-1]['J_rel_diff']:+.1e}" if both else "")
              + f" | solcasadi's capped P updates {a['capped_updates']} | wall {ta:.0f} s / {tb:.0f} s", flush=True)
    return rows


def _trial(r):
    return f"{'regulated' if r['regulated'] else 'not regulated'} ep {r['episodes_used']} J {r['cost']:.6g} ({r['stop']})"


def _mm(a):
    a = np.asarray(a, float)
    return f"{np.median(a):9.1f} [{a.min():.1f}-{a.max():.1f}]"


def _rr(a):
    a = np.asarray(a, float)
    return f"{np.median(a):7.1f}x [{a.min():.1f}-{a.max():.1f}]"


def report_timing(system, rec, out, agree, checks, flags):
    s = rec.settings
    print(f"\n{system.name}: p = {system.problem().p}, h = {s.h} s, update every {s.control_every} samples; "
          f"recorded run seed {rec.seed}, x0 {np.round(rec.x0, 4).tolist()}: {len(rec.x)} samples, "
          f"{len(rec.update_samples)} updates, {len(rec.fits)} refits, {len(rec.advances)} P updates "
          f"({rec.summary['episodes_used']} episodes, regulated {rec.summary['regulated']})")
    print("  CPU time per update in us, median over rounds [min-max]; ratio = peer / implementation, round by round")
    print("  whole update: every step call of the control period (solcasadi) or the refit, P update and law (peer);")
    print("  parts: the refit, P update and law only, on both sides (solcasadi's per-sample admission left out)")
    print(f"  {'implementation':<24}{'whole: mean':>24}{'ratio':>20}{'whole: median':>24}{'ratio':>20}"
          f"{'parts: mean':>24}{'ratio':>20}{'refit (per refit)':>26}{'P + law':>24}")
    labels = {"peer": "sindy-rl Farsi2020", "python": "solcasadi Python", "python_native": "solcasadi Python native",
              "c": "solcasadi generated C"}
    for name, r in out.items():
        cell = (lambda k, f: f(r[k]) if k in r else "")
        print(f"  {labels[name]:<24}{_mm(r['mean_us']):>24}{cell('ratio_mean', _rr):>20}{_mm(r['median_us']):>24}"
              f"{cell('ratio_median', _rr):>20}{cell('parts_us_per_update', _mm):>24}{cell('ratio_parts', _rr):>20}"
              f"{cell('fit_us_per_fit', _mm):>26}{cell('p_us_per_update', _mm):>24}")
    if "c" in out:
        c = out["c"]
        print(f"  C flags: {flags}; refit column: wall time of the C calls that refit (incl. that sample's admission); "
              f"C mean with the recorded run's {len(rec.fits)} refits instead of its own "
              f"{checks['c_counts']['refits']}: {_mm(c['mean_us_at_recorded_refits'])} us, "
              f"ratio {_rr(c['ratio_mean_at_recorded_refits'])}")
    print("  replays of the recorded run: max |u - u_python| "
          + ", ".join(f"{k} {v:.2g}" for k, v in checks["max_abs_du"].items())
          + f"; Python: {checks['recorded_counts']}"
          + (f"; C: {checks['c_counts']}, max |x_C - x_recorded| {checks['c_max_abs_dx']:.2g}"
             if "c_counts" in checks else ""))
    print(f"  same data, peer vs solcasadi: refit |Xi_peer - Xi_sol|/|Xi_sol| median {np.median(agree['xi_rel_err']):.2g}, "
          f"max {agree['xi_rel_err'].max():.2g}, same support in {agree['support_same'].mean():.0%} of refits; "
          f"law |u_peer - u_sol|/max(|u_sol|, 1e-3) median {np.median(agree['u_rel_err']):.2g}, "
          f"95% {np.quantile(agree['u_rel_err'], 0.95):.2g}, max {agree['u_rel_err'].max():.2g}; "
          f"|P_peer - P_sol|/|P_sol| median {np.median(agree['P_rel_err']):.2g}, max {agree['P_rel_err'].max():.2g}")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--peer", required=True, help="checkout of sindy-rl with sindy_rl/farsi2020 (e.g. at 050cb52)")
    ap.add_argument("--systems", nargs="+", default=list(COMPARISONS), choices=list(COMPARISONS))
    ap.add_argument("--seed", type=int, default=0, help="seed of the recorded run (x0 and exploration; default 0)")
    ap.add_argument("--rounds", type=int, default=3, help="timing rounds (default 3)")
    ap.add_argument("--seeds", type=int, nargs="*", default=None,
                    help="closed-loop seeds (default: per system, see COMPARISONS; none: skip the closed loop)")
    ap.add_argument("--set", action="append", default=[], metavar="FIELD=VALUE",
                    help="change a setting of every system's comparison settings (e.g. p_update.max_substeps=4096)")
    ap.add_argument("--no-c", action="store_true", help="skip the generated C")
    ap.add_argument("--build", default=None, help="folder for the generated C (default: a temporary one)")
    ap.add_argument("--json", default=None, help="write every number to this file")
    a = ap.parse_args(argv)
    peer = Peer(a.peer)
    print(f"peer: {peer.path}; pysindy {peer.ps.__version__}; load average {os.getloadavg()[0]:.1f} "
          f"on {os.cpu_count()} cores")
    result = {}
    tmp = tempfile.mkdtemp(prefix="peer_sindy_rl_") if a.build is None else a.build
    limit = threadpool_limits(limits=1)      # one BLAS thread for every side: no pool fighting for shared cores
    try:
        for name in a.systems:
            extra = dict(parse_assignment(t) for t in a.set)
            system = comparison_system(name, extra)
            changes = {**COMPARISONS[name]["changes"], **extra}
            print(f"\n== {name}: shipped settings" + (f" with {changes}" if changes else ""), flush=True)
            rec = record_run(system, a.seed, system.sample_x0(a.seed))
            flags = None if a.no_c else build_c(system, rec, os.path.join(tmp, name))
            out, agree, checks = timing(peer, system, rec, a.rounds, os.path.join(tmp, name), not a.no_c)
            report_timing(system, rec, out, agree, checks, flags)
            seeds = COMPARISONS[name]["seeds"] if a.seeds is None else a.seeds
            rows = []
            if seeds:
                print(f"  closed loop, seeds {seeds} (x0 drawn from the initial set with the seed):", flush=True)
                rows = closed_loop(peer, system, seeds)
                both = [r["J_rel_diff"] for r in rows if r["J_rel_diff"] is not None]
                if both:
                    print(f"  both regulated on {len(both)}/{len(rows)}; |J_peer/J_sol - 1| median "
                          f"{np.median(np.abs(both)):.1e}, max {np.max(np.abs(both)):.1e}; within 1%: "
                          f"{sum(abs(d) <= 0.01 for d in both)}/{len(both)}")
            result[name] = {"settings_changes": {k: v.as_dict() if hasattr(v, "as_dict") else v
                                                 for k, v in changes.items()},
                            "settings": rec.settings.as_dict(), "timing": _lists(out),
                            "agreement": _lists({k: v for k, v in agree.items() if k != "per_update"}),
                            "replay_checks": checks, "closed_loop": rows, "c_flags": flags,
                            "recorded": {"seed": rec.seed, "x0": rec.x0.tolist(), "samples": len(rec.x),
                                         "updates": len(rec.update_samples), "refits": len(rec.fits),
                                         "p_updates": len(rec.advances), "summary": rec.summary}}
    finally:
        limit.restore_original_limits()
        if a.build is None:
            shutil.rmtree(tmp, ignore_errors=True)
    if a.json:
        with open(a.json, "w") as fh:
            json.dump(result, fh, indent=1)
    return 0


def _lists(d):
    if isinstance(d, dict):
        return {k: _lists(v) for k, v in d.items()}
    if isinstance(d, np.ndarray):
        return d.tolist()
    return d


if __name__ == "__main__":
    sys.exit(main())
