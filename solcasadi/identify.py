"""Online SINDy: the sample database, the sparse regression and derivative estimates.

The model is ẋ = Ξ Θ(x,u), Θ = [Φ; Φu_1; ...; Φu_m], Ξ = [W, W_1, ..., W_m].

* :class:`Database` keeps at most ``capacity`` samples (FIFO) and the normal
  equations ΘᵀΘ, ΘᵀẊ updated per sample in O(K²), so a refit never rereads the data.
* :func:`stlsq` is sequentially thresholded least squares (Brunton et al. 2016)
  on those normal equations, with column normalisation for conditioning.  The
  threshold applies to the coefficients in physical units, so λ reads like the
  paper's (coefficients below λ are zero).
* :class:`OnlineIdentifier` admits a sample when its prediction error is large
  (the paper's rule), refits, and refuses a fit that is not finite.
* :func:`derivative_sample` pairs a finite difference with the state it belongs
  to; pairing (x_k − x_{k−1})/h with the midpoint state removes the O(h) bias
  that pairing it with x_{k−1} has (≈2.5 % on the pendulum).
"""

from __future__ import annotations

import numpy as np
import scipy.linalg as sla

from .exceptions import ParameterError

__all__ = ["Database", "stlsq", "OnlineIdentifier", "derivative_sample", "DERIVATIVES"]

DERIVATIVES = ("midpoint", "backward", "exact")


def derivative_sample(method: str, x_prev: np.ndarray, x_now: np.ndarray, h: float,
                      xdot: np.ndarray | None = None):
    """The (state, ẋ) pair a sample over [t_{k−1}, t_k] contributes, input held at u_{k−1}.

    Parameters
    ----------
    method : {'midpoint', 'backward', 'exact'}
        ``midpoint``: ((x_{k−1}+x_k)/2, (x_k−x_{k−1})/h), second-order accurate;
        ``backward``: (x_{k−1}, (x_k−x_{k−1})/h), the paper's first-order pairing;
        ``exact``: (x_k, xdot), with xdot measured at t_k⁻ (under u_{k−1}).
    """
    if method == "midpoint":
        return 0.5 * (x_prev + x_now), (x_now - x_prev) / h
    if method == "backward":
        return x_prev, (x_now - x_prev) / h
    if method == "exact":
        if xdot is None:
            raise ParameterError("derivative='exact' needs the measured xdot passed to step(x, xdot=...)")
        return x_now, xdot
    raise ParameterError(f"derivative must be one of {DERIVATIVES}, got {method!r}")


class Database:
    """A FIFO database of at most ``capacity`` regression samples (Θ row, ẋ row).

    Keeps the normal equations ``G = ΘᵀΘ`` and ``B = ΘᵀẊ`` updated in O(K²) per
    added or forgotten sample, recomputed from the stored rows every
    ``capacity`` updates so rounding cannot drift.
    """

    def __init__(self, K: int, n: int, capacity: int):
        if capacity < 1:
            raise ParameterError(f"database capacity N_d must be >= 1, got {capacity}")
        self.K, self.n, self.capacity = K, n, int(capacity)
        self.theta = np.zeros((self.capacity, K))
        self.xdot = np.zeros((self.capacity, n))
        self.G = np.zeros((K, K))
        self.B = np.zeros((K, n))
        self.size = 0
        self._head = 0          # next slot to write
        self._updates = 0
        self.total_added = 0

    def add(self, theta: np.ndarray, xdot: np.ndarray) -> None:
        """Add one sample, forgetting the oldest when full."""
        i = self._head
        if self.size == self.capacity:
            old_t, old_y = self.theta[i], self.xdot[i]
            self.G -= np.outer(old_t, old_t)
            self.B -= np.outer(old_t, old_y)
        else:
            self.size += 1
        self.theta[i] = theta
        self.xdot[i] = xdot
        self.G += np.outer(theta, theta)
        self.B += np.outer(theta, xdot)
        self._head = (i + 1) % self.capacity
        self.total_added += 1
        self._updates += 1
        if self._updates >= self.capacity:
            self.refresh()

    def refresh(self) -> None:
        """Recompute the normal equations from the stored rows."""
        T, Y = self.theta[:self.size], self.xdot[:self.size]
        self.G = T.T @ T
        self.B = T.T @ Y
        self._updates = 0

    def rows(self) -> tuple[np.ndarray, np.ndarray]:
        """(Θ, Ẋ) of the stored samples, oldest first."""
        if self.size < self.capacity:
            return self.theta[:self.size].copy(), self.xdot[:self.size].copy()
        order = np.r_[self._head:self.capacity, 0:self._head]
        return self.theta[order].copy(), self.xdot[order].copy()

    def clear(self) -> None:
        """Forget every sample."""
        self.__init__(self.K, self.n, self.capacity)


