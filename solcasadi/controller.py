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
from .identify import DERIVATIVES, OnlineIdentifier, derivative_sample
from .problem import SOLProblem
from .readable import equations, value_function

__all__ = ["SOLSettings", "SOLController"]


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
    derivative : {'midpoint', 'backward', 'exact'}
        How ẋ is obtained (see :func:`solcasadi.identify.derivative_sample`).
    admit_tol, admit_floor : float
        Admission rule of :class:`solcasadi.identify.OnlineIdentifier`.
    ridge : float
        Ridge weight of the regression (normalised columns).
    p_substeps : int
        RK4 steps of P per control update.
    p_speed : float
        P-ODE time per real second (1: the paper; >1 integrates P faster than real time).
    p_limit : float
        An update that makes max|P| exceed this (or non-finite) is rejected as stiff.
    explore_amplitude : float
        Peak of the multisine exploration added to u.
    explore_time : float
        Seconds of exploration from the controller's first step.
    seed : int
        Seed of the exploration signal.
    early_model : {'full', 'linear'}
        Which regressor columns the first fits use: all (default), or only the
        linear model ẋ = A x + Σ b_j u_j (columns x_i and 1·u_j), which is far
        better conditioned on the little data of the first second.
    early_samples : int
        Admitted samples (counted over all episodes) after which the fit uses
        every column (0, the default: never restricted).
    prior_weight : float
        Each refit is shrunk toward the previous model with this weight in
        normalised columns (0, the default: off).  See :func:`solcasadi.identify.stlsq`.
    weight_sigma : float
        Row weighting exp(−‖x̃‖²/σ²) of each sample in the regression, favouring
        data near the reference (0, the default: unweighted).
    p_warm_time : float
        When the first model appears (and at the start of a later episode whose
        P was reset), integrate the P-ODE this much P-time at the current state
        before computing u (0, the default: no warm start).
    p_warm_step : float
        RK4 step of that warm start.
    """

    h: float = 0.005
    control_every: int = 2
    threshold: float = 0.05
    capacity: int = 400
    min_samples: int = 50
    derivative: str = "midpoint"
    admit_tol: float = 0.01
    admit_floor: float = 1e-3
    ridge: float = 0.0
    p_substeps: int = 2
    p_speed: float = 1.0
    p_limit: float = 1e8
    explore_amplitude: float = 0.0
    explore_time: float = 0.0
    seed: int = 0
    early_model: str = "full"
    early_samples: int = 0
    prior_weight: float = 0.0
    weight_sigma: float = 0.0
    p_warm_time: float = 0.0
    p_warm_step: float = 0.02

    def __post_init__(self):
        checks = {
            "h": self.h > 0 and np.isfinite(self.h),
            "control_every": isinstance(self.control_every, int) and self.control_every >= 1,
            "threshold": self.threshold >= 0,
            "capacity": isinstance(self.capacity, int) and self.capacity >= 1,
            "min_samples": isinstance(self.min_samples, int) and 1 <= self.min_samples <= self.capacity,
            "derivative": self.derivative in DERIVATIVES,
            "admit_tol": self.admit_tol >= 0,
            "ridge": self.ridge >= 0,
            "p_substeps": isinstance(self.p_substeps, int) and self.p_substeps >= 1,
            "p_speed": self.p_speed > 0,
            "p_limit": self.p_limit > 0,
            "explore_amplitude": self.explore_amplitude >= 0,
            "explore_time": self.explore_time >= 0,
            "early_model": self.early_model in ("full", "linear"),
            "early_samples": isinstance(self.early_samples, int) and self.early_samples >= 0,
            "prior_weight": self.prior_weight >= 0,
            "weight_sigma": self.weight_sigma >= 0,
            "p_warm_time": self.p_warm_time >= 0,
            "p_warm_step": self.p_warm_step > 0,
        }
        bad = [k for k, ok in checks.items() if not ok]
        if bad:
            raise ParameterError(
                "invalid SOLSettings: " + ", ".join(f"{k}={getattr(self, k)!r}" for k in bad)
                + f" (derivative must be one of {DERIVATIVES}; early_model 'full' or 'linear'; integers >= 1 for counts; "
                  "min_samples <= capacity; others >= 0)")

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
    stiff_retries: int = 0          # P updates redone with smaller steps
    p_resets: int = 0               # P updates that failed even then: P reset to P0
    nonfinite_u: int = 0            # control values replaced by 0 because not finite
    extra: dict = field(default_factory=dict)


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

    Examples
    --------
    >>> ctrl = SOLController(problem, SOLSettings(explore_amplitude=0.5, explore_time=1.0))
    >>> for k in range(2000):
    ...     u = ctrl.step(x)          # x measured at t = k h
    ...     x = plant(x, u)           # anything: simulator or hardware
    """

    def __init__(self, problem: SOLProblem, settings: SOLSettings | None = None, P0=None):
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
                                           early_columns=self._early_columns(), early_samples=s.early_samples,
                                           prior_weight=s.prior_weight)
        self.explore = Multisine(problem.m, s.explore_amplitude, s.explore_time, seed=s.seed)
        self._update = problem.stepper(s.p_substeps)
        self.learning = True        # identification on; False freezes the model
        self.adapt_P = True         # P-ODE on; False freezes P
        self.stats = ControllerStats()
        self.P = self.P0.copy()
        self._t_total = 0.0
        self._warm_pending = False
        self.reset_episode()

    def _early_columns(self):
        """The regressor mask of ``early_model`` (None: all columns)."""
        if self.settings.early_model == "full":
            return None
        pr = self.problem
        mask = np.zeros(pr.K, dtype=bool)
        mask[pr.linear_indices] = True                      # x_i in W
        names = pr.bases.names
        if "1" not in names:
            raise ParameterError("early_model='linear' needs the constant basis 1 (for the u_j columns)")
        c = names.index("1")
        for j in range(pr.m):
            mask[pr.p * (j + 1) + c] = True                 # 1·u_j in W_j
        return mask

    # --- run-time API ---------------------------------------------------------
    @property
    def Xi(self) -> np.ndarray:
        """The identified coefficients [W, W_1, ..., W_m], shape (n, p(1+m))."""
        return self.identifier.Xi

    def reset_episode(self, reset_P: bool = False) -> None:
        """Start a new episode (a restart of the plant): keep database and model; P kept unless reset_P."""
        if reset_P:
            self.P = self.P0.copy()
            self._warm_pending = self.settings.p_warm_time > 0 and self.identifier.has_model
        self._k = 0
        self._prev_x = None
        self._u = np.zeros(self.problem.m)
        self.V = 0.0
        self.last_error = float("nan")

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
        if self._prev_x is not None and self.learning:
            xs, yd = derivative_sample(s.derivative, self._prev_x, xt, s.h, xdot)
            theta = np.asarray(pr.theta(xs, self._u)).ravel()
            w = float(np.exp(-xs @ xs / s.weight_sigma ** 2)) if s.weight_sigma > 0 else 1.0
            _, self.last_error = self.identifier.observe(theta, yd, w)
        if self._k % s.control_every == 0:
            if self.learning:
                first = not self.identifier.has_model
                if self.identifier.fit() and first and s.p_warm_time > 0:
                    self._warm_pending = True
            if self._warm_pending and self.adapt_P:
                self._warm_start(xt)
            self._control_update(xt)
        self._prev_x = xt
        self._k += 1
        self._t_total += s.h
        self.stats.samples += 1
        return self._u.copy()

    def _control_update(self, xt: np.ndarray) -> None:
        pr, s = self.problem, self.settings
        dt = s.control_every * s.h * s.p_speed
        Xi = self.identifier.Xi
        if self.adapt_P:
            P, u, V = self._advance_P(xt, Xi, dt)
        else:
            P = self.P
            u = np.asarray(pr.control(xt, P, Xi)).ravel()
            V = float(pr.value(xt, P))
        self.P, self.V = P, V
        u = pr.saturate(u + self.explore(self._t_total))
        if not np.all(np.isfinite(u)):
            self.stats.nonfinite_u += 1
            u = pr.saturate(np.zeros(pr.m))
        self._u = u
        self.stats.control_updates += 1

    def _warm_start(self, xt: np.ndarray) -> None:
        """Integrate the P-ODE for ``p_warm_time`` at the current state (RK4 steps of ``p_warm_step``)."""
        pr, s = self.problem, self.settings
        self._warm_pending = False
        n_steps = max(1, int(np.ceil(s.p_warm_time / s.p_warm_step)))
        dt = s.p_warm_time / n_steps
        P = self.P
        for _ in range(n_steps):
            Pn = pr.rk4(xt, P, self.identifier.Xi, dt).full()
            if not np.all(np.isfinite(Pn)) or np.abs(Pn).max(initial=0.0) > s.p_limit:
                self.stats.extra["warm_start_stopped"] = self.stats.extra.get("warm_start_stopped", 0) + 1
                break
            P = Pn
        self.P = P
        self.stats.extra["warm_starts"] = self.stats.extra.get("warm_starts", 0) + 1

    def _advance_P(self, xt, Xi, dt):
        """RK4 of the P-ODE over dt; if the step overflows (stiff early model), retry finer, else reset P."""
        pr, s = self.problem, self.settings
        for attempt in range(4):
            f = self._update if attempt == 0 else pr.stepper(s.p_substeps * 4 ** attempt)
            Pn, u, V = f(xt, self.P, Xi, dt)
            Pn = Pn.full()
            if np.all(np.isfinite(Pn)) and np.abs(Pn).max(initial=0.0) <= s.p_limit:
                return Pn, u.full().ravel(), float(V)
            self.stats.stiff_retries += 1
        self.stats.p_resets += 1
        P = self.P0.copy()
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
        if not np.all(np.isfinite(a)):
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
            "database_size": self.identifier.db.size, "samples_admitted": self.identifier.db.total_added,
            "stiff_retries": st.stiff_retries, "p_resets": st.p_resets, "nonfinite_u": st.nonfinite_u,
        }
