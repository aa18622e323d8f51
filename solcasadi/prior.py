"""A nominal model as prior knowledge: its projection onto the model class, and wrong priors for benchmarks.

A user's rough model ``prior(x, u) -> ẋ`` (CasADi, the signature of
``System.dynamics``) is projected onto the model class ẋ = ΞΘ(x̃, u),
x̃ = x − x_ref, by least squares on samples of a box of states and of the
input range (:func:`project_prior`).  The projection keeps the prior's value
and first derivatives at (x_ref, u = 0) wherever Φ can hold them, so the local
model the regulation ends in is the prior's own linearisation, and fits the
rest over the box.  Its coefficients Ξ₀ are the controller's model from the
first sample, and the identification's fits are drawn towards them
(:meth:`solcasadi.identify.OnlineIdentifier.fit`).

:func:`scaled_prior` draws the benchmarks' wrong priors: the same physics with
every physical parameter scaled by its own seeded factor.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from .exceptions import ArgumentError, DimensionError, ParameterError
from .fastcall import FastFunction

__all__ = ["ProjectedPrior", "project_prior", "as_projection", "prior_function", "prior_box", "scaled_parameters",
           "scaled_prior", "PRIOR_STREAM", "PRIOR_WEIGHT"]

#: State samples of a projection per regressor column (each state is taken with two inputs) ...
SAMPLES_PER_COLUMN = 50
#: ... and at least this many.
MIN_SAMPLES = 500
#: The second entry of the seed sequence ``[seed, PRIOR_STREAM]`` that draws a benchmark's wrong
#: prior: the prior and the x₀ drawn with ``seed`` alone are independent draws of one seed.
PRIOR_STREAM = 1
#: N₀, the most samples a prior counts as in a fit (:meth:`solcasadi.identify.OnlineIdentifier.weight_of_prior`).
PRIOR_WEIGHT = 100.0
#: How far :func:`prior_box` widens the initial set towards D's bounds.
BOX_WIDEN = 0.25
#: Draws of ``System.sample_x0`` that :func:`prior_box` covers besides the initial box.
BOX_DRAWS = 32


@dataclass(frozen=True)
class ProjectedPrior:
    """A prior model projected onto the model class ẋ = ΞΘ(x̃, u).

    Attributes
    ----------
    Xi : ndarray, shape (n, K)
        Ξ₀ = [W₀, W₀₁, ..., W₀ₘ], the projection's coefficients (0 outside the model class).
    residual : float
        ‖Y − Ξ₀Θ‖_F / ‖Y‖_F over the samples, Y the prior's ẋ: the share of the
        prior the bases do not hold (0 when the prior lies in their span).
    row_residuals : ndarray, shape (n,)
        The same per state (0 for a state whose ẋ is 0 on every sample).
    gram : ndarray, shape (K, K)
        Ĝ₀, the mean ΘΘᵀ over the samples (0 outside the model class): the
        normal equations of one sample of the prior, which the identification
        adds with its weight (:meth:`solcasadi.identify.OnlineIdentifier.fit`).
    low, high : ndarray, shape (n,)
        The box of states sampled (absolute x).
    samples : int
        State samples used.
    weight : float
        N₀, the most samples the prior counts as in a fit (default
        :data:`PRIOR_WEIGHT`; :meth:`solcasadi.identify.OnlineIdentifier.weight_of_prior`).
    """

    Xi: np.ndarray
    residual: float
    row_residuals: np.ndarray
    gram: np.ndarray
    low: np.ndarray
    high: np.ndarray
    samples: int
    weight: float = PRIOR_WEIGHT

    @property
    def gram_xi(self) -> np.ndarray:
        """Ĝ₀Ξ₀ᵀ, shape (K, n): the ΘᵀẊ of one sample of the prior, beside :attr:`gram` in a fit."""
        return self.gram @ self.Xi.T

    def report(self) -> str:
        """One line: the relative residual overall and per state."""
        rows = ", ".join(f"{r:.3g}" for r in self.row_residuals)
        return f"prior projected onto Φ: relative residual {self.residual:.3g} (per state {rows})"

    def summary(self) -> dict:
        """The JSON fields of a run's report: ``prior_residual`` and ``prior_row_residuals``."""
        return {"prior_residual": float(self.residual),
                "prior_row_residuals": [float(r) for r in self.row_residuals]}


