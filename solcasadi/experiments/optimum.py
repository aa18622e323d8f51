"""The true-model optimum J*: direct multiple shooting with CasADi's Opti and IPOPT.

J* is the smallest cost any controller can reach from x₀ on the *true* plant
under the same rules as our runs:

* the same sample period h and the same RK4 plant step (one
  :class:`solcasadi.simulate.Plant` step per sample, so the plant map is the
  one the simulator integrates, not a finer or coarser one);
* a zero-order hold of ``hold`` samples: by default the system's
  ``control_every``, the period at which :class:`~solcasadi.SOLController`
  changes its input (``hold=1`` lets the input change every sample, as
  :class:`~solcasadi.lqr.LQRController` does; that J* is a lower bound for both);
* the same horizon T, discount γ, weights Q, R and reference, with the cost
  integrated exactly as the simulator does (RK4 of the augmented state, the
  discount evaluated at the RK4 stage times);
* the system's input bounds, if it has any.

The decision variables are the state at every hold boundary and the input
of every hold interval; the dynamics are equality constraints (multiple
shooting).  The problem is non-convex for nonlinear plants, so IPOPT returns
a local optimum; :func:`optimal_cost` solves from several warm starts (the LQR
trajectory by default, plus any trajectory passed, e.g. SOL's) and keeps the
best that IPOPT reports as solved.
"""

from __future__ import annotations

import os
import time
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from ..exceptions import ParameterError
from ..simulate import Trajectory, simulate
from ..systems import System, get_system

__all__ = ["OptimumResult", "optimal_cost", "shooting_problem"]


@dataclass
class OptimumResult:
    """J* and the optimal open-loop trajectory.

    Attributes
    ----------
    cost : float
        J* (the best successful local optimum; NaN if no solve succeeded).
    success : bool
        True if IPOPT reported success for the solve kept.
    status : str
        IPOPT's return status of that solve.
    iterations : int
    warm_start : str
        Name of the warm start that gave the kept optimum.
    trajectory : Trajectory
        The optimal x at every sample (each interval stepped from its shooting
        node), u per sample (held ``hold`` samples) and the running cost.
    hold : int
        Samples per input interval.
    h, duration : float
    attempts : dict
        Per warm start: cost, status and iterations.
    wall_time : float
    """

    cost: float
    success: bool
    status: str
    iterations: int
    warm_start: str
    trajectory: Trajectory | None
    hold: int
    h: float
    duration: float
    attempts: dict = field(default_factory=dict)
    wall_time: float = 0.0

    def as_dict(self) -> dict:
        """The scalar fields as a plain dict (for JSON)."""
        return {"cost": self.cost, "success": self.success, "status": self.status,
                "iterations": self.iterations, "warm_start": self.warm_start, "hold": self.hold,
                "h": self.h, "duration": self.duration, "attempts": self.attempts,
                "wall_time": self.wall_time}


def _interval_sx(plant, steps: int, name: str) -> ca.Function:
    """``steps`` plant RK4 steps with u held: (x, u, t, h) -> (x_next, dJ), expanded to SX (IPOPT's
    exact Hessian over thousands of intervals is much faster in SX than in MX)."""
    x, u = ca.MX.sym("x", plant.n), ca.MX.sym("u", plant.m)
    t, h = ca.MX.sym("t"), ca.MX.sym("h")
    xa, J = x, 0
    for i in range(steps):
        xa, dJ = plant.step(xa, u, t + i * h, h)
        J = J + dJ
    return ca.Function(name, [x, u, t, h], [xa, J], ["x", "u", "t", "h"], ["x_next", "dJ"]).expand()


#: Shooting intervals of at most this many CasADi instructions are compiled (:func:`_compile`); a
#: longer hold is split into shorter shooting intervals that share its input.  The cartpole's hold of
#: 2 samples (471) compiles in about 6 s and its swing-up's J* falls from 121 s to 28 s.  The double
#: pendulum's hold of 10 samples (5 660) took minutes to compile at -O1, intervals of 2 samples
#: (1 132) 50 s, of one sample (566) 27 s: its J* 38 s against 65 s uncompiled.
COMPILE_MAX_INSTRUCTIONS = 1000


