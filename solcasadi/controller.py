"""SOLController: set up once, then ``u = ctrl.step(x)`` every sample.

The controller owns P, the identified model Ξ and the database.  It knows
nothing of the plant: put it in any loop (our simulator, someone else's, real
hardware) and call :meth:`SOLController.step` once per sample period ``h``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from . import validate
from .validate import all_finite as _all_finite
from .exceptions import ArgumentError, BasisError, DimensionError, ParameterError
from .exploration import Multisine
from .fastcall import FastFunction
from .prior import as_projection
from .identify import OnlineIdentifier, SmoothedDifference, derivative_sample, sample_function
from .problem import SOLProblem
from .pupdate import PUpdate
from .sampled import SampledUpdate
from .readable import equations, value_function
from .settings import DecayingDatabase, SampledData, Smoothed, SOLSettings

__all__ = ["SOLController", "ControllerStats", "model_class_columns", "later_class_columns", "episode_exploration"]


@dataclass
class ControllerStats:
    """Counters of what the controller had to do."""

    samples: int = 0
    control_updates: int = 0
    stiff_updates: int = 0          # P updates that needed more RK4 substeps than p_update.substeps
    capped_updates: int = 0         # P updates whose P-time p_max_substeps capped (stiff interval)
    stiff_retries: int = 0          # P updates redone with smaller steps after an implausible result
    p_resets: int = 0               # P updates that failed even then: P reset to P0
    nonfinite_u: int = 0            # control values replaced by 0 because not finite
    extra: dict = field(default_factory=dict)


#: A derivative sample's rounding: (x_k − x_{k−1})/h carries up to about 2·eps·|x|/h per state
#: (x and x − x_ref each rounded); twice that is the error below which a sample is not admitted.
#: In double it is ~1e-15·|x|/h, far under admit_tol·admit_floor; in the generated C's float
#: build (eps 1.2e-7) it keeps the rounding noise of a plant at rest out of the database.
_ROUNDING_FLOOR = 4.0
_EPS = float(np.finfo(float).eps)       # looked up once: np.finfo costs microseconds a call


def _basis_parity(problem: SOLProblem):
    """(odd, even) boolean masks over the bases: φ(−x) = −φ(x), resp. φ(−x) = φ(x), at random x."""
    X = np.random.default_rng(0).uniform(-1.0, 1.0, (8, problem.n))   # fixed points: the mask is reproducible
    F = np.array([problem.phi(x).full().ravel() for x in X])
    Fm = np.array([problem.phi(-x).full().ravel() for x in X])
    tol = 1e-9 * (1.0 + np.abs(F))
    return np.all(np.abs(F + Fm) <= tol, axis=0), np.all(np.abs(F - Fm) <= tol, axis=0)


def model_class_columns(problem: SOLProblem, settings: SOLSettings):
    """The regressor mask of ``settings.identification.model_class`` for ``problem`` (None: every column).

    'linear': the columns x_i of W and 1·u_j of W_j (the linear model ẋ = A x + Σ b_j u_j).
    'odd': the columns of W whose basis is odd in x, and of W_j whose basis is even
    (so φ·u_j is odd in (x, u)): the model class of a plant with f(−x, −u) = −f(x, u).
    'full': every column.  With the problem's ``invariant_states`` every class also
    leaves out the columns (in W and every W_j) whose basis depends on one of those
    states, so the model cannot put weight on a state the plant ignores.
    Shared by :class:`SOLController` and the generated C (:mod:`solcasadi.codegen`).
    """
    mask, keep = _class_columns(problem, settings), later_class_columns(problem, settings)
    if keep is None:
        return mask
    return keep if mask is None else mask & keep


def later_class_columns(problem: SOLProblem, settings: SOLSettings):
    """The mask of the fits after ``identification.model_class_until`` admitted samples (None: every column).

    The full class, less the columns of the problem's ``invariant_states`` (as
    :func:`model_class_columns`).  Shared with the generated C.
    """
    if not problem.invariant_states:
        return None
    return np.tile(~problem.invariant_bases(), 1 + problem.m)


def _class_columns(problem: SOLProblem, settings: SOLSettings):
    model_class = settings.identification.model_class
    if model_class == "full":
        return None
    pr = problem
    mask = np.zeros(pr.K, dtype=bool)
    if model_class == "odd":
        odd, even = _basis_parity(pr)
        if not odd.any() or not even.any():
            raise ParameterError("model_class='odd' needs bases odd in x (for W) and bases even in x "
                                 "(for the u_j columns), e.g. x and 1; these bases have "
                                 f"{int(odd.sum())} odd and {int(even.sum())} even")
        mask[:pr.p] = odd                                # odd φ in W
        for j in range(pr.m):
            mask[pr.p * (j + 1):pr.p * (j + 2)] = even   # even φ·u_j in W_j
        return mask
    mask[pr.linear_indices] = True                      # x_i in W
    names = pr.bases.names
    if "1" not in names:
        raise ParameterError("model_class='linear' needs the constant basis 1 (for the u_j columns)")
    c = names.index("1")
    for j in range(pr.m):
        mask[pr.p * (j + 1) + c] = True                 # 1·u_j in W_j
    return mask


def episode_exploration(m: int, s: SOLSettings, episode: int) -> Multisine:
    """The exploration multisine of episode ``episode`` as :class:`SOLController` draws it.

    Episode 0 is the first (the controller's whole life without
    ``exploration.every_episode``): seeded by ``seed``; a later one: the same peak,
    seeded by (``seed``, episode).  Shared with the generated C
    (:mod:`solcasadi.codegen` bakes these).
    """
    e = s.exploration
    return Multisine(m, e.amplitude, e.time, seed=s.seed if episode == 0 else [s.seed, episode],
                     f_min=e.f_min, f_max=e.f_max)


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
    prior : callable or ProjectedPrior, optional
        A nominal model of the plant, possibly wrong: ``prior(x, u) -> ẋ`` in
        CasADi (the signature of ``System.dynamics``), projected onto the model
        class over ``prior_box`` (:func:`solcasadi.prior.project_prior`), or a
        projection made beforehand.  The controller then acts on it from the
        first sample: Ξ starts at its Ξ₀, P integrates from t = 0 (and the warm
        start ``p_update.warm_time`` is taken there), and every fit is drawn
        towards Ξ₀ (:meth:`solcasadi.identify.OnlineIdentifier.fit`).  None (the
        default): the method without a prior.
    prior_box : (low, high), optional
        The box of states a callable ``prior`` is projected over (absolute x;
        default x_ref ± 1).  :class:`~solcasadi.System` passes its own
        (:func:`solcasadi.prior.prior_box`).

    Examples
    --------
    >>> from solcasadi.settings import Exploration
    >>> ctrl = SOLController(problem, SOLSettings(exploration=Exploration(amplitude=0.5, time=1.0)))
    >>> for k in range(2000):
    ...     u = ctrl.step(x)          # x measured at t = k h
    ...     x = plant(x, u)           # anything: simulator or hardware
    """

    def __init__(self, problem: SOLProblem, settings: SOLSettings | None = None, P0=None,
                 native: bool = False, prior=None, prior_box=None):
        if not isinstance(problem, SOLProblem):
            raise ArgumentError(f"problem must be a SOLProblem, got {type(problem).__name__}")
        if settings is not None and not isinstance(settings, SOLSettings):
            raise ArgumentError(f"settings must be a SOLSettings, got {type(settings).__name__}"
                                + ("; build one with SOLSettings.from_dict(your_dict)" if isinstance(settings, dict)
                                   else ""))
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
        ident = s.identification
        columns = model_class_columns(problem, s)
        self.prior = as_projection(problem, prior, prior_box, columns)
        self.identifier = OnlineIdentifier(problem.n, problem.K, ident, s.database,
                                           columns=columns,
                                           later_columns=later_class_columns(problem, s),
                                           prior=self.prior, **self._record_layout(native))
        if problem.input_gain_vanishes():
            raise BasisError(f"bases: every basis is 0 at the reference (Φ(x_ref) = 0, bases "
                             f"[{', '.join(problem.bases.names)}]), so the learned input gain W_jΦ(x) "
                             f"vanishes there and u cannot act; add B.constant({problem.n}) to the bases")
        d = s.derivative
        self._smoother = SmoothedDifference(d.window, d.order) if isinstance(d, Smoothed) else None
        L = s.control.state_filter
        if L > 1:
            from scipy.signal import savgol_coeffs
            self._law_c = savgol_coeffs(L, 1, deriv=0, pos=L - 1, use="dot")
        if ident.admit_noise > 0:    # white-noise gain of the derivative sample (see admit_noise)
            self._noise_gain = (float(np.linalg.norm(np.diff(np.r_[0.0, self._smoother.c, 0.0])))
                                if self._smoother is not None else np.sqrt(2.0))
            self._d2 = np.zeros((s.database.capacity, problem.n))      # ring buffer of |second differences|
            self._d2_n = 0
        self._explore_from = None   # time of the last forgetting (restarts exploration)
        forget = ident.forgetting
        self._reexplore = Multisine(problem.m, s.exploration.amplitude,
                                    0.0 if forget is None else forget.explore_time, seed=s.seed + 1,
                                    f_min=s.exploration.f_min, f_max=s.exploration.f_max)
        self.explore = episode_exploration(problem.m, s, 0)
        self._episode = 0
        # One compiled call per sample (derivative pairing, Θ, prediction error, the norms and
        # the sample-limit test of the admission rule); the P update is one call per control update.
        self.native = native
        self._sample = FastFunction(sample_function(problem, d.kind, s.h), native, flat=True)
        if isinstance(s.p_update, SampledData):     # same calls as PUpdate, plus the law at a given P
            self._pupdate = SampledUpdate(problem, s.control_every * s.h, self.P0, native)
        else:
            self._pupdate = PUpdate(problem, s.p_update, self.P0, native)
        self._xdot_zero = np.zeros(problem.n)
        # per-sample shortcuts that give the same bits: x − 0 is x, and clipping to ±inf is the identity
        self._zero_ref = not np.any(problem.x_ref)
        self._unbounded = not (np.isfinite(problem.u_min).any() or np.isfinite(problem.u_max).any())
        self.exploring = False      # whether the input now held carries exploration
        self.learning = True        # identification on; False freezes the model
        self.adapt_P = True         # P-ODE on; False freezes P
        self.stats = ControllerStats()
        self.P = self.P0.copy()
        self._rho = None            # stiffness bound of the P-ODE from the last update
        self._t_total = 0.0
        self._warm_pending = self.prior is not None and s.p_update.warm_time > 0   # on the prior, at t = 0
        self._warm_progress = (0.0, 0)   # (P-time covered, updates) of the warm start under way
        self._model_changed = False  # a fit since the last control update (its P update recomputes ρ)
        self.reset_episode()

    @property
    def has_model(self) -> bool:
        """Whether the law acts on a model: a prior's projection, or a first fit accepted."""
        return self.prior is not None or self.identifier.has_model

    def _record_layout(self, native: bool) -> dict:
        """The database keeps (x, u, ẋ) per sample and rebuilds Θ·√w from (x, u) when needed
        (n + m + n reals a sample instead of K + n); a smoothed derivative's Θ is a mean of
        rows, not one Θ(x, u), so it keeps the rows."""
        s = self.settings
        if isinstance(s.derivative, Smoothed) or isinstance(s.database, DecayingDatabase):
            return {}
        self._theta_row = FastFunction(self.problem.theta, native, flat=True)
        return {"row": self._rebuild_row, "width": self.problem.n + self.problem.m}

    def _rebuild_row(self, record: np.ndarray) -> np.ndarray:
        """Θ(x, u)·√w of a stored record (x, u): the bits the sample was admitted with."""
        n = self.problem.n
        theta = self._theta_row(record[:n], record[n:])[0].copy()
        if self.settings.identification.row_weight is not None:
            theta = theta * float(np.sqrt(self._row_weight(record[:n])))
        return theta

    def _row_weight(self, xs: np.ndarray) -> float:
        """Row weight exp(−x̃ᵀQx̃/σ²) of a sample at the paired state xs."""
        sigma = self.settings.identification.row_weight
        return float(np.exp(-(xs @ self.problem.Q @ xs) / sigma ** 2))

    # --- run-time API ---------------------------------------------------------
    @property
    def Xi(self) -> np.ndarray:
        """The identified coefficients [W, W_1, ..., W_m], shape (n, p(1+m))."""
        return self.identifier.Xi

    def reset_episode(self, reset_P: bool = False) -> None:
        """Start a new episode (a restart of the plant): keep database and model; P kept unless reset_P."""
        s = self.settings
        if reset_P:
            self.P = self.P0.copy()
            self._rho = None
            self._warm_pending = s.p_update.warm_time > 0 and self.has_model
            self._warm_progress = (0.0, 0)
        if self._k_started():
            self._episode += 1
        if s.exploration.every_episode and self._episode > 0:    # drawn from the counter: also after io.load
            self.explore = episode_exploration(self.problem.m, s, self._episode)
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
        cap = s.database.capacity
        if self._prev_x2 is not None and np.array_equal(self._u, self._u_before):
            self._d2[self._d2_n % cap] = np.abs(xt - 2 * self._prev_x + self._prev_x2)
            self._d2_n += 1
        if self._d2_n == 0:
            return 0.0
        sig = 1.4826 * np.median(self._d2[:min(self._d2_n, cap)], axis=0) / np.sqrt(6.0)
        return float(s.identification.admit_noise * self._noise_gain / s.h * np.linalg.norm(sig))

    def step(self, x, xdot=None) -> np.ndarray:
        """One sample: take the measured state, learn, and return the input to hold until the next sample.

        Parameters
        ----------
        x : array_like, shape (n,)
            The measured state at this sample.
        xdot : array_like, shape (n,), optional
            The measured derivative at this sample under the previous input;
            needed only with a :class:`~solcasadi.settings.Measured` derivative.

        Returns
        -------
        ndarray, shape (m,)
            The input u, always finite and within the problem's bounds.
        """
        pr, s = self.problem, self.settings
        x = self._check_vector("x", x)
        if self.stats.samples == 0 and self.learning:
            self._refuse_if_never_acts()
        if xdot is not None:
            xdot = self._check_vector("xdot", xdot)
        xt = x if self._zero_ref else x - pr.x_ref        # x is a fresh copy (_check_vector)
        kind = s.derivative.kind
        u_held = self._u            # held over the interval that ends now (replaced, not mutated, below)
        noisy = s.identification.admit_noise > 0
        floor = self._noise_floor(xt) if noisy and self._prev_x is not None else 0.0
        L = s.control.state_filter
        if L > 1:
            self._law_buf.append(xt)
            if len(self._law_buf) > L:
                self._law_buf.pop(0)
        if self._prev_x is not None and self.learning:
            if xdot is None and kind == "exact":
                derivative_sample("exact", self._prev_x, xt, s.h, None)   # raises the clear error
            theta, yd, err, xs, yd_norm, x_norm, in_limits = self._sample(   # xs: the paired state
                self._prev_x, xt, self._u, self._xdot_zero if xdot is None else xdot, self.identifier.Xi, x)
            err, yd_norm, in_limits = float(err[0]), float(yd_norm[0]), bool(in_limits[0])
            # Python floats: |x| near the double's limit gives an infinite floor, without a warning
            floor = max(floor, _ROUNDING_FLOOR * _EPS * float(x_norm[0]) / s.h)
            if self._smoother is not None:
                pair = self._smoother.push(theta.copy(), yd.copy())
                theta, yd = pair if pair is not None else (None, None)
                err = yd_norm = in_limits = None             # of the smoothed pair: computed in observe
            if theta is not None:
                w, record = 1.0, None
                if s.identification.row_weight is not None:  # row weight by closeness of the paired state
                    w = self._row_weight(xs)
                if self._smoother is None:
                    record = (xs, self._u)      # what the database keeps instead of Θ (joined if admitted)
                forgets = self.identifier.forgets
                _, self.last_error = self.identifier.observe(theta, yd, w, err=err, xdot_norm=yd_norm,
                                                             in_limits=in_limits, min_error=floor,
                                                             record=record)
                forget = s.identification.forgetting
                if self.identifier.forgets > forgets and forget is not None and forget.explore_time > 0:
                    self._explore_from = self._t_total     # re-excite while the new model forms
        if self._k % s.control_every == 0:
            changed, self._model_changed = self._model_changed, False
            xl = self._law_state(xt)
            if self._warm_pending and self.adapt_P:
                self._warm_start(xl)
                changed = True          # P moved a long way: refresh the stiffness bound
            self._control_update(xl, changed)
        fit_sample = (self._k + 1) % s.control_every == 0
        if self.learning and (fit_sample or self.identifier.fitting):
            # the fit for the next control update, on the samples so far: at the sample before it, so
            # that one call does not pay for both the fit and the P update (control_every > 1); a fit
            # larger than identify.FIT_BUDGET goes on over the next samples
            first = not self.identifier.has_model
            if self.identifier.fit(start=fit_sample):
                self._model_changed = True
                if first and s.p_update.warm_time > 0:
                    self._warm_pending = True
        self._prev_x2, self._prev_x = self._prev_x, xt
        self._u_before = u_held
        self._k += 1
        self._t_total += s.h
        self.stats.samples += 1
        return self._u.copy()

    def _refuse_if_never_acts(self) -> None:
        """Raise if u ≡ 0 is certain: no model of the input gain (W_j = 0) and nothing else that moves u.

        The law is linear in W_j, so with W_j = 0 it gives u = 0; the samples then
        carry no information on W_j, which stays 0 for the whole run.
        """
        pr, s = self.problem, self.settings
        e, forget = s.exploration, s.identification.forgetting
        explores = (e.amplitude > 0 and e.time > 0) or (forget is not None and forget.explore_time > 0
                                                       and e.amplitude > 0)
        if explores or np.any(self.Xi[:, pr.p:]) or np.any(pr.saturate(np.zeros(pr.m))):
            return
        raise ParameterError(
            f"exploration.amplitude={e.amplitude!r}, exploration.time={e.time!r}: without exploration "
            "the input gain W_j starts at 0, so u = 0 at every step and W_j is never learned; set "
            "exploration.amplitude > 0 and exploration.time > 0, e.g. settings from "
            "solcasadi.suggest_settings(problem, h)")

    def _law_state(self, xt: np.ndarray) -> np.ndarray:
        """The state the law sees: xt, or its causal ``state_filter`` estimate once L samples are in."""
        L = self.settings.control.state_filter
        if L == 1 or len(self._law_buf) < L:
            return xt
        return self._law_c @ np.array(self._law_buf)

    def _control_update(self, xt: np.ndarray, model_changed: bool) -> None:
        pr, s = self.problem, self.settings
        dt = s.control_every * s.h * s.p_update.speed
        Xi = self.identifier.Xi
        if self.adapt_P and not (s.p_update.hold_until_model and not self.has_model):
            P, u, V = self._advance_P(xt, Xi, dt, model_changed)
        else:
            P = self.P
            u = np.asarray(self._law(xt, P, Xi)).ravel()
            V = float(pr.value(xt, P))
        self.P, self.V = P, V
        u = self._saturate(u + self._exploration())
        if not _all_finite(u):
            self.stats.nonfinite_u += 1
            u = pr.saturate(np.zeros(pr.m))
        self._u = u
        self.stats.control_updates += 1

    def _law(self, xt, P, Xi):
        """The control law at a given P: −R⁻¹g'PΦ, or the sampled-data form's −K(P)Φ."""
        return self._pupdate.control(xt, P, Xi)

    def _k_started(self) -> bool:
        # True once this episode took a step (reset_episode before the first step is not a new episode)
        return getattr(self, "_k", 0) > 0

    def _saturate(self, u: np.ndarray) -> np.ndarray:
        """The input bounds by the ``control.saturation`` law (clip or tanh)."""
        pr = self.problem
        if self.settings.control.saturation == "tanh":
            return pr.saturate_tanh(u)
        return u if self._unbounded else pr.saturate(u)

    def _exploration(self) -> np.ndarray:
        s = self.settings
        t = self._k * s.h if (s.exploration.every_episode and self._episode > 0) else self._t_total
        e = self.explore(t)
        if self._explore_from is not None:
            e = e + self._reexplore(self._t_total - self._explore_from)
        self.exploring = any(e.tolist())      # recorded by simulate, shaded in the figures
        return e

    def _warm_start(self, xt: np.ndarray) -> None:
        """Integrate the P-ODE for ``p_update.warm_time`` at the current state, in ordinary updates.

        Each update is an ordinary P update (:meth:`solcasadi.pupdate.PUpdate.warm_start`:
        the plausibility check, a reset to P₀ that stops the warm start).  A control update runs at
        most :attr:`~solcasadi.pupdate.PUpdate.warm_chunk` of them; a longer warm start goes on at
        the following control updates, at the state of each.
        """
        pu = self.settings.p_update
        self.P, self._rho, stopped, progress = self._pupdate.warm_start(
            xt, self.P, self.identifier.Xi, pu.warm_time, getattr(pu, "warm_step", None), self.stats,
            self._warm_progress, getattr(self._pupdate, "warm_chunk", None))
        self._warm_pending = progress is not None
        self._warm_progress = progress or (0.0, 0)
        if self._warm_pending:
            return
        if stopped:
            self.stats.extra["warm_start_stopped"] = self.stats.extra.get("warm_start_stopped", 0) + 1
        self.stats.extra["warm_starts"] = self.stats.extra.get("warm_starts", 0) + 1

    def _advance_P(self, xt, Xi, dt, model_changed):
        """One P update; the stiffness bound is kept for the next update and recomputed when the
        model changed."""
        P, u, V, self._rho = self._pupdate.advance(xt, self.P, Xi, dt, None if model_changed else self._rho,
                                                    self.stats)
        return P, u, V

    def _check_vector(self, name, v):
        a = validate.vector(name, v, self.problem.n, finite=False)
        if not _all_finite(a):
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
            "stiff_updates": st.stiff_updates, "capped_updates": st.capped_updates, "stiff_retries": st.stiff_retries, "p_resets": st.p_resets,
            "nonfinite_u": st.nonfinite_u, "forgets": self.identifier.forgets,
            "identified_time_scale": self.identified_time_scale(),
        }

    def identified_time_scale(self) -> float | None:
        """The time scale τ of the identified model at x_ref, in seconds (None before the first fit).

        :func:`solcasadi.suggest.time_scale_of` on A = W ∂Φ/∂x(x_ref) and
        B = [W_j Φ(x_ref)]: the rule a :class:`~solcasadi.System` applies to its true
        plant.  For a plant without a ``System`` it is the number to pass as
        ``suggest_settings(problem, h, time_scale=...)`` when the time scale the
        settings assumed was wrong.
        """
        if self.identifier.fits == 0:
            return None
        from .suggest import time_scale_of
        pr = self.problem
        xr = pr.x_ref
        phi = np.asarray(pr.phi(xr), float).ravel()
        G = np.asarray(pr.dphi(xr), float)
        Xi = np.asarray(self.Xi, float)
        A = Xi[:, :pr.p] @ G
        B = np.column_stack([Xi[:, pr.p * (j + 1):pr.p * (j + 2)] @ phi for j in range(pr.m)])
        return time_scale_of(A, B, pr.Q, pr.r, pr.gamma)

    # --- a learned controller, frozen -------------------------------------------
    def freeze(self) -> "SOLController":
        """A frozen copy: the learned policy, to run again from any x₀.

        The copy has this controller's model Ξ, P, database, settings and
        counters, with identification and the P-ODE off (``learning`` and
        ``adapt_P`` False) and no exploration signal: it applies the control law
        of the learned P and model, within the input bounds, and nothing else.
        It starts a new episode; call
        :meth:`reset_episode` between runs.  This controller is left untouched
        and may go on learning.

        Returns
        -------
        SOLController
            The frozen copy (its ``frozen`` is True).

        Examples
        --------
        >>> policy = ctrl.freeze()
        >>> u = policy.step(x)        # same Ξ and P after any number of steps
        """
        import copy
        # compiled functions are shared (stateless) but get buffers of their own; the problem
        # and the settings are immutable, and the P update is never called by the copy (adapt_P
        # is off), so it is shared; everything else (database, P, counters) is copied
        fast = [v for v in vars(self).values() if isinstance(v, FastFunction)]
        memo = {id(f): f.copy() for f in fast}
        memo[id(self.problem)], memo[id(self.settings)] = self.problem, self.settings
        memo[id(self._pupdate)] = self._pupdate
        new = copy.deepcopy(self, memo)
        new.__class__ = _FrozenController
        new.learning = new.adapt_P = False
        new.reset_episode()
        return new

    @property
    def frozen(self) -> bool:
        """Whether this controller is a :meth:`freeze` copy (no learning, no P-ODE, no exploration)."""
        return False


class _FrozenController(SOLController):
    """A copy made by :meth:`SOLController.freeze`: the same controller, never exploring."""

    def _exploration(self) -> np.ndarray:
        self.exploring = False
        return np.zeros(self.problem.m)

    @property
    def frozen(self) -> bool:
        return True