def prior_function(problem, prior) -> ca.Function:
    """The prior in the controller's coordinates, ``(x̃, u) -> prior(x̃ + x_ref, u)``, as a casadi.Function."""
    if not callable(prior):
        raise ArgumentError(f"prior must be a callable prior(x, u) -> xdot, got {type(prior).__name__}")
    n, m = problem.n, problem.m
    x, u = ca.SX.sym("x", n), ca.SX.sym("u", m)
    try:
        y = ca.SX(prior(x + ca.DM(problem.x_ref), u))
    except Exception as e:          # a prior written for other shapes or types: say so, with its message
        raise ParameterError(f"prior(x, u) failed on CasADi symbols x ({n}×1), u ({m}×1): {e}") from e
    if y.shape != (n, 1):
        raise DimensionError(f"prior(x, u) must return {n} entries (a column), got shape {y.shape}")
    return ca.Function("prior", [x, u], [y], ["x", "u"], ["xdot"])


def _input_box(problem):
    """Centre and half-width of each input's sampling range: its bounds, or [−1, 1] where unbounded."""
    fin = np.isfinite(problem.u_min) & np.isfinite(problem.u_max)
    lo, hi = np.where(fin, problem.u_min, -1.0), np.where(fin, problem.u_max, 1.0)
    return 0.5 * (lo + hi), 0.5 * (hi - lo)


#: Samples per call of a mapped function in :func:`_on_samples`.
_CHUNK = 1024


def _on_samples(f: ca.Function, X: np.ndarray, U: np.ndarray) -> np.ndarray:
    """f(x, u) on the rows of X and U, one row of the result per sample.

    In chunks of a mapped function through bound numpy buffers: a map over all samples
    takes time to build in proportion to its length, and a DM of them converts to numpy
    element by element; each sample's value is the same either way."""
    n = len(X)
    c = min(_CHUNK, n)
    F = FastFunction(f.map(c))
    out = np.empty((n, f.size1_out(0)))
    for a in range(0, n, c):
        b = min(a + c, n)
        xs, us = X[a:b], U[a:b]
        if b - a < c:                                # the last chunk, padded with its first sample
            xs = np.vstack([xs, np.repeat(xs[:1], c - (b - a), axis=0)])
            us = np.vstack([us, np.repeat(us[:1], c - (b - a), axis=0)])
        out[a:b] = F(xs.T, us.T)[0].T[:b - a]
    return out