def stlsq(G: np.ndarray, B: np.ndarray, threshold: float, ridge: float = 0.0,
          max_iter: int = 20, normalize: bool = True, prior: np.ndarray | None = None,
          prior_weight: float = 0.0, columns: np.ndarray | None = None) -> np.ndarray:
    """Sequentially thresholded least squares on the normal equations.

    Parameters
    ----------
    G : ndarray, shape (K, K)
        ΘᵀΘ.
    B : ndarray, shape (K, n)
        ΘᵀẊ.
    threshold : float
        λ: coefficients with |ξ| < λ (physical units) are set to zero.
    ridge : float
        Ridge weight on the normalised columns (0: plain least squares).
    normalize : bool
        Solve in unit-norm columns (better conditioned; same result without ridge).
    prior : ndarray, shape (n, K), optional
        A previous Ξ to shrink toward: adds ``prior_weight``·‖c − c_prior‖² in the
        normalised coordinates (a ridge centred on the prior instead of on 0).
    prior_weight : float
        Weight of that term (0: no prior, the default).
    columns : ndarray of bool, shape (K,), optional
        Fit only these columns; the others are zero (default: all).

    Returns
    -------
    ndarray, shape (n, K)
        Ξ, so that ẋ ≈ Ξ Θ.
    """
    K, n = B.shape
    d = np.sqrt(np.clip(np.diag(G), 0.0, None))
    usable = d > 1e-12 * max(1.0, d.max(initial=0.0))
    if columns is not None:
        usable = usable & np.asarray(columns, dtype=bool)
    if not normalize:
        d = np.where(usable, 1.0, 0.0)
    ds = np.where(usable, d, 1.0)
    Gs = G / np.outer(ds, ds)
    Bs = B / ds[:, None]
    use_prior = prior is not None and prior_weight > 0
    if use_prior:
        Cp = np.asarray(prior, float) * ds[None, :]          # prior in normalised coordinates
    Xi = np.zeros((n, K))
    for i in range(n):
        active = usable.copy()
        for _ in range(max_iter):
            c = np.zeros(K)
            if active.any():
                if use_prior:
                    c[active] = _solve(Gs[np.ix_(active, active)] + prior_weight * np.eye(int(active.sum())),
                                       Bs[active, i] + prior_weight * Cp[i, active], ridge)
                else:
                    c[active] = _solve(Gs[np.ix_(active, active)], Bs[active, i], ridge)
            coef = c / ds
            new_active = active & (np.abs(coef) >= threshold)
            if np.array_equal(new_active, active):
                break
            active = new_active
        Xi[i] = np.where(active, coef, 0.0)
    return Xi


def _solve(A: np.ndarray, b: np.ndarray, ridge: float) -> np.ndarray:
    if ridge > 0:
        A = A + ridge * np.eye(len(A))
    try:
        return sla.cho_solve(sla.cho_factor(A, check_finite=False), b, check_finite=False)
    except (np.linalg.LinAlgError, ValueError):
        return np.linalg.lstsq(A, b, rcond=None)[0]   # rank-deficient: minimum-norm solution