def _compile(f: ca.Function) -> ca.Function:
    """``f`` (SX) compiled with its first and second derivatives by the system's C compiler
    (CasADi's JIT, ``-O1``); ``f`` itself if the compiler fails.

    IPOPT evaluates the intervals and their derivatives thousands of times an iteration; compiled,
    they run 4–6× faster than in CasADi's virtual machine.  Only the interval is compiled, not the
    whole NLP, whose code grows with the horizon.
    """
    import tempfile
    from ..fastcall import _compiler
    jit = {"jit": True, "compiler": "shell",     # its temporary files in the system's, not the working, folder
           "jit_options": {"compiler": _compiler(), "flags": ["-O1"], "verbose": False,
                           "directory": os.path.join(tempfile.gettempdir(), "")}}
    ins = f.sx_in()
    try:
        return ca.Function(f.name(), ins, f.call(ins), f.name_in(), f.name_out(),
                           {**jit, "der_options": {**jit, "der_options": dict(jit)}})
    except RuntimeError:
        return f


def _shooting_interval(plant, hold: int) -> tuple[int, ca.Function]:
    """(samples per shooting interval, its function): the whole hold, compiled if it is small
    enough (:data:`COMPILE_MAX_INSTRUCTIONS`) and there is a C compiler; else the hold's largest
    divisor that is, compiled; else the whole hold, uncompiled."""
    from ..fastcall import native_available
    f = _interval_sx(plant, hold, "shooting_interval")
    if not native_available():
        return hold, f
    if f.n_instructions() > COMPILE_MAX_INSTRUCTIONS:
        one = _interval_sx(plant, 1, "shooting_interval")
        fits = [d for d in range(1, hold)
                if hold % d == 0 and d * one.n_instructions() <= COMPILE_MAX_INSTRUCTIONS]
        if not fits:
            return hold, f
        hold = max(fits)
        f = one if hold == 1 else _interval_sx(plant, hold, "shooting_interval")
    return hold, _compile(f)


def shooting_problem(system: System, x0, duration: float, h: float, hold: int,
                     bounds: bool = True, tol: float = 1e-10, max_iter: int = 3000,
                     max_cpu_time: float | None = None):
    """The multiple-shooting NLP as a casadi.Opti, with its variables.

    The input is held ``hold`` samples; the shooting nodes are at the hold boundaries, or, when a
    hold is too long to compile (:data:`COMPILE_MAX_INSTRUCTIONS`), every ``node_steps`` samples
    inside it (the same NLP: the extra nodes are fixed by the dynamics).

    Returns
    -------
    opti : casadi.Opti
    X : MX, shape (n, number of shooting intervals + 1)
        States at the shooting nodes (the first at t = 0, the last at T).
    U : MX, shape (m, N)
        Inputs, one per hold.
    J : MX
        The cost.
    steps : list of int
        Samples per hold (``hold``, except a shorter last one when T/h is not a multiple of
        ``hold``).
    node_steps : list of int
        Samples per shooting interval.
    """
    plant = system.plant()
    n, m = plant.n, plant.m
    n_samples = int(round(duration / h))
    full, rem = divmod(n_samples, hold)
    steps = [hold] * full + ([rem] if rem else [])
    sub, F = _shooting_interval(plant, hold)
    per = hold // sub                       # shooting intervals per hold
    ns = full * per
    node_steps = [sub] * ns + ([rem] if rem else [])
    opti = ca.Opti()
    X = opti.variable(n, len(node_steps) + 1)
    U = opti.variable(m, len(steps))
    t_start = np.arange(ns) * sub * h
    Uk = U[:, np.repeat(np.arange(full), per).tolist()] if per > 1 else U[:, :full]
    Xn, dJ = F.map(ns)(X[:, :ns], Uk, ca.DM(t_start).T, h)
    J = ca.sum2(dJ)
    opti.subject_to(X[:, 1:ns + 1] == Xn)
    if rem:
        Fr = _interval_sx(plant, rem, "last_interval")
        xr, dJr = Fr(X[:, ns], U[:, full], full * hold * h, h)
        opti.subject_to(X[:, ns + 1] == xr)
        J = J + dJr
    opti.subject_to(X[:, 0] == np.asarray(x0, float))
    if bounds:
        for j in range(m):
            lo = -np.inf if system.u_min is None else float(np.asarray(system.u_min).reshape(-1)[j])
            hi = np.inf if system.u_max is None else float(np.asarray(system.u_max).reshape(-1)[j])
            if np.isfinite(lo):
                opti.subject_to(U[j, :] >= lo)
            if np.isfinite(hi):
                opti.subject_to(U[j, :] <= hi)
    opti.minimize(J)
    ipopt = {"print_level": 0, "tol": tol, "max_iter": int(max_iter)}
    if max_cpu_time is not None:
        ipopt["max_cpu_time"] = float(max_cpu_time)
    opti.solver("ipopt", _solver_options(), ipopt)
    return opti, X, U, J, steps, node_steps


