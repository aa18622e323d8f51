"""Suggested settings: working :class:`SOLSettings` derived from the problem, without hand tuning.

:func:`suggest_settings` reads what every user has (the bases, the cost Q and R,
the number of inputs, the sample period h) and, where the user has them, the
input bounds and a rough time scale of the plant, and sets the fields of the
online loop that otherwise need an expert: the exploration (amplitude and
duration), the samples before the first fit, the database size, the sparsity
threshold, the control rate and the P substeps.  Every rule is stated in the
docstring of :func:`suggest_settings`, with the measurement behind it; the
measurements are in docs/suggested_settings.md.
"""

from __future__ import annotations

import math

import numpy as np

from .exceptions import ParameterError
from .problem import SOLProblem
from .settings import RK4, Exploration, FifoDatabase, Identification, SOLSettings

__all__ = ["suggest_settings", "estimate_time_scale", "time_scale_of", "DEFAULT_TIME_SCALE"]

#: The plant time constant assumed when none is given (s): the four benchmarks'
#: open-loop time constants are 0.1–0.3 s (pendulum 1/3.95 s, cartpole √(L/g) = 0.29 s).
DEFAULT_TIME_SCALE = 0.25


def _positive(name, v):
    try:
        f = float(v)
    except (TypeError, ValueError):
        raise ParameterError(f"{name} must be a positive number, got {v!r}") from None
    if isinstance(v, bool) or not math.isfinite(f) or f <= 0:
        raise ParameterError(f"{name} must be a finite number > 0, got {v!r}")
    return f


