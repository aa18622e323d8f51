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

__all__ = ["suggest_settings", "estimate_time_scale", "DEFAULT_TIME_SCALE"]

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

    With A the Jacobian of the true plant at (x_ref, 0) (:func:`solcasadi.lqr.linearize`),
    τ = 1/ρ with ρ the largest modulus of A's eigenvalues (the fastest open-loop mode),
    clipped to [10⁻⁴, 10⁴] s; :data:`DEFAULT_TIME_SCALE` when no mode moves (A nilpotent).
    """
    from .lqr import linearize
    A, _ = linearize(system.f(), system.x_ref)
    rho = float(np.abs(np.linalg.eigvals(A)).max(initial=0.0))
    if not np.isfinite(rho):
        raise ParameterError(f"system {system.name!r}: its linearisation at x_ref is not finite; "
                             "give System(time_scale=...)")
    if rho < 1e-9:
        return DEFAULT_TIME_SCALE
    return float(np.clip(1.0 / rho, 1e-4, 1e4))


def explore_amplitude(problem: SOLProblem, u_min=None, u_max=None) -> float:
    """The exploration peak (rule 1 of :func:`suggest_settings`): the smallest over the inputs."""
    m = problem.m
    lo = _bound("u_min", problem.u_min if u_min is None else u_min, m, -np.inf)
    hi = _bound("u_max", problem.u_max if u_max is None else u_max, m, np.inf)
    if np.any(lo >= hi):
        raise ParameterError(f"u_min must be below u_max, got u_min={lo}, u_max={hi}")
    amp = 0.5 * np.sqrt(np.trace(problem.Q) / problem.r)    # R_j (2a)² = tr Q: the cost of a unit state
    span = hi - lo
    bounded = np.isfinite(span)
    amp[bounded] = np.minimum(amp[bounded], 0.125 * span[bounded])
    return float(amp.min())


def suggest_settings(problem: SOLProblem, h: float, *, u_min=None, u_max=None,
                     time_scale: float | None = None, episodes: int = 1, **overrides) -> SOLSettings:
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
        open-loop deviation grows or decays by e (1/|λ| of its fastest mode, or
        √(L/g) for a pendulum of length L).  Default :data:`DEFAULT_TIME_SCALE`.
    episodes : int, optional
        Number of episodes the user plans (default 1).
    **overrides
        Any setting :meth:`SOLSettings.with_` takes (a loop field, a component, a dotted
        name such as ``"identification.ridge"``, or a flat name of 0.6), applied last.

    Returns
    -------
    SOLSettings

    Notes
    -----
    The rules (measurements: docs/suggested_settings.md; tuned on seeds
    100–119 of six plants of examples/systems, reported on seeds 0–19):

    1. **Exploration amplitude**, per input j: a_j = ½ √(tr Q / R_j), the
       input whose cost R_j (2a_j)² equals the cost of a unit deviation of
       every state; with bounds, at most an eighth of the range u_max − u_min
       (a quarter of the half-range, the rest is left to the law).  One peak
       serves every input (:class:`SOLSettings` holds a scalar): the smallest
       a_j.  Measured (with rules 6 and 7): with √(tr Q / R_j) and a quarter
       of the range the planar quadrotor left D on 6/20 seeds, halved on 0/20;
       the ball and beam cost 4.9× the LQR, halved 2.1×.
    2. **Samples before the first fit**: 2 K to 4 K (K = p(1+m) regressor
       columns) and at least 20, but no more than the samples of τ/2 unless
       2 K needs more.  Until the first fit u is the exploration alone, and an
       unstable plant drifts: the cart-pendulum (τ = 0.17 s) regulated 17/20
       with 50 samples (0.25 s), 20/20 with 2 K = 28 (and its cost fell from
       50× to 10× the LQR's).
    3. **Exploration duration** 4τ (1 s at the default τ), and at least twice
       the time to the first fit; with ``episodes > 1`` it restarts at every
       episode with a multisine of its own (``exploration.every_episode``).
    4. **Control rate**: an update every ``control_every`` = round(τ/(25 h))
       samples (at least 1), i.e. 100 Hz at the default τ (the rate of all
       four benchmarks).
    5. **Database size**: the larger of 20 K and the samples of 20τ (5 s at the
       default τ), and at least the samples before the first fit.
    6. **Regression**: λ = 0.05 (three of the four benchmarks), midpoint-paired
       differences, ridge 10⁻⁴ on the unit-norm columns (bases such as x and
       sin x, 1 and cos x are nearly collinear near x_ref; the ball and beam
       regulated 15/20 without, 20/20 with).
    7. **P integration**: P-ODE at 10× real time (``p_update.speed``; P from P₀ = 0
       must converge before an unstable plant drifts away: the cart-pendulum
       regulated 5/20 at 1×, 15/20 at 10×; the Van der Pol oscillator, in
       runs of 10 s, 8/20 and 14/20), 2 RK4 substeps per update (the controller raises them itself
       when the stiffness bound of the P-ODE requires it), and P held at P₀ until the
       first model (``p_update.hold_until_model``: at 10× a P grown without a model met Lorenz's
       stiff first model with inputs of 10⁴–10⁵ and left D on 13/20 seeds; with it 20/20;
       the pendulum 50/50 and the six zoo plants as without it).
    """
    if not isinstance(problem, SOLProblem):
        raise ParameterError(f"problem must be a SOLProblem, got {type(problem).__name__}")
    h = _positive("h", h)
    tau = DEFAULT_TIME_SCALE if time_scale is None else _positive("time_scale", time_scale)
    if isinstance(episodes, bool) or not isinstance(episodes, (int, np.integer)) or episodes < 1:
        raise ParameterError(f"episodes must be an integer >= 1, got {episodes!r}")
    amp = explore_amplitude(problem, u_min, u_max)
    K = problem.K
    control_every = max(1, int(round(tau / 25.0 / h)))
    min_samples = int(max(2 * K, min(max(20, 4 * K), round(0.5 * tau / h))))
    explore_time = max(4.0 * tau, 2.0 * min_samples * h)
    capacity = int(max(20 * K, round(20.0 * tau / h), min_samples))
    s = SOLSettings(h=h, control_every=control_every,
                    identification=Identification(threshold=0.05, min_samples=min_samples, ridge=1e-4),
                    database=FifoDatabase(capacity=capacity),
                    exploration=Exploration(amplitude=amp, time=explore_time, every_episode=episodes > 1),
                    p_update=RK4(substeps=2, speed=10.0, hold_until_model=True))
    return s.with_(**overrides) if overrides else s
