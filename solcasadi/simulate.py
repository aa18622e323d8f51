"""The sampled closed loop: RK4 plant, zero-order hold, stop rules, trajectory and cost.

The plant is integrated by fixed-step RK4 over each sample period h with the
input held (the paper's Section 3).  The cost J = ∫ e^{−γt}(x̃'Qx̃ + u'Ru) dt is
integrated by the same RK4 as an extra state, so SOL and LQR are charged the
same way, exactly for the input actually applied.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from numbers import Integral, Real

import casadi as ca
import numpy as np

from .exceptions import ArgumentError, DimensionError, ParameterError
from .fastcall import FastFunction

__all__ = ["Plant", "Trajectory", "simulate", "regulation"]


class Plant:
    """A continuous-time plant ẋ = f(x, u) with the run's cost, integrated by RK4.

    Parameters
    ----------
    f : casadi.Function
        (x, u) -> ẋ.
    Q, R : ndarray
        Cost weights (R as an m×m matrix).
    gamma : float
        Discount rate.
    x_ref : ndarray
        Reference state.
    substeps : int
        RK4 steps per sample period.
    native : bool
        Compile the RK4 step to native code (see :mod:`solcasadi.fastcall`).
    """

    def __init__(self, f: ca.Function, Q, R, gamma=0.0, x_ref=None, substeps: int = 1,
                 native: bool = False):
        from .validate import matrix as _as_matrix, vector as _as_vector
        if not isinstance(f, ca.Function) or f.n_in() != 2 or f.n_out() < 1:
            raise ArgumentError(f"f must be a casadi.Function (x, u) -> xdot, got {f!r}")
        self.f = f
        self.n = f.size1_in(0)
        self.m = f.size1_in(1)
        n, m = self.n, self.m
        if f.size_out(0) != (n, 1):
            raise DimensionError(f"f must return xdot of shape ({n}, 1) for x of {n} entries, got {f.size_out(0)}")
        self.Q = _as_matrix("Q", Q, (n, n))
        if np.ndim(R) < 2:      # a scalar or the diagonal
            r = np.atleast_1d(np.asarray(R, float))
            if r.shape not in ((1,), (m,)):
                raise DimensionError(f"R must be a scalar, {m} diagonal entries or an ({m}, {m}) matrix, got shape {r.shape}")
            R = np.diag(np.broadcast_to(r, (m,)))
        self.R = _as_matrix("R", R, (m, m))
        if isinstance(gamma, bool) or not isinstance(gamma, Real) or not np.isfinite(gamma):
            raise ParameterError(f"gamma must be a finite number, got {gamma!r}")
        self.gamma = float(gamma)
        self.x_ref = np.zeros(n) if x_ref is None else _as_vector("x_ref", x_ref, n)
        if isinstance(substeps, bool) or not isinstance(substeps, Integral) or substeps < 1:
            raise ParameterError(f"substeps must be an int >= 1, got {substeps!r}")
        x, u = ca.SX.sym("x", n), ca.SX.sym("u", m)
        t, h = ca.SX.sym("t"), ca.SX.sym("h")

        def aug(xx, tt):
            ee = xx - self.x_ref
            return ca.vertcat(f(xx, u), ca.exp(-self.gamma * tt) * (ee.T @ self.Q @ ee + u.T @ self.R @ u))

        xa, ta, dt = x, t, h / substeps
        J = ca.SX(0)
        for _ in range(substeps):
            k1 = aug(xa, ta)
            k2 = aug(xa + dt / 2 * k1[:n], ta + dt / 2)
            k3 = aug(xa + dt / 2 * k2[:n], ta + dt / 2)
            k4 = aug(xa + dt * k3[:n], ta + dt)
            inc = dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
            xa = xa + inc[:n]
            J = J + inc[n]
            ta = ta + dt
        self.step = ca.Function("plant_rk4", [x, u, t, h], [xa, J], ["x", "u", "t", "h"], ["x_next", "dJ"])
        self._fast = FastFunction(self.step, native)
        self._fast_f = FastFunction(f)

    def advance(self, x, u, t: float, h: float) -> tuple[np.ndarray, float]:
        """One RK4 sample period with u held: (x_next, cost increment)."""
        xn, dJ = self._fast(x, u, t, h)
        return xn.ravel().copy(), float(dJ[0, 0])

    def xdot(self, x, u) -> np.ndarray:
        """ẋ = f(x, u)."""
        return self._fast_f(x, u)[0].ravel().copy()


@dataclass
class Trajectory:
    """The record of one closed-loop run.

    Attributes
    ----------
    t : ndarray, shape (N+1,)
    x : ndarray, shape (N+1, n)
    u : ndarray, shape (N, m)   (u[k] is held on [t_k, t_{k+1}))
    J : ndarray, shape (N+1,)   running cost
    V : ndarray, shape (N+1,) or None
    P : ndarray, shape (N+1, p, p) or None
    pred_error : ndarray, shape (N+1,) or None   ‖ẋ − ΞΘ‖ of each sample
    stop : str   'timeout', 'domain' (left D) or 'diverged'
    exploring : ndarray of bool, shape (N,), or None
        Whether u[k] carried exploration (recorded from a SOLController).
    info : dict
        Extras: ``x_measured`` (with noise), ``events`` (plant switches),
        ``state_labels``/``input_labels`` (axis labels, set by the runners).
    """

    t: np.ndarray
    x: np.ndarray
    u: np.ndarray
    J: np.ndarray
    V: np.ndarray | None = None
    P: np.ndarray | None = None
    pred_error: np.ndarray | None = None
    stop: str = "timeout"
    info: dict = field(default_factory=dict)
    exploring: np.ndarray | None = None

    @property
    def cost(self) -> float:
        """J on the run."""
        return float(self.J[-1])

    @property
    def duration(self) -> float:
        return float(self.t[-1])


def regulation(traj: Trajectory, x_ref, tol: float, hold: float = 1.0) -> tuple[bool, float | None]:
    """(regulated, time_to_regulate), as defined in docs/contract.md.

    Regulated: the run did not leave D, and ‖x − x_ref‖ < tol from some time on
    until the end, for at least ``hold`` seconds. time_to_regulate: the first
    time it enters for good (None if it never does).
    """
    if isinstance(tol, bool) or not isinstance(tol, Real) or not tol > 0 or not np.isfinite(tol):
        raise ParameterError(f"tol must be a finite number > 0, got {tol!r}")
    if isinstance(hold, bool) or not isinstance(hold, Real) or not hold >= 0 or not np.isfinite(hold):
        raise ParameterError(f"hold must be a finite number >= 0, got {hold!r}")
    err = np.linalg.norm(traj.x - np.asarray(x_ref).reshape(1, -1), axis=1)
    inside = err < tol
    if not inside[-1]:
        return False, None
    out = np.flatnonzero(~inside)
    k = 0 if out.size == 0 else out[-1] + 1
    t_in = float(traj.t[k])
    ok = traj.stop == "timeout" and traj.t[-1] - t_in >= hold - 1e-9
    return bool(ok), t_in


def _bound(name, value, n):
    a = np.broadcast_to(np.asarray(value, dtype=float), (n,)) if np.ndim(value) == 0 else np.asarray(value, float)
    if a.shape not in ((n,), (n, 1)):
        raise DimensionError(f"{name} must have {n} entries, got shape {a.shape}")
    return a.reshape(n)


def simulate(plant: Plant, controller, x0, duration: float, h: float | None = None,
             domain: tuple[np.ndarray, np.ndarray] | None = None, exact_derivative: bool = False,
             record: bool = True, progress=None, noise=None, noise_seed: int = 0,
             events=None) -> Trajectory:
    """Run ``controller`` on ``plant`` from x0 for ``duration`` seconds, sampled every h.

    Parameters
    ----------
    controller : object with ``step(x[, xdot]) -> u``
        Called once per sample; its u is held (ZOH) until the next sample.
    h : float, optional
        Sample period.  Default: the controller's ``settings.h`` if it has
        one, else 5 ms.  A controller with ``settings.h`` must be sampled at
        that period (its derivative estimates and its P-ODE assume it), so a
        different ``h`` is refused.
    domain : (lower, upper), optional
        The box D; the run stops when x leaves it.
    exact_derivative : bool
        Pass the true ẋ (under the previous input) to ``controller.step``.
    record : bool
        Record P, V and prediction errors when the controller has them.
    progress : callable, optional
        Called with the number of samples done (for progress bars).
    noise : float or array_like, shape (n,), optional
        Standard deviation of white Gaussian measurement noise per state (in
        the state's units; see :func:`solcasadi.robustness.state_scale` for the
        per-system scale).  The controller gets x + noise; the plant, the
        cost, the domain check and the recorded ``x`` use the true state (the
        measured states are in ``info['x_measured']``).
    noise_seed : int
        Seed of the noise.
    events : sequence of (t, Plant), optional
        Plant switches (faults): from the first sample at or after t the plant
        is the given one (same n, m).  Recorded in ``info['events']``.
    """
    if not isinstance(plant, Plant):
        raise ArgumentError(f"plant must be a solcasadi Plant, got {type(plant).__name__}")
    if not callable(getattr(controller, "step", None)):
        raise ArgumentError(f"controller must have a step(x) method, got {type(controller).__name__}")
    h_ctrl = getattr(getattr(controller, "settings", None), "h", None)
    if h is None:
        h = 0.005 if h_ctrl is None else h_ctrl
    if isinstance(h, bool) or not isinstance(h, Real) or not h > 0 or not np.isfinite(h):
        raise ParameterError(f"h (sample period) must be a finite number > 0, got {h!r}")
    if h_ctrl is not None and not np.isclose(h, h_ctrl, rtol=1e-9, atol=0.0):
        raise ParameterError(f"h={h} (the loop's sample period) differs from the controller's settings.h={h_ctrl}; "
                             f"its derivative estimates and P-ODE assume settings.h, so the model would come out "
                             f"scaled by {h_ctrl / h:.3g}: sample at h={h_ctrl} or build the controller with "
                             f"SOLSettings(h={h})")
    n, m = plant.n, plant.m
    x = np.asarray(x0, dtype=float).reshape(-1)
    if x.shape != (n,):
        raise DimensionError(f"x0 must have {n} entries, got {x.shape}")
    if not np.isfinite(x).all():
        raise ParameterError(f"x0 must be finite, got {x}")
    if isinstance(duration, bool) or not isinstance(duration, Real) or not duration > 0 or not np.isfinite(duration):
        raise ParameterError(f"duration must be a finite number > 0, got {duration!r}")
    if domain is not None:
        try:
            domain = (_bound("domain lower bound", domain[0], n), _bound("domain upper bound", domain[1], n))
        except (TypeError, IndexError, KeyError):
            raise ArgumentError(f"domain must be a (lower, upper) pair of {n}-vectors, got {domain!r}") from None
    N = int(round(duration / h))
    ts = np.arange(N + 1) * h
    X = np.zeros((N + 1, n)); U = np.zeros((N, m)); J = np.zeros(N + 1)
    sigma = None
    if noise is not None:
        sigma = np.broadcast_to(np.asarray(noise, dtype=float), (n,)).copy() if np.ndim(noise) == 0 \
            else np.asarray(noise, dtype=float).reshape(-1)
        if sigma.shape != (n,):
            raise DimensionError(f"noise must be a number or {n} standard deviations, got shape {sigma.shape}")
        if not np.all(np.isfinite(sigma)) or np.any(sigma < 0):
            raise ParameterError(f"noise standard deviations must be finite and >= 0, got {sigma}")
    rng = np.random.default_rng(noise_seed)
    switches = []
    for ev in events or ():
        try:
            t_ev, new_plant = ev
        except (TypeError, ValueError):
            raise ParameterError(f"events must be (time, Plant) pairs, got {ev!r}") from None
        if not isinstance(new_plant, Plant) or (new_plant.n, new_plant.m) != (n, m):
            raise ParameterError(f"event plant must be a Plant with n={n}, m={m}, got {new_plant!r}")
        if not np.isfinite(t_ev):
            raise ParameterError(f"event time must be finite, got {t_ev!r}")
        switches.append((float(t_ev), new_plant))
    switches.sort(key=lambda e: e[0])
    Xm = np.zeros((N + 1, n)) if sigma is not None else None
    has_P = record and hasattr(controller, "P")
    Ps = np.zeros((N + 1,) + np.shape(controller.P)) if has_P else None
    Vs = np.zeros(N + 1) if has_P else None
    E = np.full(N + 1, np.nan) if has_P else None
    has_explore = hasattr(controller, "exploring")
    Ex = np.zeros(N, dtype=bool) if has_explore else None
    X[0] = x
    u_prev = np.zeros(m)
    stop, k_end = "timeout", N
    done_events = []
    for k in range(N):
        while switches and ts[k] >= switches[0][0] - 1e-12:
            t_ev, plant = switches.pop(0)
            done_events.append((float(ts[k]), t_ev))
        xd = plant.xdot(x, u_prev) if exact_derivative else None
        xm = x
        if sigma is not None:
            xm = x + sigma * rng.standard_normal(n)
            Xm[k] = xm
        u = controller.step(xm, xd) if exact_derivative else controller.step(xm)
        u = np.asarray(u, float).reshape(m)
        U[k] = u
        if has_explore:
            Ex[k] = controller.exploring
        if has_P:
            Ps[k], Vs[k], E[k] = controller.P, controller.V, controller.last_error
        x, dJ = plant.advance(x, u, ts[k], h)
        J[k + 1] = J[k] + dJ
        X[k + 1] = x
        u_prev = u
        if progress is not None:
            progress(k + 1)
        if not np.isfinite(x).all():
            stop, k_end = "diverged", k + 1
            break
        if domain is not None and ((x < domain[0]).any() or (x > domain[1]).any()):
            stop, k_end = "domain", k + 1
            break
    if has_P:
        Ps[k_end], Vs[k_end], E[k_end] = controller.P, controller.V, controller.last_error
    sl = slice(0, k_end + 1)
    info = {}
    if sigma is not None:
        Xm[k_end] = X[k_end] + sigma * rng.standard_normal(n)
        info["x_measured"] = Xm[sl]
    if events:
        info["events"] = done_events
    return Trajectory(t=ts[sl], x=X[sl], u=U[:k_end], J=J[sl],
                      V=Vs[sl] if has_P else None, P=Ps[sl] if has_P else None,
                      pred_error=E[sl] if has_P else None, stop=stop, info=info,
                      exploring=Ex[:k_end] if has_explore else None)