def _bound(name, v, m, default):
    if v is None:
        return np.full(m, default)
    try:
        a = np.array(v, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise ParameterError(f"{name} must be {m} numbers, got {v!r}") from None
    if a.size == 1:
        a = np.full(m, a[0])
    if a.shape != (m,) or np.any(np.isnan(a)):
        raise ParameterError(f"{name} must be {m} numbers (±inf: unbounded), got {v!r}")
    return a


def estimate_time_scale(system) -> float:
    """A rough time constant τ of a :class:`~solcasadi.System`, in seconds, from its linearisation at x_ref.

    τ = 1/max(ω_A, ω_c), with A, B the Jacobians of the true plant at (x_ref, 0)
    (:func:`solcasadi.lqr.linearize`):

    - ω_A = max_i |λ_i(A)|, the fastest open-loop mode;
    - ω_c = |det(A − BK)|^{1/n}, the geometric mean of the pole magnitudes of the
      LQR closed loop for the system's Q, R and γ (K from :func:`solcasadi.lqr.lqr_gain`):
      how fast the input, at the price R puts on it, can move the state.  It covers
      integrator chains (ω_A = 0) and plants whose input is faster than their drift.

    A pair the LQR cannot stabilise contributes ω_A only.  Clipped to [10⁻⁶, 10⁴] s;
    :data:`DEFAULT_TIME_SCALE` when neither rate is positive.  The pendulum of the
    paper (modes +3.96 and −4.96/s; LQR poles 1.14 and 28.9/s) gets τ = 1/5.74 = 0.174 s.
    """
    from .lqr import linearize
    A, B = linearize(system.f(), system.x_ref)
    if not (np.all(np.isfinite(A)) and np.all(np.isfinite(B))):
        raise ParameterError(f"system {system.name!r}: its linearisation at x_ref is not finite; "
                             "give System(time_scale=...)")
    return time_scale_of(A, B, system.Q, system.R, system.gamma)


def time_scale_of(A, B, Q, R, gamma: float = 0.0) -> float:
    """τ = 1/max(ω_A, ω_c) of a linearisation (A, B) with cost Q, R (vector or matrix) and discount γ.

    The rule of :func:`estimate_time_scale`; a controller applies it to its identified
    model (``identified_time_scale`` of :meth:`SOLController.summary`).
    """
    from .lqr import lqr_gain
    A = np.atleast_2d(np.asarray(A, float))
    B = np.asarray(B, float).reshape(A.shape[0], -1)
    R = np.asarray(R, float)
    R = np.diag(np.atleast_1d(R)) if R.ndim < 2 else R
    if not (np.all(np.isfinite(A)) and np.all(np.isfinite(B))):
        return DEFAULT_TIME_SCALE
    w_open = float(np.abs(np.linalg.eigvals(A)).max(initial=0.0))
    try:
        K = lqr_gain(A, B, np.asarray(Q, float), R, gamma)
        poles = np.abs(np.linalg.eigvals(A - B @ K))
        w_loop = float(np.exp(np.mean(np.log(poles)))) if np.all(poles > 0) else 0.0
    except (ValueError, np.linalg.LinAlgError, ArithmeticError):      # not stabilisable
        w_loop = 0.0
    w = max(w_open, w_loop)
    if not (w > 1e-9 and math.isfinite(w)):
        return DEFAULT_TIME_SCALE
    return float(np.clip(1.0 / w, 1e-6, 1e4))


def explore_amplitude(problem: SOLProblem, u_min=None, u_max=None, initial_deviation=None) -> float:
    """The exploration peak (rule 1 of :func:`suggest_settings`): the smallest over the inputs."""
    m = problem.m
    lo = _bound("u_min", problem.u_min if u_min is None else u_min, m, -np.inf)
    hi = _bound("u_max", problem.u_max if u_max is None else u_max, m, np.inf)
    if np.any(lo >= hi):
        raise ParameterError(f"u_min must be below u_max, got u_min={lo}, u_max={hi}")
    c = float(np.trace(problem.Q))            # the cost rate of a unit deviation of every state
    if initial_deviation is not None:
        d = _bound("initial_deviation", initial_deviation, problem.n, 0.0)
        if not np.all(np.isfinite(d)):
            raise ParameterError(f"initial_deviation must be {problem.n} finite numbers, got {initial_deviation!r}")
        cd = float(d @ problem.Q @ d)         # the cost rate of a typical initial deviation
        if 0 < cd < c:
            c = cd
    amp = 0.5 * np.sqrt(c / problem.r)        # R_j (2a)² = c
    span = hi - lo
    bounded = np.isfinite(span)
    amp[bounded] = np.minimum(amp[bounded], 0.125 * span[bounded])
    return float(amp.min())


def suggest_settings(problem: SOLProblem, h: float, *, u_min=None, u_max=None,
                     time_scale: float | None = None, episodes: int = 1, initial_deviation=None,
                     **overrides) -> SOLSettings:
    """Settings of the online loop derived from the problem, the sample period and, if known, bounds and time scale.

    Parameters
    ----------
    problem : SOLProblem
        Bases, cost and reference (n, m, p, K, Q, R and the bounds are read from it).
    h : float
        Sample period of the loop in seconds (the plant is sampled and u held at this period).
    u_min, u_max : array_like, optional
        Input bounds; default the problem's own (±inf or None: unbounded).
    time_scale : float, optional
        A rough time constant τ of the plant in seconds: the time in which an
        open-loop deviation grows or decays by e, or in which the loop the cost
        asks for settles (:func:`estimate_time_scale` computes it from a
        linearisation; a :class:`~solcasadi.System` without ``time_scale`` does
        so itself).  Default :data:`DEFAULT_TIME_SCALE`.
    episodes : int, optional
        Number of episodes the user plans (default 1).
    initial_deviation : array_like, shape (n,), optional
        A typical initial deviation x₀ − x_ref per state (a System passes the RMS
        over its initial set); it sizes the exploration (rule 1).  Default: a
        unit deviation of every state.
    **overrides
        Any setting :meth:`SOLSettings.with_` takes (a loop field, a component, a dotted
        name such as ``"identification.ridge"``, or a flat name of 0.6), applied last.

    Returns
    -------
    SOLSettings

    Notes
    -----
    Every window is a multiple of τ, so a plant of milliseconds and one of minutes
    get the same loop in their own time (measurements: docs/suggested_settings.md).
    K = p(1 + m) is the number of regressor columns; s_i = 1/√Q_ii is the deviation
    of state i that costs as much as a unit of the cost.

    1. **Exploration amplitude**, per input j: a_j = ½ √(c / R_j), the input whose
       cost R_j (2a_j)² is c, the cost rate of the typical initial deviation d
       (c = dᵀQd, at most tr Q; tr Q without d); with bounds at most an eighth of
       the range u_max − u_min.  One peak serves every input: the smallest a_j.
       The exploration's cost then scales with the start's, as the LQR's does: the
       cart-pendulum's online cost fell from 7.7× to 4.1× the LQR's.
    2. **Exploration band**: [0.05, 1.25]/τ Hz (0.2–5 Hz at τ = 0.25 s), the top
       at most 1/(4h).
    3. **Samples before the first fit**: 2K to 4K and at least 20, but no more
       than the samples of τ/2 unless 2K needs more.  Until the first fit u is the
       exploration alone, and an unstable plant falls: the cart-pendulum
       regulated 17/20 with 50 samples, 20/20 with 2K = 28.
    4. **Exploration duration** max(4τ, twice the time to the first fit); with
       ``episodes > 1`` it restarts at every episode with a multisine of its own.
    5. **Control rate**: an update every round(τ/(25 h)) samples (at least 1).
    6. **Database**: a FIFO of max(20K, samples of 20τ, the first fit's) samples.
       A sample is admitted when its error exceeds 1 % of max(‖ẋ‖, 0.1‖s‖/τ)
       (``identification.admit_floor``): a plant at rest would otherwise fill the
       FIFO with samples near x_ref, where the bases are collinear, and the last
       refits would carry junk (the planar quadrotor's frozen policy failed on
       20/20 seeds with the absolute floor 10⁻³).
    7. **Regression**: λ = 0.05 · min(1, 0.25 s/τ) (the coefficients of ẋ scale
       as 1/τ; never raised above 0.05, since a coefficient such as ẋ₁ = 1·x₂ does
       not), midpoint-paired differences, ridge 10⁻⁴ on the unit-norm columns
       (the ball and beam regulated 15/20 without, 20/20 with).
    8. **P integration**: the P-ODE at 10× real time (P from P₀ = 0 must converge
       before an unstable plant drifts away: the cart-pendulum regulated 5/20 at
       1×, 15/20 at 10×), 2 RK4 substeps per update (more when the P-ODE's
       stiffness requires), and P held at P₀ until the first model (at 10× a P
       grown without a model met Lorenz's stiff first model and left D on 13/20
       seeds; with it 20/20).
    """
    if not isinstance(problem, SOLProblem):
        raise ParameterError(f"problem must be a SOLProblem, got {type(problem).__name__}")
    h = _positive("h", h)
    tau = DEFAULT_TIME_SCALE if time_scale is None else _positive("time_scale", time_scale)
    if isinstance(episodes, bool) or not isinstance(episodes, (int, np.integer)) or episodes < 1:
        raise ParameterError(f"episodes must be an integer >= 1, got {episodes!r}")
    amp = explore_amplitude(problem, u_min, u_max, initial_deviation)
    K = problem.K
    control_every = max(1, int(round(tau / 25.0 / h)))
    min_samples = int(max(2 * K, min(max(20, 4 * K), round(0.5 * tau / h))))
    explore_time = max(4.0 * tau, 2.0 * min_samples * h)
    capacity = int(max(20 * K, round(20.0 * tau / h), min_samples))
    f_max = min(1.25 / tau, 0.25 / h)
    f_min = min(0.05 / tau, f_max)
    q = np.diag(problem.Q)
    scale = float(np.linalg.norm(1.0 / np.sqrt(q[q > 0]))) if np.any(q > 0) else 1.0
    s = SOLSettings(h=h, control_every=control_every,
                    identification=Identification(threshold=0.05 * min(1.0, DEFAULT_TIME_SCALE / tau),
                                                  min_samples=min_samples, ridge=1e-4,
                                                  admit_floor=0.1 * scale / tau),
                    database=FifoDatabase(capacity=capacity),
                    exploration=Exploration(amplitude=amp, time=explore_time, every_episode=episodes > 1,
                                            f_min=f_min, f_max=f_max),
                    p_update=RK4(substeps=2, speed=10.0, hold_until_model=True))
    return s.with_(**overrides) if overrides else s
