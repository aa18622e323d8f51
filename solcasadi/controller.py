"""SOLController: set up once, then ``u = ctrl.step(x)`` every sample.

The controller owns P, the identified model Ξ and the database.  It knows
nothing of the plant: put it in any loop (our simulator, someone else's, real
hardware) and call :meth:`SOLController.step` once per sample period ``h``.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field, fields, replace

import numpy as np

from .exceptions import DimensionError, ParameterError
from .exploration import Multisine
from .fastcall import FastFunction
from .identify import DERIVATIVES, OnlineIdentifier, SmoothedDifference, derivative_sample, sample_function
from .problem import SOLProblem
from .readable import equations, value_function

__all__ = ["SOLSettings", "SOLController", "SATURATIONS", "early_columns", "episode_exploration"]

SATURATIONS = ("clip", "tanh")


def _finite_number(v) -> bool:
    """True for a finite real number (not a bool, not a string)."""
    return isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(v, bool) and bool(np.isfinite(v))


@dataclass(frozen=True)
class SOLSettings:
    """Tuning of the online loop (per-system defaults live in ``solcasadi.systems``).

    Attributes
    ----------
    h : float
        Sample period in seconds (paper: 5 ms).
    control_every : int
        Control (and P, and model) update every this many samples (paper: 2 → 100 Hz).
    threshold : float
        SINDy sparsity threshold λ (physical units).
    capacity : int
        N_d, the database size.
    min_samples : int
        Samples needed before the first fit.
    derivative : {'midpoint', 'backward', 'exact', 'smoothed'}
        How ẋ is obtained (see :func:`solcasadi.identify.derivative_sample`);
        ``smoothed`` is the least-squares slope over ``smooth_window`` intervals
        (:class:`solcasadi.identify.SmoothedDifference`), for noisy measurements.
    smooth_window : int
        Intervals of the ``smoothed`` derivative (ignored by the other methods).
    smooth_order : int
        Polynomial order of the ``smoothed`` derivative's local fit (≤ 2, the
        default: the least-squares line; ≥ 3: Savitzky–Golay of that order).
    admit_tol, admit_floor : float
        Admission rule of :class:`solcasadi.identify.OnlineIdentifier`.
    admit_noise : float
        Noise-aware admission (0, the default: off).  With k = ``admit_noise`` > 0
        a sample is admitted only if its prediction error also exceeds k·‖ν̂‖,
        ν̂ the estimated noise of the derivative sample: ν̂_i = g σ̂_i / h, σ̂_i the
        measurement noise of state i estimated from the measurements themselves
        (1.4826 · median |x_k − 2x_{k−1} + x_{k−2}| / √6 over the last
        ``capacity`` such triples in which u was held over both intervals, so a
        step of u is not taken for noise; the median is robust to the transient) and g the gain of the
        derivative on white noise (‖a‖ of the smoothed weights, √2 for one
        difference).  Samples whose error the noise explains carry no new
        information and would otherwise fill the database at rest.
    ridge : float
        Ridge weight of the regression (normalised columns).
    law_filter : int
        Causal filter of the state the control law (and the P-ODE) sees, for
        noisy measurements (0, the default: off, the measured state as is).  With
        L = ``law_filter`` ≥ 2 the law gets the newest-sample value of the
        least-squares line through the last L measured states (a causal
        Savitzky–Golay filter, :func:`scipy.signal.savgol_coeffs` with
        ``pos=L−1``): no lag on a ramp, white noise cut to √((4L−2)/(L(L+1))).
        Identification always uses the raw measurements.
    p_substeps : int
        RK4 steps of P per control update (at least; more when the P-ODE is stiff).
    p_speed : float
        P-ODE time per real second (1: the paper; >1 integrates P faster than real time).
    p_limit : float
        An update that makes max|P| exceed this, or that is non-finite or has a
        negative diagonal entry (P must stay ⪰ 0), is rejected as stiff and redone
        with 4×, 16×, 64× the RK4 steps; if all fail, P is reset to P₀.
    explore_amplitude : float
        Peak of the multisine exploration added to u.
    explore_time : float
        Seconds of exploration from the controller's first step.
    seed : int
        Seed of the exploration signal.
    saturation : {'clip', 'tanh'}
        How the law meets the problem's input bounds: ``clip`` cuts u at the
        bounds (exactly the unbounded law inside them); ``tanh`` maps it through
        c + r·tanh((u − c)/r), c and r the centre and half-width of the bounds
        (smooth, slope 1 at the centre, never reaches the bounds).  Either way
        the model is identified from the input actually applied.
    forget_tol, forget_after : float, int
        Forgetting on large error (see :class:`solcasadi.identify.OnlineIdentifier`;
        ``forget_tol=0`` is off, the paper's FIFO only).
    forget_explore : float
        Seconds of exploration restarted after each forgetting (0: none).
    early_model : {'full', 'linear', 'odd'}
        Which regressor columns the first fits use: all (default), only the
        linear model ẋ = A x + Σ b_j u_j (columns x_i and 1·u_j), which is far
        better conditioned on the little data of the first second, or 'odd':
        the columns that keep the model odd, f(−x, −u) = −f(x, u) (bases odd in
        x in W, bases even in x times u_j in W_j; for {1, x, x²} that is the
        linear model plus x_i²·u_j), for a plant symmetric about the origin.
    early_samples : int
        Admitted samples (counted over all episodes) after which the fit uses
        every column (0, the default: never restricted).
    prior_weight : float
        Each refit is shrunk toward the previous model with this weight in
        normalised columns (0, the default: off).  See :func:`solcasadi.identify.stlsq`.
    weight_sigma : float
        Row weighting exp(−‖x̃‖²/σ²) of each sample in the regression, favouring
        data near the reference (0, the default: unweighted).
    weight_metric : {'euclid', 'Q'}
        The norm of that weight: ‖x̃‖² (default) or x̃ᵀQx̃ (the cost's own
        metric, which counts the heavily penalised states more than the others).
    p_warm_time : float
        When the first model appears (and at the start of a later episode whose
        P was reset), integrate the P-ODE this much P-time at the current state
        before computing u (0, the default: no warm start).
    p_warm_step : float
        RK4 step of that warm start.
    explore_episodes : bool
        Restart the exploration (``explore_amplitude``, or
        ``explore_amplitude_later`` if set, for ``explore_time``) at the start
        of every episode, with a multisine of its own per episode (seeded by
        (``seed``, episode index); the first episode's is the usual one).
        False (the default): exploration only in the first ``explore_time``
        seconds of the controller's life (an episode that ends sooner leaves
        the rest of that multisine to the start of the next).
    explore_floor : float
        Peak of a small multisine (its own frequencies and phases, seeded by
        (``seed``, episode index)) kept on after the exploration window, for
        closed-loop identification data (0, the default: off).
    probe_time : float
        At the start of every episode after the first, apply only the
        exploration (no control law, no P update) for this many seconds, as the
        first episode does until its first fit: fresh open-loop data near x₀,
        so that an episode ended by a bad model is not repeated identically.
        The warm start (``p_warm_time``) runs when the probe ends (0, the
        default: no probe).  Meant with ``explore_episodes=True`` (otherwise
        every probe is the same free fall).
    explore_amplitude_later : float or None
        With ``explore_episodes``, the peak of the multisine of every episode
        after the first (the first episode keeps ``explore_amplitude``); None,
        the default: ``explore_amplitude`` for every episode.  The frequencies
        and phases are those of the episode's own seed either way.
    explore_fmin, explore_fmax : float
        Frequency band (Hz) from which every exploration multisine (the
        episodes', the floor's and the one after a forgetting) draws its
        frequencies; need 0 < ``explore_fmin`` <= ``explore_fmax`` (defaults
        0.2 and 5, the band of :class:`solcasadi.exploration.Multisine`).
    decay_samples : int
        0 (the default): the database is a FIFO of ``capacity`` samples (the
        paper's).  N > 0: no samples are stored; the normal equations are
        exponentially weighted, each admitted sample multiplying the earlier
        ones' weight by 1 − 1/N (see :class:`solcasadi.identify.Database`):
        memory O(K²) instead of O(``capacity``·(2n + m)), for a target with
        little RAM.
    sample_every : int
        Offer only every ``sample_every``-th derivative sample (counted over the
        controller's life) to the identifier (1, the default: all).  At a fast
        sampling rate neighbouring samples carry nearly the same information, so
        a database of ``capacity`` samples then spans ``sample_every`` times the
        history in the same memory.
    """

    h: float = 0.005
    control_every: int = 2
    threshold: float = 0.05
    capacity: int = 400
    min_samples: int = 50
    derivative: str = "midpoint"
    admit_tol: float = 0.01
    admit_floor: float = 1e-3
    admit_noise: float = 0.0
    ridge: float = 0.0
    law_filter: int = 0
    p_substeps: int = 2
    p_speed: float = 1.0
    p_limit: float = 1e8
    explore_amplitude: float = 0.0
    explore_time: float = 0.0
    seed: int = 0
    smooth_window: int = 8
    smooth_order: int = 2
    saturation: str = "clip"
    forget_tol: float = 0.0
    forget_after: int = 20
    forget_explore: float = 0.0
    early_model: str = "full"
    early_samples: int = 0
    prior_weight: float = 0.0
    weight_sigma: float = 0.0
    weight_metric: str = "euclid"
    p_warm_time: float = 0.0
    p_warm_step: float = 0.02
    explore_episodes: bool = False
    explore_floor: float = 0.0
    probe_time: float = 0.0
    explore_amplitude_later: float | None = None
    explore_fmin: float = 0.2
    explore_fmax: float = 5.0
    sample_every: int = 1
    decay_samples: int = 0

    def __post_init__(self):
        checks = {
            "h": self.h > 0 and np.isfinite(self.h),
            "control_every": isinstance(self.control_every, int) and self.control_every >= 1,
            "threshold": self.threshold >= 0,
            "capacity": isinstance(self.capacity, int) and self.capacity >= 1,
            "min_samples": isinstance(self.min_samples, int) and 1 <= self.min_samples <= self.capacity,
            "sample_every": isinstance(self.sample_every, int) and self.sample_every >= 1,
            "decay_samples": isinstance(self.decay_samples, int) and self.decay_samples >= 0,
            "derivative": self.derivative in DERIVATIVES,
            "admit_tol": self.admit_tol >= 0,
            "admit_noise": self.admit_noise >= 0 and (self.admit_noise == 0 or self.derivative != "exact"),
            "ridge": self.ridge >= 0,
            "law_filter": isinstance(self.law_filter, int) and (self.law_filter == 0 or self.law_filter >= 2),
            "p_substeps": isinstance(self.p_substeps, int) and self.p_substeps >= 1,
            "p_speed": self.p_speed > 0,
            "p_limit": self.p_limit > 0,
            "explore_amplitude": self.explore_amplitude >= 0,
            "explore_time": self.explore_time >= 0,
            "smooth_window": isinstance(self.smooth_window, int) and self.smooth_window >= 1,
            "smooth_order": isinstance(self.smooth_order, int) and self.smooth_order >= 1
                            and (self.smooth_order <= 2 or self.smooth_order <= self.smooth_window),
            "saturation": self.saturation in SATURATIONS,
            "forget_tol": self.forget_tol >= 0,
            "forget_after": isinstance(self.forget_after, int) and self.forget_after >= 1,
            "forget_explore": self.forget_explore >= 0,
            "early_model": self.early_model in ("full", "linear", "odd"),
            "early_samples": isinstance(self.early_samples, int) and self.early_samples >= 0,
            "prior_weight": self.prior_weight >= 0,
            "weight_sigma": self.weight_sigma >= 0,
            "weight_metric": self.weight_metric in ("euclid", "Q"),
            "p_warm_time": self.p_warm_time >= 0,
            "p_warm_step": self.p_warm_step > 0,
            "explore_episodes": isinstance(self.explore_episodes, bool),
            "explore_floor": self.explore_floor >= 0 and np.isfinite(self.explore_floor),
            "probe_time": self.probe_time >= 0 and np.isfinite(self.probe_time),
            "explore_amplitude_later": self.explore_amplitude_later is None
                                       or (_finite_number(self.explore_amplitude_later)
                                           and self.explore_amplitude_later >= 0),
            "explore_fmin": _finite_number(self.explore_fmin) and self.explore_fmin > 0,
            "explore_fmax": (_finite_number(self.explore_fmax) and self.explore_fmax > 0
                             and (not _finite_number(self.explore_fmin) or self.explore_fmax >= self.explore_fmin)),
        }
        bad = [k for k, ok in checks.items() if not ok]
        if bad:
            raise ParameterError(
                "invalid SOLSettings: " + ", ".join(f"{k}={getattr(self, k)!r}" for k in bad)
                + f" (derivative must be one of {DERIVATIVES}; saturation one of {SATURATIONS}; "
                  "early_model 'full', 'linear' or 'odd'; weight_metric 'euclid' or 'Q'; integers >= 1 for counts; "
                  "min_samples <= capacity; explore_amplitude_later None or a finite number >= 0; "
                  "0 < explore_fmin <= explore_fmax, finite; others >= 0)")

    @property
    def later_explore_amplitude(self) -> float:
        """The exploration peak of the episodes after the first (``explore_episodes``)."""
        return self.explore_amplitude if self.explore_amplitude_later is None else float(self.explore_amplitude_later)

    def with_(self, **changes) -> "SOLSettings":
        """A copy with some fields changed."""
        known = {f.name for f in fields(self)}
        unknown = set(changes) - known
        if unknown:
            raise ParameterError(f"unknown SOLSettings field(s) {sorted(unknown)}; known: {sorted(known)}")
        return replace(self, **changes)

    def as_dict(self) -> dict:
        """The settings as a plain dict."""
        return asdict(self)


@dataclass
class ControllerStats:
    """Counters of what the controller had to do."""

    samples: int = 0
    control_updates: int = 0
    stiff_updates: int = 0          # P updates that needed more RK4 substeps than p_substeps
    stiff_retries: int = 0          # P updates redone with smaller steps after an implausible result
    p_resets: int = 0               # P updates that failed even then: P reset to P0
    nonfinite_u: int = 0            # control values replaced by 0 because not finite
    extra: dict = field(default_factory=dict)


_RK4_STABLE = 2.5        # |λ dt| inside RK4's stability region (real axis −2.79, imaginary ±2.83)
_MAX_SUBSTEPS = 4096
#: A derivative sample's rounding: (x_k − x_{k−1})/h carries up to about 2·eps·|x|/h per state
#: (x and x − x_ref each rounded); twice that is the error below which a sample is not admitted.
#: In double it is ~1e-15·|x|/h, far under admit_tol·admit_floor; in the generated C's float
#: build (eps 1.2e-7) it keeps the rounding noise of a plant at rest out of the database.
_ROUNDING_FLOOR = 4.0
_UNROLL_MAX = 16         # above this many substeps, loop a single-substep function


def _plausible(P: np.ndarray, limit: float) -> bool:
    """Whether an RK4 result of the P-ODE can be trusted.

    From P₀ ⪰ 0 the forward P-ODE (a Riccati equation with Q̄ ⪰ 0) keeps P ⪰ 0,
    so a negative diagonal entry means RK4 overshot on a stiff step even when
    the result is finite and bounded (seen: 0 → 8000 → −1293 around P* = 2000).
    """
    if not np.isfinite(P).all():
        return False
    big = np.abs(P).max(initial=0.0)
    return big <= limit and np.diag(P).min(initial=0.0) >= -1e-9 * max(1.0, big)


def _basis_parity(problem: SOLProblem):
    """(odd, even) boolean masks over the bases: φ(−x) = −φ(x), resp. φ(−x) = φ(x), at random x."""
    X = np.random.default_rng(0).uniform(-1.0, 1.0, (8, problem.n))   # fixed points: the mask is reproducible
    F = np.array([problem.phi(x).full().ravel() for x in X])
    Fm = np.array([problem.phi(-x).full().ravel() for x in X])
    tol = 1e-9 * (1.0 + np.abs(F))
    return np.all(np.abs(F + Fm) <= tol, axis=0), np.all(np.abs(F - Fm) <= tol, axis=0)


def early_columns(problem: SOLProblem, settings: SOLSettings):
    """The regressor mask of ``settings.early_model`` for ``problem`` (None for 'full').

    'linear': the columns x_i of W and 1·u_j of W_j (the linear model ẋ = A x + Σ b_j u_j).
    'odd': the columns of W whose basis is odd in x, and of W_j whose basis is even
    (so φ·u_j is odd in (x, u)): the model class of a plant with f(−x, −u) = −f(x, u).
    Shared by :class:`SOLController` and the generated C (:mod:`solcasadi.codegen`).
    """
    if settings.early_model == "full":
        return None
    pr = problem
    mask = np.zeros(pr.K, dtype=bool)
    if settings.early_model == "odd":
        odd, even = _basis_parity(pr)
        if not odd.any() or not even.any():
            raise ParameterError("early_model='odd' needs bases odd in x (for W) and bases even in x "
                                 "(for the u_j columns), e.g. x and 1; these bases have "
                                 f"{int(odd.sum())} odd and {int(even.sum())} even")
        mask[:pr.p] = odd                                # odd φ in W
        for j in range(pr.m):
            mask[pr.p * (j + 1):pr.p * (j + 2)] = even   # even φ·u_j in W_j
        return mask
    mask[pr.linear_indices] = True                      # x_i in W
    names = pr.bases.names
    if "1" not in names:
        raise ParameterError("early_model='linear' needs the constant basis 1 (for the u_j columns)")
    c = names.index("1")
    for j in range(pr.m):
        mask[pr.p * (j + 1) + c] = True                 # 1·u_j in W_j
    return mask


def _band_multisine(m: int, s: SOLSettings, amplitude, duration: float, seed) -> Multisine:
    """A multisine drawn from the settings' exploration band (``explore_fmin``..``explore_fmax``)."""
    return Multisine(m, amplitude, duration, seed=seed, f_min=s.explore_fmin, f_max=s.explore_fmax)


def episode_exploration(m: int, s: SOLSettings, episode: int) -> Multisine:
    """The exploration multisine of episode ``episode`` as :class:`SOLController` draws it.

    Episode 0 is the first (the controller's whole life without ``explore_episodes``):
    ``explore_amplitude``, seeded by ``seed``; a later one (``explore_episodes``):
    ``later_explore_amplitude``, seeded by (``seed``, episode).  Shared with the
    generated C (:mod:`solcasadi.codegen` bakes these).
    """
    if episode == 0:
        return _band_multisine(m, s, s.explore_amplitude, s.explore_time, s.seed)
    return _band_multisine(m, s, s.later_explore_amplitude, s.explore_time, [s.seed, episode])


class SOLController:
    """The online SOL controller.

    Parameters
    ----------
    problem : SOLProblem
        Bases, cost and reference.
    settings : SOLSettings, optional
        Tuning of the loop.
    P0 : array_like, shape (p, p), optional
        Initial P (default zeros, the paper's choice).
    native : bool, optional
        Compile the per-sample and per-update functions to native code (needs a C
        compiler; cached on disk, see :mod:`solcasadi.fastcall`).  Same results,
        several times faster; default False.

    Examples
    --------
    >>> ctrl = SOLController(problem, SOLSettings(explore_amplitude=0.5, explore_time=1.0))
    >>> for k in range(2000):
    ...     u = ctrl.step(x)          # x measured at t = k h
    ...     x = plant(x, u)           # anything: simulator or hardware
    """

    def __init__(self, problem: SOLProblem, settings: SOLSettings | None = None, P0=None,
                 native: bool = False):
        if not isinstance(problem, SOLProblem):
            raise ParameterError(f"problem must be a SOLProblem, got {type(problem).__name__}")
        self.problem = problem
        self.settings = settings or SOLSettings()
        s = self.settings
        p = problem.p
        if P0 is None:
            self.P0 = np.zeros((p, p))
        else:
            self.P0 = np.array(P0, dtype=float)
            if self.P0.shape != (p, p):
                raise DimensionError(f"P0 must have shape ({p}, {p}), got {self.P0.shape}")
            if not np.all(np.isfinite(self.P0)):
                raise ParameterError("P0 must be finite")
        self.identifier = OnlineIdentifier(problem.n, problem.K, s.capacity, s.threshold, s.min_samples,
                                           s.admit_tol, s.admit_floor, s.ridge,
                                           forget_tol=s.forget_tol, forget_after=s.forget_after,
                                           early_columns=self._early_columns(), early_samples=s.early_samples,
                                           prior_weight=s.prior_weight, decay_samples=s.decay_samples,
                                           **self._record_layout(native))
        self._smoother = SmoothedDifference(s.smooth_window, s.smooth_order) if s.derivative == "smoothed" else None
        if s.law_filter:
            from scipy.signal import savgol_coeffs
            self._law_c = savgol_coeffs(s.law_filter, 1, deriv=0, pos=s.law_filter - 1, use="dot")
        if s.admit_noise > 0:    # white-noise gain of the derivative sample (see admit_noise)
            self._noise_gain = (float(np.linalg.norm(np.diff(np.r_[0.0, self._smoother.c, 0.0])))
                                if self._smoother is not None else np.sqrt(2.0))
            self._d2 = np.zeros((s.capacity, problem.n))      # ring buffer of |second differences|
            self._d2_n = 0
        self._explore_from = None   # time of the last forgetting (restarts exploration)
        self._reexplore = _band_multisine(problem.m, s, s.explore_amplitude, s.forget_explore, s.seed + 1)
        self.explore = episode_exploration(problem.m, s, 0)
        self._episode = 0
        self._floor = None
        # One compiled call per sample (derivative pairing, Θ, prediction error) and one
        # per control update (all RK4 substeps of P, u, V and the stiffness bound).
        self.native = native
        self._sample = FastFunction(sample_function(problem, s.derivative, s.h), native)
        self._update = FastFunction(problem.stepper(s.p_substeps), native)
        self._finer: dict[int, FastFunction] = {}      # rare stiff updates: not worth compiling
        self._one: FastFunction | None = None           # one substep, looped for very stiff updates
        self._stiffness = FastFunction(problem.stiffness, native)
        self._xdot_zero = np.zeros(problem.n)
        self.learning = True        # identification on; False freezes the model
        self.adapt_P = True         # P-ODE on; False freezes P
        self.stats = ControllerStats()
        self.P = self.P0.copy()
        self._rho = None            # stiffness bound of the P-ODE from the last update
        self._t_total = 0.0
        self._warm_pending = False
        self.reset_episode()

    def _record_layout(self, native: bool) -> dict:
        """The database keeps (x, u, ẋ) per sample and rebuilds Θ·√w from (x, u) when needed
        (n + m + n reals a sample instead of K + n); a smoothed derivative's Θ is a mean of
        rows, not one Θ(x, u), so it keeps the rows."""
        if self.settings.derivative == "smoothed" or self.settings.decay_samples:
            return {}
        self._theta_row = FastFunction(self.problem.theta, native)
        return {"row": self._rebuild_row, "width": self.problem.n + self.problem.m}

    def _rebuild_row(self, record: np.ndarray) -> np.ndarray:
        """Θ(x, u)·√w of a stored record (x, u): the bits the sample was admitted with."""
        n = self.problem.n
        theta = self._theta_row(record[:n], record[n:])[0].ravel().copy()
        if self.settings.weight_sigma > 0:
            theta = theta * float(np.sqrt(self._row_weight(record[:n])))
        return theta

    def _row_weight(self, xs: np.ndarray) -> float:
        """Row weight exp(−‖x̃‖²/σ²) (or x̃ᵀQx̃/σ²) of a sample at the paired state xs."""
        s = self.settings
        d2 = xs @ self.problem.Q @ xs if s.weight_metric == "Q" else xs @ xs
        return float(np.exp(-d2 / s.weight_sigma ** 2))

    def _early_columns(self):
        """The regressor mask of ``early_model`` (None: all columns)."""
        return early_columns(self.problem, self.settings)

    # --- run-time API ---------------------------------------------------------
    @property
    def Xi(self) -> np.ndarray:
        """The identified coefficients [W, W_1, ..., W_m], shape (n, p(1+m))."""
        return self.identifier.Xi

    def reset_episode(self, reset_P: bool = False) -> None:
        """Start a new episode (a restart of the plant): keep database and model; P kept unless reset_P."""
        if reset_P:
            self.P = self.P0.copy()
            self._rho = None
            self._warm_pending = self.settings.p_warm_time > 0 and self.identifier.has_model
        s = self.settings
        if self._k_started():
            self._episode += 1
        if s.explore_episodes and self._episode > 0:    # drawn from the counter: also right after io.load
            self.explore = episode_exploration(self.problem.m, s, self._episode)
        if s.explore_floor > 0:
            self._floor = _band_multisine(self.problem.m, s, s.explore_floor, np.inf, [s.seed, self._episode, 1])
        self._k = 0
        self._prev_x = None
        self._prev_x2 = None
        self._law_buf = []
        self._u = np.zeros(self.problem.m)
        self._u_before = self._u.copy()     # the input held over the interval before the last
        self.V = 0.0
        self.last_error = float("nan")
        if getattr(self, "_smoother", None) is not None:
            self._smoother.reset()

    def break_derivative(self) -> None:
        """Form no derivative sample across the next step: call it when the measurement jumps
        (an angle wrapping at ±π, a sensor reset); the model, P and u are untouched."""
        self._prev_x = None
        self._prev_x2 = None
        if self._smoother is not None:
            self._smoother.reset()

    def _noise_floor(self, xt: np.ndarray) -> float:
        """k·‖ν̂‖ of ``admit_noise`` after taking this measurement's second difference into the estimate.

        Only second differences over two intervals with the same held input are
        used: a step of u is a kink in x whose second difference is h·Δẋ, not noise.
        """
        s = self.settings
        if self._prev_x2 is not None and np.array_equal(self._u, self._u_before):
            self._d2[self._d2_n % s.capacity] = np.abs(xt - 2 * self._prev_x + self._prev_x2)
            self._d2_n += 1
        if self._d2_n == 0:
            return 0.0
        sig = 1.4826 * np.median(self._d2[:min(self._d2_n, s.capacity)], axis=0) / np.sqrt(6.0)
        return float(s.admit_noise * self._noise_gain / s.h * np.linalg.norm(sig))

    def step(self, x, xdot=None) -> np.ndarray:
        """One sample: take the measured state, learn, and return the input to hold until the next sample.

        Parameters
        ----------
        x : array_like, shape (n,)
            The measured state at this sample.
        xdot : array_like, shape (n,), optional
            The measured derivative at this sample under the previous input;
            needed only with ``derivative='exact'``.

        Returns
        -------
        ndarray, shape (m,)
            The input u, always finite and within the problem's bounds.
        """
        pr, s = self.problem, self.settings
        x = self._check_vector("x", x)
        if xdot is not None:
            xdot = self._check_vector("xdot", xdot)
        xt = x - pr.x_ref
        u_held = self._u            # held over the interval that ends now (replaced, not mutated, below)
        floor = self._noise_floor(xt) if s.admit_noise > 0 and self._prev_x is not None else 0.0
        floor = max(floor, _ROUNDING_FLOOR * np.finfo(float).eps * float(np.linalg.norm(x)) / s.h)
        if s.law_filter:
            self._law_buf.append(xt)
            if len(self._law_buf) > s.law_filter:
                self._law_buf.pop(0)
        if self._prev_x is not None and self.learning:
            if xdot is None and s.derivative == "exact":
                derivative_sample("exact", self._prev_x, xt, s.h, None)   # raises the clear error
            theta, yd, err = self._sample(self._prev_x, xt, self._u,
                                          self._xdot_zero if xdot is None else xdot, self.identifier.Xi)
            theta, yd, err = theta.ravel(), yd.ravel(), float(err[0, 0])
            if self._smoother is not None:
                pair = self._smoother.push(theta.copy(), yd.copy())
                theta, yd = pair if pair is not None else (None, None)
                err = None                                   # of the smoothed pair: computed in observe
            if theta is not None and self.stats.samples % s.sample_every == 0:
                w, record = 1.0, None
                xs = xt if s.derivative == "exact" else (    # the paired state (as sample_function)
                    self._prev_x if s.derivative == "backward" else 0.5 * (self._prev_x + xt))
                if s.weight_sigma > 0:                       # row weight by closeness of the paired state
                    w = self._row_weight(xs)
                if self._smoother is None:
                    record = np.r_[xs, self._u]              # what the database keeps instead of Θ
                forgets = self.identifier.forgets
                _, self.last_error = self.identifier.observe(theta, yd, w, err=err, min_error=floor,
                                                             record=record)
                if self.identifier.forgets > forgets and s.forget_explore > 0:
                    self._explore_from = self._t_total     # re-excite while the new model forms
        if self._k % s.control_every == 0:
            changed = False
            if self.learning:
                first = not self.identifier.has_model
                changed = self.identifier.fit()
                if changed and first and s.p_warm_time > 0:
                    self._warm_pending = True
            xl = self._law_state(xt)
            if self._episode > 0 and self._k * s.h < s.probe_time:
                self._probe_update(changed)
            else:
                if self._warm_pending and self.adapt_P:
                    self._warm_start(xl)
                    changed = True          # P moved a long way: refresh the stiffness bound
                self._control_update(xl, changed)
        self._prev_x2, self._prev_x = self._prev_x, xt
        self._u_before = u_held
        self._k += 1
        self._t_total += s.h
        self.stats.samples += 1
        return self._u.copy()

    def _law_state(self, xt: np.ndarray) -> np.ndarray:
        """The state the law sees: xt, or its causal ``law_filter`` estimate once L samples are in."""
        L = self.settings.law_filter
        if not L or len(self._law_buf) < L:
            return xt
        return self._law_c @ np.array(self._law_buf)

    def _control_update(self, xt: np.ndarray, model_changed: bool) -> None:
        pr, s = self.problem, self.settings
        dt = s.control_every * s.h * s.p_speed
        Xi = self.identifier.Xi
        if self.adapt_P:
            P, u, V = self._advance_P(xt, Xi, dt, model_changed)
        else:
            P = self.P
            u = np.asarray(pr.control(xt, P, Xi)).ravel()
            V = float(pr.value(xt, P))
        self.P, self.V = P, V
        u = self._saturate(u + self._exploration())
        if not np.isfinite(u).all():
            self.stats.nonfinite_u += 1
            u = pr.saturate(np.zeros(pr.m))
        self._u = u
        self.stats.control_updates += 1

    def _k_started(self) -> bool:
        # True once this episode took a step (reset_episode before the first step is not a new episode)
        return getattr(self, "_k", 0) > 0

    def _probe_update(self, model_changed: bool) -> None:
        """An update of the probe phase: u is the exploration alone; P waits."""
        if model_changed:
            self._rho = None
        self._u = self._saturate(self._exploration())
        self.stats.control_updates += 1

    def _saturate(self, u: np.ndarray) -> np.ndarray:
        """The input bounds by the ``saturation`` law (clip or tanh)."""
        pr = self.problem
        return pr.saturate_tanh(u) if self.settings.saturation == "tanh" else pr.saturate(u)

    def _exploration(self) -> np.ndarray:
        s = self.settings
        t = self._k * s.h if (s.explore_episodes and self._episode > 0) else self._t_total
        e = self.explore(t)
        if self._floor is not None and t >= s.explore_time:
            e = e + self._floor(t)
        if self._explore_from is not None:
            e = e + self._reexplore(self._t_total - self._explore_from)
        return e

    def _warm_start(self, xt: np.ndarray) -> None:
        """Integrate the P-ODE for ``p_warm_time`` at the current state, in updates of ``p_warm_step``.

        Each update is an ordinary P update (stiffness-chosen RK4 substeps, the
        plausibility check, a reset to P₀ if it still fails).
        """
        s = self.settings
        self._warm_pending = False
        n_steps = max(1, int(np.ceil(s.p_warm_time / s.p_warm_step)))
        dt = s.p_warm_time / n_steps
        resets = self.stats.p_resets
        for k in range(n_steps):
            self.P, _, _ = self._advance_P(xt, self.identifier.Xi, dt, k == 0)
            if self.stats.p_resets > resets:
                self.stats.extra["warm_start_stopped"] = self.stats.extra.get("warm_start_stopped", 0) + 1
                break
        self.stats.extra["warm_starts"] = self.stats.extra.get("warm_starts", 0) + 1

    def _advance_P(self, xt, Xi, dt, model_changed):
        """RK4 of the P-ODE over dt with enough substeps for stability; if still implausible, retry finer, else reset P.

        The substeps come from the stiffness bound rho (``SOLProblem.stiffness``):
        RK4 is stable for dt/n · rho ≤ 2.5.  rho is returned by each update for the
        next one and recomputed when the model changes (an early model from few
        samples can make the P-ODE very stiff).  Without this, RK4 at 10 ms can
        overflow, or settle on a spurious fixed point of the RK4 map.
        """
        pr, s = self.problem, self.settings
        if model_changed or self._rho is None:
            self._rho = float(self._stiffness(xt, self.P, Xi)[0][0, 0])
        n = s.p_substeps
        need = dt * self._rho / _RK4_STABLE if np.isfinite(self._rho) else np.inf
        while n < need and n < _MAX_SUBSTEPS:
            n *= 2
        if n > s.p_substeps:
            self.stats.stiff_updates += 1
        for attempt in range(4):
            m = min(n * 4 ** attempt, _MAX_SUBSTEPS * 4)
            if m == s.p_substeps:
                Pn, u, V, rho = self._update(xt, self.P, Xi, dt)
            elif m <= _UNROLL_MAX:
                if m not in self._finer:
                    self._finer[m] = FastFunction(pr.stepper(m))
                Pn, u, V, rho = self._finer[m](xt, self.P, Xi, dt)
            else:
                # many substeps: loop one compiled substep instead of building a huge unrolled function
                if self._one is None:
                    self._one = FastFunction(pr.stepper(1), self.native)
                Pn = self.P
                for _ in range(m):
                    Pn, u, V, rho = self._one(xt, Pn, Xi, dt / m)
                    if not np.isfinite(Pn).all():
                        break
                    Pn = Pn.copy()
            if _plausible(Pn, s.p_limit):
                self._rho = float(rho[0, 0])
                return Pn.copy(), u.ravel().copy(), float(V[0, 0])
            self.stats.stiff_retries += 1
        self.stats.p_resets += 1
        P = self.P0.copy()
        self._rho = None
        return P, np.asarray(pr.control(xt, P, Xi)).ravel(), float(pr.value(xt, P))

    def _check_vector(self, name, v):
        n = self.problem.n
        try:
            a = np.asarray(v, dtype=float)
        except (TypeError, ValueError):
            raise ParameterError(f"{name} must be a numeric vector of length {n}, got {v!r}") from None
        if a.shape not in ((n,), (n, 1)):
            raise DimensionError(f"{name} must have shape ({n},), got {a.shape}")
        a = a.reshape(n)
        if not np.isfinite(a).all():
            raise ParameterError(f"{name} must be finite, got {a} (a sensor fault?); the controller state is unchanged")
        return a

    # --- reading the result -----------------------------------------------------
    def equations(self, precision: int = 3, latex: bool = False) -> list[str]:
        """The identified model, one readable equation per state (in x − x_ref)."""
        return equations(self.problem.bases, self.problem.m, self.Xi, precision, latex)

    def value_function(self, precision: int = 3, latex: bool = False) -> str:
        """The current V(x) = Φ'PΦ in readable form."""
        return value_function(self.problem.bases, self.P, precision, latex)

    def summary(self) -> dict:
        """Counters of the run so far (fits, database size, recoveries)."""
        st = self.stats
        return {
            "samples": st.samples, "control_updates": st.control_updates,
            "fits": self.identifier.fits, "rejected_fits": self.identifier.rejected_fits,
            "rejected_samples": self.identifier.rejected_samples,
            "database_size": self.identifier.db.size, "samples_admitted": self.identifier.db.total_added,
            "stiff_updates": st.stiff_updates, "stiff_retries": st.stiff_retries, "p_resets": st.p_resets,
            "nonfinite_u": st.nonfinite_u, "forgets": self.identifier.forgets,
        }
