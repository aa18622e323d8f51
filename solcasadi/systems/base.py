"""The interface of a benchmark system: plant, bases, cost, sets and settings.

A :class:`System` bundles what the paper's Section 4 fixes for one example
(the plant equations, Φ, Q, R) with what a run needs and the paper leaves
implicit, each documented per system: the discount γ, the initial set the
seeded x₀ is drawn from, the domain D, the regulation tolerance, the run length,
the number of episodes and the tuning of the online loop (:class:`SOLSettings`).
A system written without settings gets :func:`solcasadi.suggest_settings` for
its problem, sample period, bounds and time scale.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from typing import Callable

import casadi as ca
import numpy as np

from ..bases import Bases
from ..controller import SOLController
from ..settings import SOLSettings
from .. import validate
from ..exceptions import ArgumentError, DimensionError, ParameterError, SystemFileError
from ..fastcall import native_available
from ..lqr import LQRController, linearize, lqr_gain
from ..prior import prior_box
from ..problem import SOLProblem
from ..simulate import Plant

__all__ = ["System"]


@dataclass
class System:
    """One benchmark.

    Attributes
    ----------
    name : str
    n, m : int
    dynamics : callable (x: SX, u: SX) -> SX
        The true plant ẋ = f(x, u), written in CasADi.
    make_bases : callable () -> Bases
        The paper's Φ.
    Q : ndarray, shape (n, n)
    R : ndarray, shape (m,)
        Diagonal of the input weight.
    gamma : float
    x_ref : ndarray
    initial_low, initial_high : ndarray
        The box x₀ is drawn from (uniformly, with the seed).
    domain_low, domain_high : ndarray
        The box D; a run stops when it leaves D.
    tolerance : float
        ‖x − x_ref‖ below this counts as at the reference.
    duration : float
        Run length in seconds.
    episodes : int
        Default number of learning episodes.
    settings : SOLSettings or None
        The tuning of the online loop.  None (the default): the suggested
        settings of :func:`solcasadi.suggest_settings` for this system's
        problem, ``h``, bounds, ``time_scale`` (or its estimate), ``episodes``
        and :meth:`initial_deviation`, filled in at
        construction (to re-derive them after changing one of those with
        :func:`dataclasses.replace`, pass ``settings=None`` too).
    u_min, u_max : ndarray or None
        Input bounds (None: unbounded).
    reset_P : bool
        Whether later episodes restart P from P₀ (True) or keep it.
    notes : str
        Documentation of the choices above.
    state_names, state_units : sequence of str, optional
        Names and units of the states, for figures (default ``x1``, ``x2``, ... without units).
    input_names, input_units : sequence of str, optional
        Names and units of the inputs (default ``u`` or ``u1``, ``u2``, ...).
    paper_x0 : list
        The initial states the paper's figures start from (documentation, tests).
    h : float or None
        Sample period in seconds.  None (the default): ``settings.h`` when
        settings are given, else τ/50 (τ the time scale below).  Given
        together with settings, it must equal ``settings.h``.
    time_scale : float or None
        A rough time constant τ of the plant in seconds, for the suggested
        settings (None: :meth:`estimated_time_scale`, from the linearisation).
    invariant_states : tuple of int
        States the dynamics do not depend on, passed to :class:`SOLProblem`
        (the identification leaves out the columns of bases that depend on them;
        default none).
    prior : callable (x: SX, u: SX) -> SX, optional
        A nominal model of the plant, possibly wrong, with the signature of
        ``dynamics``: the controller acts on its projection onto Φ from the first
        sample and corrects it with data (``SOLController(prior=...)``, projected
        over :meth:`prior_box`).  None (the default): the method without a prior.
    parameters : dict, optional
        The physical parameters of ``dynamics`` when it takes them as
        ``dynamics(x, u, params)`` (every benchmark does): what
        :func:`solcasadi.prior.scaled_prior` scales to draw a wrong prior.
    """

    name: str
    n: int
    m: int
    dynamics: Callable[[ca.SX, ca.SX], ca.SX]
    make_bases: Callable[[], Bases]
    Q: np.ndarray
    R: np.ndarray
    gamma: float
    x_ref: np.ndarray
    initial_low: np.ndarray
    initial_high: np.ndarray
    domain_low: np.ndarray
    domain_high: np.ndarray
    tolerance: float
    duration: float
    episodes: int = 1
    settings: SOLSettings | None = None
    u_min: np.ndarray | None = None
    u_max: np.ndarray | None = None
    reset_P: bool = True
    notes: str = ""
    paper_x0: list = field(default_factory=list)
    state_names: tuple | None = None
    state_units: tuple | None = None
    input_names: tuple | None = None
    input_units: tuple | None = None
    h: float | None = None
    time_scale: float | None = None
    invariant_states: tuple = ()
    prior: Callable[[ca.SX, ca.SX], ca.SX] | None = None
    parameters: dict | None = None

    def labels(self) -> tuple[list[str], list[str]]:
        """Axis labels of the states and inputs, e.g. ``θ [rad]`` (names and units where given)."""
        def make(names, units, k, default):
            names = list(names) if names is not None else default
            units = list(units) if units is not None else [""] * k
            if len(names) != k or len(units) != k:
                raise DimensionError(f"{self.name}: need {k} names and units, got {len(names)} and {len(units)}")
            return [f"{a} [{b}]" if b else a for a, b in zip(names, units)]
        return (make(self.state_names, self.state_units, self.n, [f"x{i + 1}" for i in range(self.n)]),
                make(self.input_names, self.input_units, self.m,
                     ["u"] if self.m == 1 else [f"u{j + 1}" for j in range(self.m)]))

    def __post_init__(self):
        self._check_sets()
        if self.prior is not None and not callable(self.prior):
            raise ArgumentError(f"prior of system {self.name!r} must be a callable prior(x, u) -> xdot (the "
                                f"signature of dynamics) or None, got {type(self.prior).__name__}")
        if self.parameters is not None and not isinstance(self.parameters, dict):
            raise ArgumentError(f"parameters of system {self.name!r} must be a dict of the dynamics' "
                                f"parameters or None, got {type(self.parameters).__name__}")
        self._suggested = self.settings is None
        if self.settings is None:
            from ..suggest import suggest_settings
            tau = self.estimated_time_scale() if self.time_scale is None else self.time_scale
            h = tau / 50.0 if self.h is None else self.h
            self.settings = suggest_settings(self.problem(), h, time_scale=tau, episodes=int(self.episodes),
                                             initial_deviation=self.initial_deviation())
        elif not isinstance(self.settings, SOLSettings):
            raise ParameterError(f"settings of system {self.name!r} must be a SOLSettings or None "
                                 f"(suggested settings), got {type(self.settings).__name__}")
        if self.h is None:
            self.h = self.settings.h
        elif self.h != self.settings.h:
            raise ParameterError(f"h={self.h!r} of system {self.name!r} disagrees with settings.h="
                                 f"{self.settings.h!r}; give one of them, or settings=None for the "
                                 "suggested settings at this h")

    def _check_sets(self) -> None:
        """The boxes: D's bounds in order, the initial set inside D (one line naming the field and the state)."""
        n = self.n
        dl = validate.vector("domain_low", self.domain_low, n, finite=False)
        dh = validate.vector("domain_high", self.domain_high, n, finite=False)
        il = validate.vector("initial_low", self.initial_low, n)
        ih = validate.vector("initial_high", self.initial_high, n)
        for i in range(n):
            if not dl[i] < dh[i]:
                raise ParameterError(f"system {self.name!r}: domain_low[{i}] = {dl[i]:g} must be below "
                                     f"domain_high[{i}] = {dh[i]:g}")
            if not il[i] <= ih[i]:
                raise ParameterError(f"system {self.name!r}: initial_low[{i}] = {il[i]:g} must not be above "
                                     f"initial_high[{i}] = {ih[i]:g}")
        validate.inside_box(f"system {self.name!r}: initial_low", il, dl, dh)
        validate.inside_box(f"system {self.name!r}: initial_high", ih, dl, dh)

    def _dynamics_name(self) -> str:
        """The user's dynamics function as a message names it: ``my_plant (plant.py:12)``."""
        import inspect
        fn = self.dynamics
        name = getattr(fn, "__qualname__", repr(fn))
        try:
            where = f" ({os.path.basename(inspect.getsourcefile(fn))}:{inspect.getsourcelines(fn)[1]})"
        except (TypeError, OSError):
            where = ""
        return name + where

    def f(self) -> ca.Function:
        """The true plant as a casadi.Function (x, u) -> ẋ.

        Raises
        ------
        SystemFileError
            When the ``dynamics`` function raises (the message names it).
        DimensionError
            When it returns something other than n values.
        """
        x, u = ca.SX.sym("x", self.n), ca.SX.sym("u", self.m)
        try:
            xdot = self.dynamics(x, u)
        except Exception as e:      # the user's code: any error, named with the function it came from
            raise SystemFileError(f"dynamics {self._dynamics_name()} of system {self.name!r} raised "
                                  f"{type(e).__name__}: {e}") from e
        try:
            xdot = ca.SX(xdot) if not isinstance(xdot, ca.SX) else xdot
        except (NotImplementedError, TypeError, RuntimeError):
            raise ArgumentError(f"dynamics {self._dynamics_name()} of system {self.name!r} returned "
                                f"{type(xdot).__name__}, not a CasADi expression (build ẋ with casadi.vertcat)") from None
        if xdot.numel() != self.n or min(xdot.shape) != 1:
            raise DimensionError(f"dynamics {self._dynamics_name()} of system {self.name!r} returned shape "
                                 f"{xdot.shape}; ẋ must have the n = {self.n} states (casadi.vertcat of {self.n} "
                                 f"expressions)")
        return ca.Function(f"{self.name}_f", [x, u], [ca.vec(xdot)], ["x", "u"], ["xdot"])

    def problem(self) -> SOLProblem:
        """The SOL problem with the paper's bases, Q, R and this system's γ, x_ref and bounds."""
        return SOLProblem(self.make_bases(), self.m, self.Q, self.R, self.gamma, self.x_ref,
                          self.u_min, self.u_max, self.invariant_states)

    def plant(self, native: bool | None = None) -> Plant:
        """The true plant with this system's cost, for simulation (native code if a compiler is there)."""
        return Plant(self.f(), self.Q, np.diag(self.R), self.gamma, self.x_ref,
                     native=native_available() if native is None else native)

    def controller(self, seed: int = 0, settings: SOLSettings | None = None,
                   problem: SOLProblem | None = None, native: bool | None = None,
                   P0=None) -> SOLController:
        """A fresh SOL controller with this system's settings and the given exploration seed.

        ``native`` (default: whether a C compiler is there) compiles its hot functions;
        ``P0`` is the initial P (default 0, the paper's), as :class:`SOLController` takes it.
        """
        s = (settings or self.settings).with_(seed=seed)
        return SOLController(problem or self.problem(), s, P0=P0,
                             native=native_available() if native is None else native,
                             prior=self.prior, prior_box=None if self.prior is None else self.prior_box())

    def prior_box(self) -> tuple[np.ndarray, np.ndarray]:
        """The box of states the prior is projected over (:func:`solcasadi.prior.prior_box`)."""
        return prior_box(self)

    def lqr(self, model: Callable[[ca.SX, ca.SX], ca.SX] | None = None) -> LQRController:
        """The LQR baseline on the true linearisation at x_ref (python-control), or on ``model``'s.

        ``model`` (e.g. a wrong prior) has the signature of ``dynamics``; the gain
        designed on it is applied to whatever plant the controller runs on.
        """
        if model is None:
            f = self.f()
        else:
            x, u = ca.SX.sym("x", self.n), ca.SX.sym("u", self.m)
            f = ca.Function("model", [x, u], [ca.SX(model(x, u))])
        A, B = linearize(f, self.x_ref)
        K = lqr_gain(A, B, self.Q, np.diag(self.R), self.gamma)
        return LQRController(K, self.x_ref, self.u_min, self.u_max)

    def estimated_time_scale(self) -> float:
        """τ of :func:`solcasadi.suggest.estimate_time_scale`, from the linearisation at x_ref.

        The faster of the plant's fastest open-loop mode and the natural frequency of
        the LQR closed loop for this system's Q, R and γ: what the suggested settings
        use when ``time_scale`` is not given.
        """
        from ..suggest import estimate_time_scale
        return estimate_time_scale(self)

    def initial_deviation(self) -> np.ndarray:
        """The RMS deviation x₀ − x_ref per state over the initial set (x₀ uniform in the box).

        E[(x₀ᵢ − x_refᵢ)²] = (a² + ab + b²)/3 for x₀ᵢ − x_refᵢ uniform on [a, b]; the
        suggested settings size the exploration by it.
        """
        a = np.asarray(self.initial_low, float) - self.x_ref
        b = np.asarray(self.initial_high, float) - self.x_ref
        return np.sqrt((a * a + a * b + b * b) / 3.0)

    def sample_x0(self, seed: int) -> np.ndarray:
        """x₀ drawn uniformly from the initial set with the seed."""
        rng = np.random.default_rng(seed)
        return rng.uniform(self.initial_low, self.initial_high)

    @property
    def domain(self) -> tuple[np.ndarray, np.ndarray]:
        return (self.domain_low, self.domain_high)