def _solver_options() -> dict:
    """CasADi's options of the J* solver.

    ``detect_simple_bounds`` passes the input bounds to IPOPT as bounds of the variables, not as
    general constraints (the cartpole's swing-up from its seed-0 SOL trial: 156 iterations against
    826, the same J* to 10⁻¹³).  Without ``show_eval_warnings``: a trial step of IPOPT's line
    search on which the plant overflows is rejected and retried, not an error to print.
    """
    return {"print_time": False, "ipopt.sb": "yes", "detect_simple_bounds": True, "show_eval_warnings": False}


def _guess(traj: Trajectory, steps: list[int], node_steps: list[int], n: int, m: int):
    """Initial X (at the shooting nodes), U (per hold) from a sampled trajectory; padded with its last
    state and zero input if it stopped early."""
    nodes = np.concatenate([[0], np.cumsum(node_steps)])
    holds = np.concatenate([[0], np.cumsum(steps)])[:-1]
    xs = np.asarray(traj.x, float)
    us = np.asarray(traj.u, float).reshape(-1, m)
    X0 = np.array([xs[min(k, len(xs) - 1)] for k in nodes]).T
    U0 = np.array([us[k] if k < len(us) else np.zeros(m) for k in holds]).T
    bad = ~np.isfinite(X0)
    if bad.any():
        X0[bad] = 0.0
    return X0, np.nan_to_num(U0)


def _samples(system: System, X_nodes, u_int, steps, node_steps, h) -> Trajectory:
    """The optimum at every sample: each shooting interval stepped from its own node.

    (Replaying the inputs open loop from x0 alone would not do: on an unstable
    plant the solver's 1e-10 residuals grow by e^{λT}.)
    """
    plant = system.plant()
    u = np.repeat(np.atleast_2d(u_int).T, steps, axis=0)
    N = len(u)
    x = np.zeros((N + 1, plant.n)); J = np.zeros(N + 1)
    t = np.arange(N + 1) * h
    k = 0
    for i, s in enumerate(node_steps):
        xk = np.asarray(X_nodes[:, i], float)
        x[k] = xk
        for _ in range(s):
            xn, dJ = plant.step(xk, u[k], t[k], h)
            xk = xn.full().ravel()
            J[k + 1] = J[k] + float(dJ)
            x[k + 1] = xk       # overwritten by the next node at interval ends (equal up to the NLP residual)
            k += 1
    x[N] = X_nodes[:, -1]
    return Trajectory(t=t, x=x, u=u, J=J, stop="timeout", info={"open_loop_optimum": True})


_LIMITS = ("Maximum_Iterations_Exceeded", "Maximum_CpuTime_Exceeded", "Maximum_WallTime_Exceeded")


def _start_cost(traj: Trajectory, n_samples: int) -> float:
    """A warm start's own cost; a run that stopped early (left D) ranks last."""
    if len(traj.t) < n_samples + 1 or not np.isfinite(traj.J[-1]):
        return np.inf
    return float(traj.J[-1])


