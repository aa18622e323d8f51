"""Online SINDy: the sample database, the sparse regression and derivative estimates.

The model is ẋ = Ξ Θ(x,u), Θ = [Φ; Φu_1; ...; Φu_m], Ξ = [W, W_1, ..., W_m].

* :class:`Database` keeps at most ``capacity`` samples (FIFO) and the normal
  equations ΘᵀΘ, ΘᵀẊ updated per sample in O(K²), so a refit never rereads the data.
* :func:`stlsq` is sequentially thresholded least squares (Brunton et al. 2016)
  on those normal equations, with column normalisation for conditioning.  The
  threshold applies to the coefficients in physical units, so λ reads like the
  paper's (coefficients below λ are zero).
* :class:`OnlineIdentifier` admits a sample when its prediction error is large
  (the paper's rule), refits, and refuses a fit that is not finite.  A fit whose work does
  not fit one sample is spread over samples (:data:`FIT_BUDGET`), by the same rule as the
  generated C.
* :func:`derivative_sample` pairs a finite difference with the state it belongs
  to; pairing (x_k − x_{k−1})/h with the midpoint state removes the O(h) bias
  that pairing it with x_{k−1} has (≈2.5 % on the pendulum).
"""

from __future__ import annotations

import casadi as ca
import numpy as np
import scipy.linalg as sla

from .exceptions import ArgumentError, DimensionError, NumericalError, ParameterError
from .settings import DERIVATIVES

__all__ = ["Database", "stlsq", "stlsq_solves", "OnlineIdentifier", "derivative_sample", "sample_function",
           "SmoothedDifference", "slope_weights", "DERIVATIVES", "FIT_BUDGET", "solve_cost",
           "fit_cost_bound", "fit_can_spread", "STLSQ_MAX_ITER"]

_SAMPLE_LIMIT = 1e150      # |Θ|, |ẋ| entries beyond this would overflow the normal equations
#: Thresholding passes of STLSQ (the last active sets are solved once more if they have not settled).
STLSQ_MAX_ITER = 20
#: Fit work (modeled flops, :func:`solve_cost`) a sample may start: a fit that needs more is spread
#: over the following samples and its model adopted later (:meth:`OnlineIdentifier.fit`).  The four
#: benchmarks' fits never reach it (the cartpole's bound, :func:`fit_cost_bound`, is 2.5·10⁶);
#: the 12-state chain of examples/systems/coupled_pendulums.py (K = 637) needs 10⁸–10⁹ per fit.
FIT_BUDGET = 2 ** 23
#: Rows of a block of the database's ΘᵀΘ (:class:`Database`): an admission adds θθᵀ to the blocks on
#: and above the diagonal only, about half of K² once K is well above it.  At K = 637 (the 12-state
#: chain) an admission takes 0.70–0.73 of its time with the whole square (blocks of 64 or 256: up
#: to 0.77); at the four benchmarks' K (at most 128) there is one block, the whole square.
GRAM_BLOCK = 128


def solve_cost(na: int, outputs: int) -> int:
    """Modeled flops of one solve of STLSQ on ``na`` active columns for ``outputs`` outputs: the
    active Gram (na²), its Cholesky (column j: 2j(na − j); (na³ − na)/3 in all) and two triangular
    solves per output (2na² each).  Integers, so that Python and the generated C count alike."""
    na, outputs = int(na), int(outputs)
    return na * na + (na ** 3 - na) // 3 + 2 * na * na * outputs


def fit_cost_bound(K: int, n: int, max_iter: int = STLSQ_MAX_ITER) -> int:
    """An upper bound of a fit's modeled cost: max_iter + 1 passes of n solves on all K columns."""
    return (int(max_iter) + 1) * int(n) * solve_cost(K, 1)


def fit_can_spread(K: int, n: int) -> bool:
    """Whether a fit of this size can exceed :data:`FIT_BUDGET` (the generated C then keeps a copy of
    the normal equations for the fit in progress)."""
    return fit_cost_bound(K, n) > FIT_BUDGET


def derivative_sample(method: str, x_prev: np.ndarray, x_now: np.ndarray, h: float,
                      xdot: np.ndarray | None = None):
    """The (state, ẋ) pair a sample over [t_{k−1}, t_k] contributes, input held at u_{k−1}.

    Parameters
    ----------
    method : {'midpoint', 'backward', 'exact'}
        ``midpoint``: ((x_{k−1}+x_k)/2, (x_k−x_{k−1})/h), second-order accurate;
        ``backward``: (x_{k−1}, (x_k−x_{k−1})/h), the paper's first-order pairing;
        ``exact``: (x_k, xdot), with xdot measured at t_k⁻ (under u_{k−1});
        ``smoothed``: the midpoint pair, which :class:`SmoothedDifference` then
        averages over a window (for noisy measurements).
    """
    if method in ("midpoint", "smoothed"):
        return 0.5 * (x_prev + x_now), (x_now - x_prev) / h
    if method == "backward":
        return x_prev, (x_now - x_prev) / h
    if method == "exact":
        if xdot is None:
            raise ParameterError("derivative='exact' needs the measured xdot passed to step(x, xdot=...)")
        return x_now, xdot
    raise ParameterError(f"derivative must be one of {DERIVATIVES}, got {method!r}")