def project_prior(problem, prior, low, high, columns=None, samples: int | None = None,
                  seed: int = 0, weight: float = PRIOR_WEIGHT) -> ProjectedPrior:
    """Least-squares projection of ``prior`` onto ẋ = ΞΘ(x̃, u), exact at the reference to first order.

    States are drawn uniformly in the box [``low``, ``high``]; each state is paired
    with two inputs c ± r·v, v uniform in [0, 1]ᵐ, c and r the centre and
    half-width of the input bounds ([−1, 1] where unbounded).  The antithetic pair
    makes the drift and input-gain blocks of the fit uncoupled for a control-affine
    prior and c = 0.  Among the least-squares fits over the samples, the one is
    taken that matches the prior's value f̃(0, 0) and Jacobians ∂f̃/∂x̃, ∂f̃/∂u at
    (x̃, u) = (0, 0) (in the least-squares sense where Φ cannot match them): the
    local model at x_ref is the prior's linearisation, not a secant of it over
    the box.  Solved in unit-norm columns, the constraint by its SVD and the rest
    by least squares in its null space.

    Parameters
    ----------
    problem : SOLProblem
    prior : callable
        ``prior(x, u) -> ẋ`` in CasADi, x absolute (like ``System.dynamics``).
    low, high : array_like, shape (n,)
        The box of states sampled (absolute x).
    columns : ndarray of bool, shape (K,), optional
        The columns of Θ the projection may use (the identification's model
        class); the others are 0 in Ξ₀.  Default: all.
    samples : int, optional
        State samples (default max(500, 50·K)).
    seed : int
        Seed of the sample draw (fixed, so the projection is reproducible).
    weight : float
        N₀, the most samples the prior counts as in a fit (> 0; default :data:`PRIOR_WEIGHT`).

    Returns
    -------
    ProjectedPrior
    """
    n, m, K = problem.n, problem.m, problem.K
    lo, hi = (np.asarray(b, dtype=float).reshape(-1) for b in (low, high))
    if lo.shape != (n,) or hi.shape != (n,):
        raise DimensionError(f"the prior's box needs {n} lower and {n} upper bounds, got shapes {lo.shape}, {hi.shape}")
    if not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi)) and np.all(lo <= hi)):
        raise ParameterError(f"the prior's box must be finite with low <= high, got low={lo}, high={hi}")
    cols = np.ones(K, dtype=bool) if columns is None else np.asarray(columns, dtype=bool)
    if cols.shape != (K,):
        raise DimensionError(f"columns must be a boolean mask of length K={K}, got shape {cols.shape}")
    if not (np.isfinite(weight) and weight > 0):
        raise ParameterError(f"weight must be a finite number > 0 (samples), got {weight!r}")
    N = max(MIN_SAMPLES, SAMPLES_PER_COLUMN * K) if samples is None else int(samples)
    if N < 2:
        raise ParameterError(f"samples must be >= 2, got {samples!r}")
    f = prior_function(problem, prior)
    rng = np.random.default_rng(seed)
    X = rng.uniform(lo - problem.x_ref, hi - problem.x_ref, (N, n))
    c, r = _input_box(problem)
    V = rng.uniform(0.0, 1.0, (N, m))
    Xs, Us = np.vstack([X, X]), np.vstack([c + r * V, c - r * V])
    T = _on_samples(problem.theta, Xs, Us)                                         # 2N × K
    Y = _on_samples(f, Xs, Us)                                                     # 2N × n
    ok = np.all(np.isfinite(T), axis=1) & np.all(np.isfinite(Y), axis=1)
    if ok.sum() < 2:
        raise ParameterError("the prior (or Θ) is not finite on the samples of its box; give a box where it is")
    T, Y = T[ok], Y[ok]
    # the value and Jacobian of Θ and of the prior at (0, 0): the rows of the constraint
    xs, us = ca.SX.sym("x", n), ca.SX.sym("u", m)
    z = ca.vertcat(xs, us)
    th, fy = problem.theta(xs, us), f(xs, us)
    C = np.asarray(ca.Function("c", [xs, us], [ca.horzcat(th, ca.jacobian(th, z))])(np.zeros(n), np.zeros(m)),
                   dtype=float).T                                                  # (1+n+m) × K
    D = np.asarray(ca.Function("d", [xs, us], [ca.horzcat(fy, ca.jacobian(fy, z))])(np.zeros(n), np.zeros(m)),
                   dtype=float).T                                                  # (1+n+m) × n
    if not (np.all(np.isfinite(C)) and np.all(np.isfinite(D))):
        raise ParameterError("the prior or Θ is not differentiable at the reference (a non-finite Jacobian there)")
    idx = np.flatnonzero(cols)
    d = np.linalg.norm(T[:, idx], axis=0)
    live = d > 1e-12 * max(1.0, d.max(initial=0.0))
    idx, d = idx[live], d[live]
    As, Cs = T[:, idx] / d, C[:, idx] / d
    U, S, Vt = np.linalg.svd(Cs, full_matrices=True)
    rank = int(np.sum(S > 1e-10 * max(S.max(initial=0.0), 1e-300)))
    null = Vt[rank:].T
    xi_c = Vt[:rank].T @ ((U[:, :rank] / S[:rank]).T @ D)                        # the constraint's part
    zc = np.linalg.lstsq(As @ null, Y - As @ xi_c, rcond=None)[0]                  # the box's, in its null space
    Xi = np.zeros((n, K))
    Xi[:, idx] = ((xi_c + null @ zc) / d[:, None]).T
    R = Y - T @ Xi.T
    ny = np.linalg.norm(Y, axis=0)
    rows = np.where(ny > 0, np.linalg.norm(R, axis=0) / np.where(ny > 0, ny, 1.0), 0.0)
    total = float(np.linalg.norm(R) / np.linalg.norm(Y)) if np.linalg.norm(Y) > 0 else 0.0
    gram = np.zeros((K, K))
    A = T[:, idx]
    gram[np.ix_(idx, idx)] = A.T @ A / len(A)
    return ProjectedPrior(Xi, total, rows, gram, lo, hi, N, float(weight))