def optimal_cost(system: System | str, x0, duration: float | None = None, h: float | None = None,
                 hold: int | None = None, warm_starts: dict | None = None, lqr_warm_start: bool = True,
                 bounds: bool = True, tol: float = 1e-10, max_iter: int = 3000,
                 try_all: bool = False, max_cpu_time: float | None = None) -> OptimumResult:
    """J*, the optimal cost from x0 on the true plant, by direct multiple shooting (IPOPT).

    Parameters
    ----------
    system : System or str
    x0 : array_like, shape (n,)
    duration : float, optional
        Horizon T (default: the system's run length).
    h : float, optional
        Sample period (default: the system's).
    hold : int, optional
        Samples per zero-order-hold interval (default: the system's ``control_every``).
    warm_starts : dict of name -> Trajectory, optional
        Trajectories from x0 (e.g. the SOL run) to start IPOPT from.
    lqr_warm_start : bool
        Also start from the LQR closed loop on the true plant (default True).
    bounds : bool
        Impose the system's input bounds (default True).
    tol : float
        IPOPT's convergence tolerance.
    max_cpu_time : float, optional
        IPOPT's CPU-time limit per solve in seconds (a solve that hits it is
        reported with ``success=False``).
    try_all : bool
        Solve from every warm start and keep the best (default False: solve
        from the cheapest warm start first and stop at the first success, or
        at the first solve that hits the iteration or CPU-time limit).

    Returns
    -------
    OptimumResult
        The best local optimum over the warm starts that IPOPT solved; if none
        was solved, ``success`` is False and ``cost`` is the best cost found.
    """
    system = get_system(system) if isinstance(system, str) else system
    x0 = np.asarray(x0, float).reshape(-1)
    if x0.shape != (system.n,) or not np.all(np.isfinite(x0)):
        raise ParameterError(f"x0 for {system.name} must be {system.n} finite numbers, got {x0}")
    T = system.duration if duration is None else float(duration)
    h = system.settings.h if h is None else float(h)
    hold = system.settings.control_every if hold is None else int(hold)
    if not T > 0 or not h > 0 or hold < 1 or T < h * (1 - 1e-9):
        raise ParameterError(f"need duration >= h > 0 and hold >= 1, got duration={T}, h={h}, hold={hold}")
    t0 = time.perf_counter()
    starts = dict(warm_starts or {})
    if lqr_warm_start:
        starts.setdefault("LQR", simulate(system.plant(), system.lqr(), x0, T, h=h, domain=system.domain))
    if not starts:
        N = int(round(T / h))
        starts["rest"] = Trajectory(t=np.arange(N + 1) * h, x=np.tile(x0, (N + 1, 1)), u=np.zeros((N, system.m)),
                                    J=np.zeros(N + 1))
    opti, X, U, J, steps, node_steps = shooting_problem(system, x0, T, h, hold, bounds, tol, max_iter,
                                                        max_cpu_time)
    best = None
    attempts = {}
    order = sorted(starts, key=lambda k: _start_cost(starts[k], len(steps) and sum(steps)))
    for name in order:
        if best is not None and not try_all and (not best[0][0] or attempts[best[1]]["status"] in _LIMITS):
            break   # solved, or out of budget: another start would not fit in it either
        X0, U0 = _guess(starts[name], steps, node_steps, system.n, system.m)
        opti.set_initial(X, X0)
        opti.set_initial(U, U0)
        try:
            sol = opti.solve()
            cost, u, xs = float(sol.value(J)), sol.value(U), sol.value(X)
        except RuntimeError:
            d = opti.debug
            cost, u, xs = float(d.value(J)), d.value(U), d.value(X)
        st = opti.stats()
        ok = bool(st.get("success", False))
        attempts[name] = {"cost": cost, "status": st.get("return_status", "?"), "iterations": int(st.get("iter_count", -1)),
                          "success": ok}
        key = (not ok, cost if np.isfinite(cost) else np.inf)
        if best is None or key < best[0]:
            best = (key, name, np.reshape(u, (system.m, -1)), np.reshape(xs, (system.n, -1)))
    _, name, u, xs = best
    traj = _samples(system, xs, u, steps, node_steps, h)
    return OptimumResult(cost=attempts[name]["cost"], success=attempts[name]["success"],
                         status=attempts[name]["status"], iterations=attempts[name]["iterations"],
                         warm_start=name, trajectory=traj, hold=hold, h=h, duration=T, attempts=attempts,
                         wall_time=time.perf_counter() - t0)