def sample_function(problem, method: str, h: float) -> ca.Function:
    """One sample's regression row as a casadi.Function (the hot path of the online loop).

    ``id_sample(x_prev, x_now, u, xdot, Xi, x) -> (theta, y, err, xs, y_norm, x_norm,
    in_limits)``: the pairing of :func:`derivative_sample` (``xdot`` is used only by
    'exact'), Θ at the paired state with the held input u, the prediction error ‖y − ΞΘ‖,
    the paired state xs itself (what the database keeps of the sample, with u), the norms
    ‖y‖ (of the admission rule) and ‖x‖ of the measurement ``x`` (of the rounding floor),
    and whether every entry of Θ and y is below the sample limit (1 or 0; NaN fails the
    comparison), so that a sample takes one call.  CasADi's norm_2 sums the squares in
    order, as ``numpy.linalg.norm`` does for a vector: the same bits.
    """
    if method not in DERIVATIVES:
        raise ParameterError(f"derivative must be one of {DERIVATIVES}, got {method!r}")
    n, m, K = problem.n, problem.m, problem.K
    xp, xn, xd = ca.SX.sym("x_prev", n), ca.SX.sym("x_now", n), ca.SX.sym("xdot", n)
    u, Xi, x = ca.SX.sym("u", m), ca.SX.sym("Xi", n, K), ca.SX.sym("x", n)
    if method in ("midpoint", "smoothed"):        # 'smoothed' averages midpoint pairs afterwards
        xs, y = 0.5 * (xp + xn), (xn - xp) / h
    elif method == "backward":
        xs, y = xp, (xn - xp) / h
    else:
        xs, y = xn, xd
    theta = problem.theta(xs, u)
    err = ca.norm_2(y - ca.mtimes(Xi, theta))
    in_limits = ca.logic_all(ca.fabs(ca.vertcat(theta, y)) < _SAMPLE_LIMIT)
    return ca.Function("id_sample", [xp, xn, u, xd, Xi, x],
                       [theta, y, err, xs, ca.norm_2(y), ca.norm_2(x), in_limits],
                       ["x_prev", "x_now", "u", "xdot", "Xi", "x"],
                       ["theta", "y", "err", "xs", "y_norm", "x_norm", "in_limits"])


def slope_weights(window: int, order: int = 2) -> np.ndarray:
    """Weights c_1..c_w of a local-polynomial derivative over w+1 equally spaced samples, per interval.

    ``order`` ≤ 2: the least-squares line through x_0..x_w (a first- or
    second-order Savitzky–Golay derivative at the window centre, which
    coincide) has slope Σ_i c_i (x_i − x_{i−1})/h with c_i ≥ 0, Σ c_i = 1: a
    weighted mean of the one-step differences, heaviest in the middle.
    ``order`` ≥ 3: the Savitzky–Golay derivative of that order at the window
    centre (coefficients from :func:`scipy.signal.savgol_coeffs`), written the
    same way (Σ c_i = 1, some c_i < 0); less bias on curved signals for the
    same window, so a longer window can be used.
    """
    if isinstance(window, bool) or not isinstance(window, (int, np.integer)) or window < 1:
        raise ParameterError(f"smoothing window must be an int >= 1 (intervals), got {window!r}")
    if isinstance(order, bool) or not isinstance(order, (int, np.integer)) or order < 1:
        raise ParameterError(f"smoothing polynomial order must be an int >= 1, got {order!r}")
    if order <= 2:
        k = np.arange(window + 1, dtype=float)
        a = (k - k.mean()) / np.sum((k - k.mean()) ** 2)     # slope = Σ a_k x_k (per sample step)
    else:
        if order >= window + 1:
            raise ParameterError(f"smoothing polynomial order ({order}) must be below the window's "
                                 f"{window + 1} samples")
        from scipy.signal import savgol_coeffs
        a = savgol_coeffs(window + 1, order, deriv=1, delta=1.0, use="dot")
    return -np.cumsum(a)[:-1]                            # c_i = −Σ_{k<i} a_k, i = 1..w


class SmoothedDifference:
    """A noise-robust derivative sample: the least-squares slope over the last ``window`` intervals.

    Each interval [t_{i−1}, t_i] gives the midpoint pair (Θ_i, Δx_i/h) with
    Θ_i = Θ((x_{i−1}+x_i)/2, u_{i−1}).  Because the model ẋ = ΞΘ is linear in
    Ξ, the weighted mean Σ c_i Δx_i/h of the differences is matched by the same
    weighted mean Σ c_i Θ_i of the regressors (weights :func:`slope_weights`),
    so the pair stays consistent even though u changes inside the window, and
    the noise of the difference drops from √2 σ/h to about √(12/w³) σ/h.

    Parameters
    ----------
    window : int
        Number of intervals w (w+1 samples).  ``window=1`` is the midpoint difference.
    order : int
        Polynomial order of the local fit (≤ 2: the least-squares line; see :func:`slope_weights`).
    """

    def __init__(self, window: int, order: int = 2):
        self.c = slope_weights(window, order)
        self.window = int(window)
        self.reset()

    def reset(self) -> None:
        """Forget the buffered intervals (a new episode)."""
        self._theta: list[np.ndarray] = []
        self._xdot: list[np.ndarray] = []

    def push(self, theta: np.ndarray, xdot: np.ndarray):
        """Add one interval's midpoint pair; returns the smoothed (Θ, ẋ) once the window is full, else None."""
        self._theta.append(np.asarray(theta, float))
        self._xdot.append(np.asarray(xdot, float))
        if len(self._theta) > self.window:
            self._theta.pop(0)
            self._xdot.pop(0)
        if len(self._theta) < self.window:
            return None
        return self.c @ np.array(self._theta), self.c @ np.array(self._xdot)