def as_projection(problem, prior, box=None, columns=None) -> ProjectedPrior | None:
    """``prior`` as a :class:`ProjectedPrior`: a projection as given, a callable projected over ``box``.

    ``box`` is (low, high) in absolute x (default x_ref ± 1); ``columns`` the model
    class (:func:`project_prior`).  None stays None (no prior).
    """
    if prior is None or isinstance(prior, ProjectedPrior):
        if prior is not None and (prior.Xi.shape != (problem.n, problem.K) or prior.gram.shape != (problem.K,) * 2):
            raise DimensionError(f"prior: a projection for n={problem.n}, K={problem.K} needs Xi of shape "
                                 f"({problem.n}, {problem.K}) and gram ({problem.K}, {problem.K}), got "
                                 f"{prior.Xi.shape} and {prior.gram.shape}")
        return prior
    xr = np.asarray(problem.x_ref, dtype=float)
    low, high = (xr - 1.0, xr + 1.0) if box is None else box
    return project_prior(problem, prior, low, high, columns)


def prior_box(system, widen: float | None = None) -> tuple[np.ndarray, np.ndarray]:
    """The box a system's prior is projected over: the initial set and x_ref, widened towards D.

    Per state, the smallest interval holding x_ref, the initial box and the x₀
    the system draws for seeds 0..31 (``sample_x0``, which may reach beyond the
    box, e.g. the cartpole's mirrored starts), widened on each side by ``widen``
    (default 0.25) times the distance from x_ref to D's bound on that side, and
    cut to D.
    """
    widen = BOX_WIDEN if widen is None else float(widen)
    xr = np.asarray(system.x_ref, dtype=float)
    dlo, dhi = (np.asarray(b, dtype=float) for b in system.domain)
    X = np.array([system.initial_low, system.initial_high, xr]
                 + [system.sample_x0(k) for k in range(BOX_DRAWS)], dtype=float)
    lo = X.min(axis=0) - widen * (xr - dlo)
    hi = X.max(axis=0) + widen * (dhi - xr)
    lo = np.maximum(lo, np.minimum(dlo, xr))
    hi = np.minimum(hi, np.maximum(dhi, xr))
    return lo, hi


def scaled_parameters(parameters: dict, seed: int, spread: float) -> dict:
    """``parameters`` with each value times its own factor, uniform in [1 − spread, 1 + spread].

    The factors are drawn with ``numpy.random.default_rng([seed, PRIOR_STREAM])``
    in the dict's order: one seed gives one wrong prior, independent of the x₀
    the same seed draws.
    """
    if not (0 <= spread < 1):
        raise ParameterError(f"spread must be in [0, 1), got {spread!r}")
    rng = np.random.default_rng([int(seed), PRIOR_STREAM])
    factors = rng.uniform(1.0 - spread, 1.0 + spread, len(parameters))
    return {k: v * float(a) for (k, v), a in zip(parameters.items(), factors)}


def scaled_prior(system, seed: int, spread: float):
    """A benchmark's wrong prior: its dynamics with every parameter scaled by a seeded factor.

    ``system.dynamics`` must take ``dynamics(x, u, params)`` and ``system.parameters``
    hold the true values (every benchmark does).

    Returns
    -------
    (prior, params)
        ``prior(x, u) = system.dynamics(x, u, params)`` with
        ``params = scaled_parameters(system.parameters, seed, spread)``.
    """
    if not system.parameters:
        raise ParameterError(f"system {system.name!r} has no parameters to scale: its dynamics must take "
                             "dynamics(x, u, params) and the System its parameters dict")
    params = scaled_parameters(system.parameters, seed, spread)
    dynamics = system.dynamics

    def prior(x, u):
        return dynamics(x, u, params)
    return prior, params