class OnlineIdentifier:
    """The online SINDy loop: admit samples with large prediction error, refit, keep Ξ.

    Parameters
    ----------
    n, K : int
        State and regressor dimensions.
    capacity : int
        N_d, the maximum number of samples kept.
    threshold : float
        λ of :func:`stlsq`.
    min_samples : int
        No fit before this many samples are in the database.
    admit_tol : float
        A sample is admitted when ‖ẋ − ΞΘ‖ > admit_tol · max(‖ẋ‖, admit_floor),
        or while fewer than ``min_samples`` are stored.
    admit_floor : float
        Absolute scale below which errors count as small (avoids admitting noise at rest).
    ridge, normalize : see :func:`stlsq`.
    early_columns : ndarray of bool, shape (K,), optional
        Columns fitted while fewer than ``early_samples`` samples were admitted in
        total (a smaller, better-conditioned model first; default: all columns).
    early_samples : int
        When to switch from ``early_columns`` to all columns (0: never restricted).
    prior_weight : float
        Shrink each fit toward the previous Ξ (see :func:`stlsq`); 0 disables it.
    """

    def __init__(self, n: int, K: int, capacity: int, threshold: float, min_samples: int,
                 admit_tol: float = 0.01, admit_floor: float = 1e-3, ridge: float = 0.0,
                 normalize: bool = True, early_columns: np.ndarray | None = None,
                 early_samples: int = 0, prior_weight: float = 0.0):
        if threshold < 0:
            raise ParameterError(f"threshold (λ) must be >= 0, got {threshold}")
        if min_samples < 1:
            raise ParameterError(f"min_samples must be >= 1, got {min_samples}")
        if min_samples > capacity:
            raise ParameterError(f"min_samples ({min_samples}) cannot exceed the database size N_d ({capacity})")
        self.n, self.K = n, K
        self.db = Database(K, n, capacity)
        self.threshold, self.ridge, self.normalize = float(threshold), float(ridge), normalize
        self.min_samples = int(min_samples)
        self.admit_tol, self.admit_floor = float(admit_tol), float(admit_floor)
        self.early_columns = None if early_columns is None else np.asarray(early_columns, dtype=bool)
        if self.early_columns is not None and self.early_columns.shape != (K,):
            raise ParameterError(f"early_columns must be a boolean mask of length K={K}, got shape {self.early_columns.shape}")
        if early_samples < 0:
            raise ParameterError(f"early_samples must be >= 0, got {early_samples}")
        if prior_weight < 0:
            raise ParameterError(f"prior_weight must be >= 0, got {prior_weight}")
        self.early_samples, self.prior_weight = int(early_samples), float(prior_weight)
        self.Xi = np.zeros((n, K))
        self.fits = 0
        self.rejected_fits = 0
        self._dirty = False

    @property
    def has_model(self) -> bool:
        """True once a first fit was accepted."""
        return self.fits > 0

    def observe(self, theta: np.ndarray, xdot: np.ndarray, weight: float = 1.0) -> tuple[bool, float]:
        """Offer one sample; returns (admitted, prediction error ‖ẋ − ΞΘ‖).

        ``weight`` (> 0) scales the sample's row in the regression (weighted
        least squares: the row is stored times √weight); the default 1 is unweighted.
        """
        err = float(np.linalg.norm(xdot - self.Xi @ theta))
        admit = (self.db.size < self.min_samples or not self.has_model
                 or err > self.admit_tol * max(float(np.linalg.norm(xdot)), self.admit_floor))
        if admit:
            if weight != 1.0:
                sw = float(np.sqrt(weight))
                theta, xdot = theta * sw, xdot * sw
            self.db.add(theta, xdot)
            self._dirty = True
        return admit, err

    def fit(self) -> bool:
        """Refit Ξ if new samples were admitted; returns True if the model changed."""
        if not self._dirty or self.db.size < self.min_samples:
            return False
        self._dirty = False
        cols = self.early_columns if self.db.total_added < self.early_samples else None
        prior = self.Xi if (self.prior_weight > 0 and self.has_model) else None
        Xi = stlsq(self.db.G, self.db.B, self.threshold, self.ridge, normalize=self.normalize,
                   prior=prior, prior_weight=self.prior_weight, columns=cols)
        if not np.all(np.isfinite(Xi)):
            self.rejected_fits += 1
            return False
        self.Xi = Xi
        self.fits += 1
        return True