class Database:
    """A FIFO database of at most ``capacity`` regression samples.

    Keeps the normal equations ``G = ΘᵀΘ`` and ``B = ΘᵀẊ`` updated in O(K²) per
    added or forgotten sample.  So that rounding cannot drift, a second pair is
    summed from the added samples alone (no downdates) and replaces G, B every
    ``capacity`` additions, when it holds exactly the stored samples: the cost of
    that refresh is spread over the additions, no sample is rebuilt for it.

    Each sample is stored as a record z and its ẋ row.  With ``row=None`` the
    record is the Θ row itself (K reals).  With a regressor ``row`` (z ↦ Θ row,
    e.g. z = (x, u) and Θ(x, u)) the record is its argument (``width`` reals,
    n + m for (x, u)), and the Θ row is rebuilt when it is needed again: to
    forget the oldest sample and to recompute the normal equations.  Memory is
    then N_d·(width + n) reals instead of N_d·(K + n), and, if ``row`` returns
    the bits the sample was added with, every result is the same.

    Parameters
    ----------
    K, n : int
        Regressor and state dimensions.
    capacity : int
        N_d.
    row : callable, optional
        ``row(z) -> ndarray (K,)``, the Θ row of a record.
    width : int, optional
        Length of a record when ``row`` is given.
    memory : int, optional
        None (the default): the FIFO above.  N: no sample is stored; the normal
        equations are exponentially weighted, G ← β G + θθᵀ and B ← β B + θẋᵀ with
        β = 1 − 1/N per added sample, so a sample's weight falls to 1/e after N more
        (``capacity`` then only caps ``size``).
    """

    def __init__(self, K: int, n: int, capacity: int, row=None, width: int | None = None,
                 memory: int | None = None):
        if capacity < 1:
            raise ParameterError(f"database capacity N_d must be >= 1, got {capacity}")
        if row is not None and (width is None or int(width) < 1):
            raise ParameterError(f"a database with a regressor row needs the record width >= 1, got {width!r}")
        if memory is not None and (isinstance(memory, bool) or not isinstance(memory, (int, np.integer))
                                   or memory < 1):
            raise ParameterError(f"memory must be None (a FIFO) or an int >= 1, got {memory!r}")
        self.K, self.n, self.capacity = K, n, int(capacity)
        self.row, self.width = row, (K if row is None else int(width))
        self.memory = None if memory is None else int(memory)
        self.decaying = self.memory is not None
        self._beta = 1.0 - 1.0 / self.memory if self.decaying else 1.0
        kept = 0 if self.decaying else self.capacity
        # np.full writes its memory: the pages are mapped here, not at the first sample (np.zeros
        # leaves that to the first write, 7 ms of page faults inside a step at K = 637)
        self.records = np.full((kept, self.width), 0.0)
        self.xdot = np.full((kept, n), 0.0)
        # G and the refresh sums hold only their block upper triangle (the entries (i, j) with
        # i // GRAM_BLOCK <= j // GRAM_BLOCK): θθᵀ is summed on rows r0:r1 from column r0 on, half
        # of K² where K > GRAM_BLOCK, all of it below; :attr:`G` is the whole, symmetric matrix
        self._rows = [(r0, min(r0 + GRAM_BLOCK, K)) for r0 in range(0, K, GRAM_BLOCK)]
        self._G = np.full((K, K), 0.0)
        self.B = np.full((K, n), 0.0)
        self._tG = np.full(min(K, GRAM_BLOCK) * K, 0.0)
        self._tB = np.full((K, n), 0.0)
        self._G2 = np.full((0, 0) if self.decaying else (K, K), 0.0)   # sums of the samples added since
        self._B2 = np.full((0, 0) if self.decaying else (K, n), 0.0)   # the last refresh (FIFO only)
        self.yy = np.full(n, 0.0)                                        # Σ ẋ_i², per state
        self._yy2 = np.full(0 if self.decaying else n, 0.0)
        self.size = 0
        self._head = 0          # next slot to write
        self._updates = 0
        self.total_added = 0

    def theta(self, i: int) -> np.ndarray:
        """The Θ row of slot ``i`` (rebuilt from its record when the database has a regressor)."""
        if self.row is None:
            return self.records[i]
        return np.asarray(self.row(self.records[i]), dtype=float).reshape(self.K)

    def add(self, theta: np.ndarray, xdot: np.ndarray, record: np.ndarray | None = None) -> None:
        """Add one sample (Θ row, ẋ row and, with a regressor, the record Θ is rebuilt from);
        forgets the oldest when full."""
        if self.decaying:                      # exponentially weighted: nothing stored
            theta = np.asarray(theta, dtype=float)
            for r0, r1 in self._rows:
                self._G[r0:r1, r0:] *= self._beta
            self.B *= self._beta
            for r0, r1, tt in self._outer(theta):
                self._G[r0:r1, r0:] += tt
            self.B += np.multiply.outer(theta, np.asarray(xdot, dtype=float), out=self._tB)
            self.yy *= self._beta
            self.yy += np.square(xdot)
            self.size = min(self.size + 1, self.capacity)
            self.total_added += 1
            return
        if self.row is not None and record is None:
            raise ParameterError("this database stores records of the regressor's arguments: "
                                 "add(theta, xdot, record) needs the record")
        i = self._head
        if self.size == self.capacity:
            old_t, old_y = self.theta(i), self.xdot[i]
            for r0, r1, tt in self._outer(old_t):
                self._G[r0:r1, r0:] -= tt
            self.B -= np.multiply.outer(old_t, old_y, out=self._tB)
            self.yy -= np.square(old_y)
        else:
            self.size += 1
        self.records[i] = theta if self.row is None else record
        self.xdot[i] = xdot
        theta = np.asarray(theta, dtype=float)
        for r0, r1, tt in self._outer(theta):
            self._G[r0:r1, r0:] += tt
            if not self._mirror:
                self._G2[r0:r1, r0:] += tt
        ty = np.multiply.outer(theta, self.xdot[i], out=self._tB)
        self.B += ty
        yy = np.square(self.xdot[i])
        self.yy += yy
        if not self._mirror:
            self._B2 += ty
            self._yy2 += yy
        self._head = (i + 1) % self.capacity
        self.total_added += 1
        self._updates += 1
        if self._updates >= self.capacity:
            # the last `capacity` additions are exactly the stored samples: their sums, free of downdates
            if not self._mirror:
                self._G, self._G2 = self._G2, self._G
                self.B, self._B2 = self._B2, self.B
                self.yy, self._yy2 = self._yy2, self.yy
            self._G2.fill(0.0)
            self._B2.fill(0.0)
            self._yy2.fill(0.0)
            self._updates = 0

    @property
    def _mirror(self) -> bool:
        """Whether no refresh has happened yet (every addition since the start is one since the last
        refresh): no sample has left, and the refresh sums are G and B themselves, bit for bit, so
        they are not summed twice (a third of an admission's work at K = 637)."""
        return not self.decaying and self._updates == self.total_added

    def _outer(self, theta: np.ndarray):
        """(r0, r1, θ[r0:r1] θ[r0:]ᵀ) for each row block: the entries of θθᵀ that G holds."""
        K = self.K
        for r0, r1 in self._rows:
            yield r0, r1, np.multiply.outer(theta[r0:r1], theta[r0:],
                                            out=self._tG[:(r1 - r0) * (K - r0)].reshape(r1 - r0, K - r0))

    def _whole(self, M: np.ndarray) -> np.ndarray:
        """The symmetric matrix whose block upper triangle M holds (M itself for one block)."""
        if len(self._rows) == 1:
            return M
        blk = np.arange(self.K) // GRAM_BLOCK
        return np.where(blk[:, None] <= blk[None, :], M, M.T)

    @property
    def G(self) -> np.ndarray:
        """ΘᵀΘ of the stored samples (exponentially weighted: of all, weighted), shape (K, K).

        Where K > :data:`GRAM_BLOCK` this is a symmetric copy of what the database sums (its block
        upper triangle); :func:`stlsq` reads the upper triangle of what it is given, so
        :meth:`OnlineIdentifier.fit` passes the sums themselves (:attr:`gram_upper`)."""
        return self._whole(self._G)

    @G.setter
    def G(self, value: np.ndarray) -> None:
        self._G = np.array(value, dtype=float)

    @property
    def gram_upper(self) -> np.ndarray:
        """The array G is summed in: its upper triangle is G's (not a copy; do not write to it)."""
        return self._G

    @property
    def refresh_sums(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(G, B, yy) summed over the samples added since the last refresh (FIFO), as
        :func:`solcasadi.io.save` writes them."""
        return (self.G, self.B, self.yy) if self._mirror else (self._whole(self._G2), self._B2, self._yy2)

    def set_refresh_sums(self, G2: np.ndarray, B2: np.ndarray, yy2: np.ndarray | None = None) -> None:
        """Restore the sums of :attr:`refresh_sums` (:func:`solcasadi.io.load`, after the counters);
        ``yy2`` None: summed again from the stored samples."""
        self._G2, self._B2 = np.array(G2, dtype=float), np.array(B2, dtype=float)
        if yy2 is not None:
            self._yy2 = np.array(yy2, dtype=float)
        elif not self.decaying:
            self._yy2 = sum((np.square(self.xdot[(self._head - j) % self.capacity])
                             for j in range(self._updates, 0, -1)), np.zeros(self.n))

    def rebuild_refresh_sums(self) -> None:
        """Sum again, oldest first, the samples added since the last refresh (for a database
        restored from a file that does not carry those sums)."""
        if self.decaying:
            return
        self._G2 = np.zeros((self.K, self.K))
        self._B2 = np.zeros((self.K, self.n))
        self._yy2 = np.zeros(self.n)
        for j in range(self._updates, 0, -1):
            i = (self._head - j) % self.capacity
            t = self.theta(i)
            self._G2 += np.multiply.outer(t, t)
            self._B2 += np.multiply.outer(t, self.xdot[i])
            self._yy2 += np.square(self.xdot[i])

    def residual(self, Xi: np.ndarray) -> float:
        """Σ‖ẋ − ΞΘ‖² over the stored samples (weighted as they are), from G, B and Σẋ² (:func:`residual`)."""
        return residual(self.G, self.B, self.yy, Xi)

    def _theta_rows(self, slots: np.ndarray) -> np.ndarray:
        if self.row is None:
            return self.records[slots]
        T = np.empty((len(slots), self.K))
        for r, i in enumerate(slots):
            T[r] = self.theta(i)
        return T

    def rows(self) -> tuple[np.ndarray, np.ndarray]:
        """(Θ, Ẋ) of the stored samples, oldest first (none when exponentially weighted)."""
        if self.decaying:
            return np.zeros((0, self.K)), np.zeros((0, self.n))
        if self.size < self.capacity:
            order = np.arange(self.size)
        else:
            order = np.r_[self._head:self.capacity, 0:self._head]
        return self._theta_rows(order).copy(), self.xdot[order].copy()

    def clear(self) -> None:
        """Forget every sample."""
        self.__init__(self.K, self.n, self.capacity, self.row, None if self.row is None else self.width,
                      self.memory)


def residual(G: np.ndarray, B: np.ndarray, yy: np.ndarray, Xi: np.ndarray) -> float:
    """Σ‖ẋ − ΞΘ‖² of the samples whose normal equations are G = ΘᵀΘ (whole, symmetric), B = ΘᵀẊ and
    yy = Σẋᵢ² per state, without the samples: Σyy − 2 tr(ΞB) + tr(ΞGΞᵀ), clipped at 0 (rounding)."""
    Xi = np.asarray(Xi, dtype=float)
    r = float(np.sum(yy) - 2.0 * np.sum(Xi * B.T) + np.sum((Xi @ G) * Xi))
    return max(r, 0.0)


def stlsq(G: np.ndarray, B: np.ndarray, threshold: float, ridge=0.0,
          max_iter: int = STLSQ_MAX_ITER, normalize: bool = True, columns: np.ndarray | None = None) -> np.ndarray:
    """Sequentially thresholded least squares on the normal equations.

    Parameters
    ----------
    G : ndarray, shape (K, K)
        ΘᵀΘ; only its upper triangle is read (as LAPACK's ``uplo='U'``).
    B : ndarray, shape (K, n)
        ΘᵀẊ.
    threshold : float
        λ: coefficients with |ξ| < λ (physical units) are set to zero.
    ridge : float or array_like, shape (K,)
        Ridge weight on the normalised columns (0: plain least squares); an array gives
        each column its own weight (0 leaves that column unpenalised).
    normalize : bool
        Solve in unit-norm columns (better conditioned; same result without ridge).
    columns : ndarray of bool, shape (K,), optional
        Fit only these columns; the others are zero (default: all).

    Returns
    -------
    ndarray, shape (n, K)
        Ξ, so that ẋ ≈ Ξ Θ.
    """
    steps = stlsq_solves(G, B, threshold, ridge, max_iter, normalize, columns)
    while True:
        try:
            next(steps)
        except StopIteration as done:
            return done.value


_NONFINITE = "stlsq got non-finite normal equations (ΘᵀΘ or ΘᵀẊ) in the columns it fits; a sample was inf or NaN"


def stlsq_solves(G: np.ndarray, B: np.ndarray, threshold: float, ridge=0.0,
                 max_iter: int = STLSQ_MAX_ITER, normalize: bool = True, columns: np.ndarray | None = None):
    """:func:`stlsq` one solve at a time: a generator yielding each solve's modeled cost
    (:func:`solve_cost`) after doing it, and returning Ξ.

    G and B are read (normalised into copies) before the first solve, so they may change
    while the generator is suspended.
    """
    G, B = np.asarray(G, dtype=float), np.asarray(B, dtype=float)
    if G.ndim != 2 or G.shape[0] != G.shape[1] or B.ndim != 2 or B.shape[0] != G.shape[0]:
        raise DimensionError(f"stlsq needs G of shape (K, K) and B of shape (K, n), got {G.shape} and {B.shape}")
    if not (np.isfinite(threshold) and threshold >= 0):
        raise ParameterError(f"threshold must be finite and >= 0, got {threshold!r}")
    K, n = B.shape
    r = np.asarray(ridge, dtype=float)
    if r.ndim not in (0, 1) or (r.ndim == 1 and r.shape != (K,)):
        raise DimensionError(f"stlsq ridge must be a number or have shape ({K},), got shape {r.shape}")
    if not (np.all(np.isfinite(r)) and np.all(r >= 0)):
        raise ParameterError(f"stlsq ridge must be finite and >= 0, got {ridge!r}")
    # what the fit reads must be finite: the diagonal (it scales every column) and below, the block
    # of the usable columns (a Gram matrix with a non-finite entry has one on its diagonal too)
    g = np.diag(G)
    if not np.all(np.isfinite(g)):
        raise NumericalError(_NONFINITE)
    d = np.sqrt(np.clip(g, 0.0, None))
    usable = d > 1e-12 * max(1.0, d.max(initial=0.0))
    if columns is not None:
        usable = usable & np.asarray(columns, dtype=bool)
    if not normalize:
        d = np.where(usable, 1.0, 0.0)
    ds = np.where(usable, d, 1.0)
    # Every active set is a subset of the usable columns, so the solves work in their block of G
    # and B (a model class that keeps few of K columns then costs no O(K) work a solve): an
    # active set is positions in those columns, cols maps them back to Θ's columns.
    cols = np.flatnonzero(usable)
    dc = ds[cols]
    Gs, Bs = G[np.ix_(cols, cols)], B[cols]
    Gs = np.where(np.arange(cols.size)[:, None] <= np.arange(cols.size), Gs, Gs.T)   # its upper triangle
    if not (np.all(np.isfinite(Gs)) and np.all(np.isfinite(Bs))):
        raise NumericalError(_NONFINITE)
    Gs = Gs / np.outer(dc, dc)
    Bs = Bs / dc[:, None]
    if np.any(r > 0):
        Gs = Gs + np.diag(np.broadcast_to(r, (K,))[cols])
    Xi = np.zeros((n, K))
    everything = list(range(n))

    def solve(loc, outs):
        A = Gs[loc[:, None], loc]
        b = Bs[loc] if outs == everything else Bs[loc[:, None], outs]
        return _solve(A, b) / dc[loc, None]

    # Each output iterates its own active set (the ascending positions of its columns in cols);
    # outputs that share one are solved together (all start on the usable columns, so the first
    # pass is one solve).
    groups = [(np.arange(cols.size), everything)]
    for _ in range(max_iter):
        if not groups:
            break
        regroup: dict[bytes, tuple[np.ndarray, list[int]]] = {}
        for loc, outs in groups:
            if loc.size == 0:
                continue                                  # nothing left: those outputs stay zero
            C = solve(loc, outs)
            keep = np.abs(C) >= threshold
            idx = cols[loc]
            for col, (i, done) in enumerate(zip(outs, keep.all(axis=0).tolist())):
                if done:
                    Xi[i, idx] = C[:, col]                # converged for this output
                    continue
                new = loc[keep[:, col]]
                regroup.setdefault(new.tobytes(), (new, []))[1].append(i)
            yield solve_cost(loc.size, len(outs))
        groups = list(regroup.values())
    for loc, outs in groups:                              # not converged within max_iter
        if loc.size:
            C = solve(loc, outs)
            Xi[np.ix_(outs, cols[loc])] = np.where(np.abs(C) >= threshold, C, 0.0).T
            yield solve_cost(loc.size, len(outs))
    return Xi


#: LAPACK's Cholesky factorisation and solve (double), the routines scipy.linalg.cho_factor and
#: cho_solve call, here called without those functions' per-call checks and dispatch (tens of
#: microseconds a solve, as much as the arithmetic at the benchmarks' K).
_POTRF, _POTRS = sla.get_lapack_funcs(("potrf", "potrs"), (np.zeros((1, 1)),))


def _solve(A: np.ndarray, b: np.ndarray) -> np.ndarray:
    # Cholesky, as the generated C does: it also detects a Gram matrix that is not
    # numerically positive definite (info > 0), where LU would return huge coefficients.
    # The arguments are cho_factor's and cho_solve's (upper factor, its other triangle not
    # cleaned, inputs not overwritten): the same bits.
    c, info = _POTRF(A, lower=False, overwrite_a=False, clean=False)
    if info == 0:
        x, info = _POTRS(c, b, lower=False, overwrite_b=False)
        if info == 0:
            return x
    return np.linalg.lstsq(A, b, rcond=None)[0]   # rank-deficient: minimum-norm solution


class OnlineIdentifier:
    """The online SINDy loop: admit samples with large prediction error, refit, keep Ξ.

    Parameters
    ----------
    n, K : int
        State and regressor dimensions.
    identification : solcasadi.settings.Identification, optional
        λ, the first fit's size, the ridge, the admission rule and forgetting
        (default: its defaults).  A sample is admitted when
        ‖ẋ − ΞΘ‖ > admit_tol · max(‖ẋ‖, ``admit_floor``), or while fewer than
        ``min_samples`` are stored.  With forgetting, when the relative error
        ‖ẋ − ΞΘ‖ / max(‖ẋ‖, ``admit_floor``) of ``forgetting.after`` consecutive
        samples exceeds ``forgetting.tol``, the plant is taken to have changed: the
        database is cleared (Ξ is kept until the next fit) and refills.
    database : solcasadi.settings.FifoDatabase or DecayingDatabase, optional
        The database (default: a FIFO of 400 samples).
    columns : ndarray of bool, shape (K,), optional
        The columns fitted (a model class; default: all columns).
    later_columns : ndarray of bool, shape (K,), optional
        The columns fitted once ``identification.model_class_until`` samples were
        admitted (default: all columns).
    row, width : optional
        Store each sample as a record of ``width`` reals that ``row`` maps to its
        (weighted) Θ row, instead of the row itself (see :class:`Database`);
        :meth:`observe` then needs the record.
    normalize : bool
        Solve in unit-norm columns (:func:`stlsq`).
    prior : solcasadi.prior.ProjectedPrior, optional
        A prior model's projection: Ξ starts at its Ξ₀, and every fit is drawn
        towards it (:meth:`fit`).  None (the default): the method without a prior.
    """

    def __init__(self, n: int, K: int, identification=None, database=None, columns: np.ndarray | None = None,
                 later_columns: np.ndarray | None = None,
                 row=None, width: int | None = None, normalize: bool = True, prior=None):
        from .settings import DecayingDatabase, FifoDatabase, Identification
        ident = Identification() if identification is None else identification
        db = FifoDatabase() if database is None else database
        if not isinstance(ident, Identification):
            raise ArgumentError(f"identification must be a solcasadi.settings.Identification, got "
                                f"{type(ident).__name__}")
        if not isinstance(db, (FifoDatabase, DecayingDatabase)):
            raise ArgumentError(f"database must be a FifoDatabase or a DecayingDatabase, got {type(db).__name__}")
        if ident.min_samples > db.capacity:
            raise ParameterError(f"identification.min_samples ({ident.min_samples}) cannot exceed the database's "
                                 f"{db.capacity} samples")
        self.n, self.K = n, K
        decaying = isinstance(db, DecayingDatabase)
        self.db = Database(K, n, db.capacity, None if decaying else row, None if decaying else width,
                           db.memory if decaying else None)
        self.threshold, self.ridge, self.normalize = float(ident.threshold), float(ident.ridge), normalize
        self.min_samples = int(ident.min_samples)
        self.admit_tol, self.admit_floor = float(ident.admit_tol), float(ident.admit_floor)
        self.columns = None if columns is None else np.asarray(columns, dtype=bool)
        self.later_columns = None if later_columns is None else np.asarray(later_columns, dtype=bool)
        for name, mask in (("columns", self.columns), ("later_columns", self.later_columns)):
            if mask is not None and mask.shape != (K,):
                raise DimensionError(f"{name} must be a boolean mask of length K={K}, got shape {mask.shape}")
        self.columns_until = ident.model_class_until
        self.prior = prior
        self.prior_weight = 0.0     # the prior's weight in the last fit, in samples
        if prior is not None:
            if prior.Xi.shape != (n, K) or prior.gram.shape != (K, K):
                raise DimensionError(f"prior: Xi must have shape ({n}, {K}) and gram ({K}, {K}), got "
                                     f"{prior.Xi.shape} and {prior.gram.shape}")
            self._prior_B = prior.gram_xi                # fixed for the run: once, not per fit
        self.Xi = np.zeros((n, K)) if prior is None else np.array(prior.Xi, dtype=float)
        self.fits = 0
        self.rejected_fits = 0
        self._dirty = False
        f = ident.forgetting
        self.forget_tol, self.forget_after = (0.0, 1) if f is None else (float(f.tol), int(f.after))
        self.forgets = 0
        self._bad = 0
        self.rejected_samples = 0
        self._refilling = False
        self._run = None            # the fit in progress (_FitRun), while it is spread over samples

    @property
    def has_model(self) -> bool:
        """True once a first fit was accepted."""
        return self.fits > 0

    def observe(self, theta: np.ndarray, xdot: np.ndarray, weight: float = 1.0, *,
                err: float | None = None, xdot_norm: float | None = None, in_limits: bool | None = None,
                min_error: float = 0.0, record: np.ndarray | None = None) -> tuple[bool, float]:
        """Offer one sample; returns (admitted, prediction error ‖ẋ − ΞΘ‖).

        ``err``, ``xdot_norm`` (‖ẋ‖) and ``in_limits`` (the sample-limit test below) may be
        passed when already computed (the compiled sample function does).
        ``min_error``: once a model exists and ``min_samples`` are stored, a sample is
        admitted only if its error also exceeds this (the noise level of the sample,
        see ``Identification.admit_noise``; 0: the paper's rule only).
        A sample whose Θ or ẋ is not finite or has an entry beyond 1e150 (its
        square would overflow ΘᵀΘ) is never stored: it returns (False, inf) and
        counts in ``rejected_samples``, so the database stays finite.
        ``weight`` (> 0) scales the sample's row in the regression (weighted
        least squares: the row is stored times √weight); the default 1 is unweighted.
        ``record``: what the database stores for this sample when it rebuilds rows
        (its ``row(record)`` must equal Θ·√weight), or a tuple of arrays that are joined
        into it only if the sample is admitted.
        """
        if in_limits is None:   # max, not all(<): one reduction each; a NaN, which max propagates, fails too
            in_limits = np.abs(theta).max() < _SAMPLE_LIMIT and np.abs(xdot).max() < _SAMPLE_LIMIT
        if not in_limits:
            self.rejected_samples += 1
            return False, float("inf")
        if err is None:
            with np.errstate(over="ignore", invalid="ignore"):
                err = float(np.linalg.norm(xdot - self.Xi @ theta))    # inf for a wildly wrong Ξ: admitted
        if xdot_norm is None:
            xdot_norm = float(np.linalg.norm(xdot))
        if self.forget_tol > 0 and self.has_model and not self._refilling:
            rel = err / max(xdot_norm, self.admit_floor)
            self._bad = self._bad + 1 if rel > self.forget_tol else 0
            if self._bad >= self.forget_after:
                self.db.clear()
                self.forgets += 1
                self._bad = 0
                self._refilling = True      # no new forgetting until a model of the new data is fitted
        admit = (self.db.size < self.min_samples or not self.has_model
                 or err > max(self.admit_tol * max(xdot_norm, self.admit_floor), min_error))
        if admit:
            if isinstance(record, tuple):
                record = np.concatenate(record)
            if weight != 1.0:
                sw = float(np.sqrt(weight))
                theta, xdot = theta * sw, xdot * sw
            self.db.add(theta, xdot, record)
            self._dirty = True
        return admit, err

    def _fit_towards_prior(self, columns):
        """The fit with a prior, one solve at a time like :func:`stlsq_solves`: the data alone, then
        the data with :meth:`weight_of_prior` pseudo-samples of the prior, both on the normal
        equations as the fit started."""
        db = self.db
        G, B, yy = db.G.copy(), db.B.copy(), db.yy.copy()
        alone = yield from stlsq_solves(G, B, self.threshold, self.ridge, normalize=self.normalize, columns=columns)
        w = self.prior_weight = self.weight_of_prior(alone, G, B, yy)
        return (yield from stlsq_solves(G + w * self.prior.gram, B + w * self._prior_B, self.threshold, self.ridge,
                                        normalize=self.normalize, columns=columns))

    def weight_of_prior(self, alone: np.ndarray, G: np.ndarray, B: np.ndarray, yy: np.ndarray) -> float:
        """w = N₀ · min(1, r(Ξ_d)/r(Ξ₀)): the prior's weight in samples in a fit.

        N₀ is the prior's ``weight`` (:class:`solcasadi.prior.ProjectedPrior`); r(·) the
        residual Σ‖ẋ − ·Θ‖² on the normal equations ``G``, ``B``, ``yy`` (:func:`residual`);
        Ξ_d (``alone``) the fit of the data alone.  Each of the prior's w pseudo-samples
        carries the prior's error variance on these data, r(Ξ₀)/N, each datum the noise the
        data show, r(Ξ_d)/N, so their relative weight is r(Ξ_d)/r(Ξ₀) (an empirical-Bayes
        estimate of the two variances), capped at one sample each.  Exact data that Φ holds
        (r(Ξ_d) = 0) overrule the prior at once; data the bases cannot hold keep it in
        proportion; where the data are silent (columns they do not excite) the prior holds.
        """
        r0 = residual(G, B, yy, self.prior.Xi)
        if r0 <= 0.0:
            return float(self.prior.weight)
        return float(self.prior.weight) * min(1.0, residual(G, B, yy, alone) / r0)

    @property
    def fitting(self) -> bool:
        """Whether a fit spread over samples is in progress (:meth:`fit`)."""
        return self._run is not None

    def fit(self, start: bool = True) -> bool:
        """Refit Ξ: start a fit if samples were admitted since the last one (and ``start``, and none is
        in progress), do this sample's part of the fit in progress; True if a model was adopted now.

        The rule, shared with the generated C: at the s-th sample of a fit (s = 0 when it starts)
        its solves (:func:`stlsq_solves`) run while the modeled cost so far is at most
        :data:`FIT_BUDGET` · (s + 1), and its model is adopted at s = max(0, ⌈C / FIT_BUDGET⌉ − 1),
        C its total modeled cost.  A fit that costs at most the budget (every fit of the four
        benchmarks) is adopted where it starts; a larger one works on the normal equations as
        they were when it started, while later samples enter the database as usual.  The
        controller starts fits at the sample before each control update and calls this with
        ``start=False`` at the other samples while :attr:`fitting`.
        """
        if self._run is None:
            if not start or not self._dirty or self.db.size < self.min_samples:
                return False
            self._dirty = False
            early = self.columns_until is None or self.db.total_added < self.columns_until
            columns = self.columns if early else self.later_columns
            if self.prior is None:
                steps = stlsq_solves(self.db.gram_upper, self.db.B, self.threshold, self.ridge,
                                     normalize=self.normalize, columns=columns)
            else:
                steps = self._fit_towards_prior(columns)
            self._run = _FitRun(steps)
        run = self._run
        done = run.advance(FIT_BUDGET * (run.samples + 1))
        run.samples += 1
        if not done or run.samples - 1 < max(0, -(-run.cost // FIT_BUDGET) - 1):
            return False
        self._run = None
        Xi = run.Xi
        if Xi is None or not np.all(np.isfinite(Xi)):
            self.rejected_fits += 1
            return False
        self.Xi = Xi
        self.fits += 1
        self._refilling = False
        return True


class _FitRun:
    """A fit in progress: its solves, the samples it has run in and its modeled cost so far."""

    def __init__(self, steps):
        self.steps, self.samples, self.cost = steps, 0, 0
        self.finished, self.Xi = False, None

    def advance(self, allowed: int) -> bool:
        """Run solves while the cost so far is at most ``allowed``; True once the fit has finished."""
        while not self.finished and self.cost <= allowed:
            try:
                self.cost += next(self.steps)
            except StopIteration as end:
                self.finished, self.Xi = True, end.value
            except NumericalError:
                self.finished = True              # non-finite normal equations: a rejected fit
        return self.finished

    def __deepcopy__(self, memo):
        return None                               # a copy (SOLController.freeze) does not go on fitting
