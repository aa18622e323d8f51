"""SOLSettings: the tuning of the online loop, one dataclass with a docstring per field.

The fields are grouped by the component they tune: the control loop, the
identification (online SINDy), the derivative estimate, the exploration, the
integration of P and the input saturation.  The allowed values of the fields
that take a name are the constants below; the validation, the documentation
and the code generator all read them from here.
"""

from __future__ import annotations

import ast
import functools
import json
import math
from dataclasses import asdict, dataclass, fields, replace

import numpy as np

from .exceptions import ArgumentError, ParameterError

__all__ = ["SOLSettings", "DERIVATIVES", "SATURATIONS", "MODEL_CLASSES", "WEIGHT_METRICS", "P_METHODS", "LAWS",
           "GROUPS", "FORMER_FIELDS", "parse_assignment"]

#: How ẋ is obtained (:func:`solcasadi.identify.derivative_sample`): the midpoint
#: pairing of a difference, the paper's backward pairing, a measured ẋ, or a
#: least-squares slope over a window of midpoint pairs (for noisy measurements).
DERIVATIVES = ("midpoint", "backward", "exact", "smoothed")

#: How the law meets the problem's input bounds: cut at the bounds, or mapped
#: smoothly through c + r·tanh((u − c)/r).
SATURATIONS = ("clip", "tanh")

#: Model classes of the regression: every column of Θ, the linear model
#: ẋ = A x + Σ b_j u_j, or the columns that keep the model odd, f(−x, −u) = −f(x, u).
MODEL_CLASSES = ("full", "linear", "odd")

#: Norms of the row weight exp(−d²/σ²): d² = ‖x̃‖², or x̃ᵀQx̃ (the cost's metric).
WEIGHT_METRICS = ("euclid", "Q")

#: How P is advanced over a control update (:mod:`solcasadi.pupdate`): RK4 substeps
#: chosen from a stiffness bound, or the exact flow of the frozen-coefficient Riccati equation.
P_METHODS = ("rk4", "exact")

#: The form of the P update and the control law: the continuous-time P-ODE and
#: u = −R⁻¹g'PΦ (the paper), or the sampled-data form of the zero-order-hold model
#: over the control interval (:mod:`solcasadi.sampled`).
LAWS = ("continuous", "sampled")


def _choices(values) -> str:
    return "{" + ", ".join(repr(v) for v in values) + "}"


# --- field types and rules (one line of message per bad field) -------------------------------
def _is_number(v) -> bool:
    return isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(v, (bool, np.bool_))


def _is_int(v) -> bool:
    return isinstance(v, (int, np.integer)) and not isinstance(v, (bool, np.bool_))


def _finite(v) -> bool:
    return math.isfinite(float(v))


# name -> (type test, type name, value rule (value -> bool), rule text)
def _number(rule, text):
    return (_is_number, "a number", lambda v: _finite(v) and rule(v), f"a finite number {text}".rstrip())


def _count(rule, text):
    return (_is_int, "an integer", rule, f"an integer {text}")


def _choice(values):
    return (lambda v: isinstance(v, str), "a str", lambda v: v in values, f"one of {_choices(values)}")


#: the rule of a True/False field
_FLAG = (lambda v: isinstance(v, (bool, np.bool_)), "a bool", lambda v: True, "True or False")


_RULES = {
    # control loop
    "h": _number(lambda v: v > 0, "> 0"),
    "control_every": _count(lambda v: v >= 1, ">= 1"),
    "law_filter": _count(lambda v: v == 0 or v >= 2, "0 (off) or >= 2"),
    # identification
    "threshold": _number(lambda v: v >= 0, ">= 0"),
    "capacity": _count(lambda v: v >= 1, ">= 1"),
    "min_samples": _count(lambda v: v >= 1, ">= 1"),
    "admit_tol": _number(lambda v: v >= 0, ">= 0"),
    "admit_floor": _number(lambda v: v >= 0, ">= 0"),
    "admit_noise": _number(lambda v: v >= 0, ">= 0"),
    "ridge": _number(lambda v: v >= 0, ">= 0"),
    "model_class": _choice(MODEL_CLASSES),
    "model_class_until": (lambda v: v is None or _is_int(v), "None or an integer",
                          lambda v: v is None or v >= 1, "None (the whole run) or an integer >= 1"),
    "weight_sigma": _number(lambda v: v >= 0, ">= 0"),
    "weight_metric": _choice(WEIGHT_METRICS),
    "forget_tol": _number(lambda v: v >= 0, ">= 0"),
    "forget_after": _count(lambda v: v >= 1, ">= 1"),
    "decay_samples": _count(lambda v: v >= 0, ">= 0"),
    "sample_every": _count(lambda v: v >= 1, ">= 1"),
    # derivative
    "derivative": _choice(DERIVATIVES),
    "smooth_window": _count(lambda v: v >= 1, ">= 1"),
    "smooth_order": _count(lambda v: v >= 1, ">= 1"),
    # exploration
    "explore_amplitude": _number(lambda v: v >= 0, ">= 0"),
    "explore_time": _number(lambda v: v >= 0, ">= 0"),
    "seed": _count(lambda v: v >= 0, ">= 0"),
    "explore_episodes": _FLAG,
    "explore_fmin": _number(lambda v: v > 0, "> 0"),
    "explore_fmax": _number(lambda v: v > 0, "> 0"),
    "forget_explore": _number(lambda v: v >= 0, ">= 0"),
    # P integration
    "p_substeps": _count(lambda v: v >= 1, ">= 1"),
    "p_max_substeps": (lambda v: v is None or _is_int(v), "None or an integer",
                       lambda v: v is None or v >= 1, "None or an integer >= 1"),
    "p_speed": _number(lambda v: v > 0, "> 0"),
    "p_limit": _number(lambda v: v > 0, "> 0"),
    "p_from_model": _FLAG,
    "p_warm_time": _number(lambda v: v >= 0, ">= 0"),
    "p_warm_step": _number(lambda v: v > 0, "> 0"),
    "p_method": _choice(P_METHODS),
    "law": _choice(LAWS),
    # input saturation
    "saturation": _choice(SATURATIONS),
}

# Rules between fields: (field, the fields it is compared with, holds(settings), rule text);
# checked only when all those fields pass their own rules (one bad field gives one line).
_CROSS = [
    ("min_samples", ("capacity",), lambda s: s.min_samples <= s.capacity, "<= capacity ({s.capacity})"),
    ("admit_noise", ("derivative",), lambda s: s.admit_noise == 0 or s.derivative != "exact",
     "0 with derivative='exact' (no noise to estimate)"),
    ("smooth_order", ("smooth_window",), lambda s: s.smooth_order <= max(2, s.smooth_window),
     "<= smooth_window ({s.smooth_window}) when above 2"),
    ("p_max_substeps", ("p_substeps",), lambda s: s.p_max_substeps is None or s.p_max_substeps >= s.p_substeps,
     ">= p_substeps ({s.p_substeps}) or None"),
    ("explore_fmax", ("explore_fmin",), lambda s: s.explore_fmax >= s.explore_fmin, ">= explore_fmin ({s.explore_fmin})"),
]


@dataclass(frozen=True)
class SOLSettings:
    # The class docstring is completed below with the allowed values (``_DOC``).

    # --- timing and control loop -------------------------------------------------------
    h: float = 0.005
    """Sample period in seconds (paper: 5 ms)."""
    control_every: int = 2
    """Control (and P, and model) update every this many samples (paper: 2, i.e. 100 Hz)."""
    law_filter: int = 0
    """Causal filter of the state the control law (and the P-ODE) sees, for noisy
    measurements (0, the default: off, the measured state as is).  With
    L = ``law_filter`` >= 2 the law gets the newest-sample value of the
    least-squares line through the last L measured states (a causal
    Savitzky–Golay filter, :func:`scipy.signal.savgol_coeffs` with ``pos=L-1``):
    no lag on a ramp, white noise cut to √((4L−2)/(L(L+1))).  Identification
    always uses the raw measurements."""

    # --- identification (online SINDy) -------------------------------------------------
    threshold: float = 0.05
    """SINDy sparsity threshold λ (physical units): coefficients smaller than λ in magnitude are zero."""
    capacity: int = 400
    """N_d, the database size (samples kept, first in first out)."""
    min_samples: int = 50
    """Samples needed before the first fit (at most ``capacity``)."""
    admit_tol: float = 0.01
    """A sample is admitted when ‖ẋ − ΞΘ‖ > ``admit_tol`` · max(‖ẋ‖, ``admit_floor``)
    (see :class:`solcasadi.identify.OnlineIdentifier`)."""
    admit_floor: float = 1e-3
    """Absolute scale of ẋ below which errors count as small (no admission of noise at rest)."""
    admit_noise: float = 0.0
    """Noise-aware admission (0, the default: off).  With k = ``admit_noise`` > 0 a
    sample is admitted only if its prediction error also exceeds k·‖ν̂‖, ν̂ the
    estimated noise of the derivative sample: ν̂_i = g σ̂_i / h, σ̂_i the
    measurement noise of state i estimated from the measurements themselves
    (1.4826 · median ``|x_k − 2x_{k−1} + x_{k−2}|`` / √6 over the last ``capacity``
    such triples in which u was held over both intervals, so a step of u is not
    taken for noise) and g the gain of the derivative on white noise (‖a‖ of the
    smoothed weights, √2 for one difference).  Samples whose error the noise
    explains carry no new information and would otherwise fill the database at
    rest.  Not with ``derivative='exact'``."""
    ridge: float = 0.0
    """Ridge weight of the regression (normalised columns; 0: plain least squares)."""
    model_class: str = "full"
    """Which regressor columns the fits use, one of ``MODEL_CLASSES``: all
    (``'full'``, the default); ``'linear'``, only the columns x_i of W and 1·u_j
    of W_j (ẋ = A x + Σ b_j u_j, far better conditioned on the little data of the
    first second); or ``'odd'``, the columns that keep the model odd,
    f(−x, −u) = −f(x, u) (bases odd in x in W, bases even in x times u_j in W_j;
    for {1, x, x²} that is the linear model plus x_i²·u_j), for a plant symmetric
    about the origin (:func:`solcasadi.controller.model_class_columns`).
    The double pendulum uses ``'odd'``."""
    model_class_until: int | None = None
    """How long ``model_class`` holds: None (the default) for the whole run; an
    integer N: until N samples were admitted (counted over all episodes), then
    every column is fitted.  Ignored with ``model_class='full'``, unless the
    problem has ``invariant_states``, whose columns it then also frees."""
    weight_sigma: float = 0.0
    """Row weight exp(−d²/σ²) of each sample in the regression, σ = ``weight_sigma``,
    favouring data near the reference (0, the default: unweighted).  The double
    pendulum uses 1.2."""
    weight_metric: str = "euclid"
    """The d² of that weight, one of ``WEIGHT_METRICS``: ‖x̃‖² (``'euclid'``, the
    default) or x̃ᵀQx̃ (``'Q'``, the cost's own metric, which counts the heavily
    penalised states more than the others).  The double pendulum uses ``'Q'``."""
    forget_tol: float = 0.0
    """Forgetting on large error (0, the default: off, the paper's FIFO only).  When
    the relative error of ``forget_after`` consecutive samples exceeds it, the
    database is cleared and refills (see :class:`solcasadi.identify.OnlineIdentifier`)."""
    forget_after: int = 20
    """Consecutive large errors that trigger forgetting (with ``forget_tol`` > 0)."""
    decay_samples: int = 0
    """0 (the default): the database is a FIFO of ``capacity`` samples, each kept
    as (x, u, ẋ) and its Θ row rebuilt when needed (the paper's database).  N > 0:
    no samples are stored; the normal equations are exponentially weighted, each
    admitted sample multiplying the earlier ones' weight by 1 − 1/N (see
    :class:`solcasadi.identify.Database`): memory O(K²) instead of
    O(``capacity``·(2n + m)), for a target with little RAM.  The double pendulum
    uses 5000."""
    sample_every: int = 1
    """Offer only every ``sample_every``-th derivative sample (counted over the
    controller's life) to the identifier (1, the default: all).  At a fast sampling
    rate neighbouring samples carry nearly the same information, so a database of
    ``capacity`` samples then spans ``sample_every`` times the history."""

    # --- derivative estimate -------------------------------------------------------------
    derivative: str = "midpoint"
    """How ẋ is obtained, one of ``DERIVATIVES`` (see
    :func:`solcasadi.identify.derivative_sample`); ``'smoothed'`` is the
    least-squares slope over ``smooth_window`` intervals
    (:class:`solcasadi.identify.SmoothedDifference`), for noisy measurements;
    ``'exact'`` needs ẋ passed to :meth:`SOLController.step`."""
    smooth_window: int = 8
    """Intervals of the ``'smoothed'`` derivative (ignored by the other methods)."""
    smooth_order: int = 2
    """Polynomial order of the ``'smoothed'`` derivative's local fit (<= 2, the
    default: the least-squares line; >= 3: Savitzky–Golay of that order, at most
    ``smooth_window``)."""

    # --- exploration ---------------------------------------------------------------------
    explore_amplitude: float = 0.0
    """Peak of the multisine exploration added to u."""
    explore_time: float = 0.0
    """Seconds of exploration from the controller's first step."""
    seed: int = 0
    """Seed of the exploration signal."""
    explore_episodes: bool = False
    """Restart the exploration (``explore_amplitude`` for ``explore_time``) at the
    start of every episode, with a multisine of its own per episode (seeded by
    (``seed``, episode index); the first episode's is the usual one).  False (the
    default): exploration only in the first ``explore_time`` seconds of the
    controller's life (an episode that ends sooner leaves the rest of that
    multisine to the start of the next).  The double pendulum uses True."""
    explore_fmin: float = 0.2
    """Lowest frequency (Hz) of every exploration multisine (the episodes' and the
    one after a forgetting); the band of :class:`solcasadi.exploration.Multisine`."""
    explore_fmax: float = 5.0
    """Highest frequency (Hz) of every exploration multisine (>= ``explore_fmin``)."""
    forget_explore: float = 0.0
    """Seconds of exploration restarted after each forgetting (0, the default: none)."""

    # --- integration of P ----------------------------------------------------------------
    p_substeps: int = 2
    """RK4 steps of P per control update (at least; more when the P-ODE is stiff)."""
    p_max_substeps: int | None = 8
    """The most RK4 steps one P update may take (``p_method='rk4'``), which bounds its
    cost. Where stability needs more, the update integrates only the P-time those
    steps reach stably (n · 2.5/ρ, ρ the stiffness bound) instead of the whole
    interval; an implausible result is redone once over a quarter of that, then P is
    reset to P₀. None: no bound (up to 4096 steps, retried at 4×, 16×, 64×)."""
    p_speed: float = 1.0
    """P-ODE time per real second (1: the paper; > 1 integrates P faster than real
    time).  The double pendulum uses 10."""
    p_limit: float = 1e8
    """An update that makes max|P| exceed this, or that is non-finite or has a
    negative diagonal entry (P must stay ⪰ 0), is rejected as stiff and redone
    (with ``p_max_substeps``: once, over a quarter of the P-time; without: with 4×,
    16×, 64× the RK4 steps); if that fails, P is reset to P₀ (with
    ``p_method='exact'`` it is reset at once: the exact flow has nothing to redo)."""
    p_from_model: bool = False
    """Hold P at P₀ until the first model is fitted (True), instead of integrating the
    P-ODE from the first step (False, the default: the paper's loop).  Before the first
    fit the model is Ξ = 0, so the P-ODE only accumulates the cost (P ≈ Q̄·t) and the law
    gives u = 0 either way; what changes is the P the first model meets.  Under a stiff
    first model a bounded update (``p_max_substeps``) cannot move that stale P far, and
    the law then gives an input far too large: Lorenz with the suggested settings left D
    on 13 of 20 seeds (peak |u| 5.9·10⁴), 20/20 with this on.  The suggested settings
    (:func:`solcasadi.suggest_settings`) turn it on."""
    p_warm_time: float = 0.0
    """When the first model appears (and at the start of a later episode whose P was
    reset), integrate the P-ODE this much P-time at the current state before
    computing u (0, the default: no warm start).  Where ``p_max_substeps`` caps
    an update's P-time, further updates make it up, at most
    ``solcasadi.pupdate.WARM_UPDATES_FACTOR`` (2) times ceil(``p_warm_time`` /
    ``p_warm_step``) in all.  The double pendulum uses 5."""
    p_warm_step: float = 0.02
    """P-time of each update of that warm start (with ``p_warm_time`` > 0): the
    warm start is ceil(``p_warm_time`` / ``p_warm_step``) ordinary P updates."""
    p_method: str = "rk4"
    """How P is advanced over a control update, one of ``P_METHODS``
    (:mod:`solcasadi.pupdate`): ``'rk4'`` (the default), RK4 substeps chosen from
    a stiffness bound, whose cost grows with the stiffness; ``'exact'``, the exact
    solution of the frozen-coefficient Riccati equation (a Padé exponential of its
    Hamiltonian, then doubling), whose cost grows with its logarithm."""
    law: str = "continuous"
    """The form of the P update and the control law, one of ``LAWS``:
    ``'continuous'`` (the default, the paper's), the P-ODE over each control
    interval (by ``p_method``) and u = −R⁻¹g'PΦ held until the next update;
    ``'sampled'``, the sampled-data form (:mod:`solcasadi.sampled`): the
    identified model discretised exactly over the hold T = ``control_every``·h
    (zero-order hold, with the cost's exact integrals), P advanced by the
    discrete Riccati difference equation (``p_speed`` iterations per interval;
    ``p_method`` and ``p_substeps`` unused) and the discrete LQR law
    u = −(R_d + B_d'PB_d)⁻¹(B_d'PA_d + M_d')Φ.  For sample periods that are not
    small against the closed loop's time constants.  The generated C
    implements both."""

    # --- input saturation ----------------------------------------------------------------
    saturation: str = "clip"
    """How the law meets the problem's input bounds, one of ``SATURATIONS``:
    ``'clip'`` cuts u at the bounds (exactly the unbounded law inside them);
    ``'tanh'`` maps it through c + r·tanh((u − c)/r), c and r the centre and
    half-width of the bounds (smooth, slope 1 at the centre, never reaches the
    bounds).  Either way the model is identified from the input actually applied."""

    def __post_init__(self):
        wrong_type, wrong_value, bad = [], [], set()
        for name, (is_type, type_name, rule, text) in _RULES.items():
            v = getattr(self, name)
            if not is_type(v):
                wrong_type.append(f"{name} must be {type_name}, got {type(v).__name__} {v!r}")
            elif not rule(v):
                wrong_value.append(f"{name} must be {text}, got {v!r}")
            else:
                continue
            bad.add(name)
        for name, others, holds, text in _CROSS:
            if not bad.intersection((name, *others)) and not holds(self):
                wrong_value.append(f"{name} must be {text.format(s=self)}, got {getattr(self, name)!r}")
        if wrong_type:
            raise ArgumentError("\n".join(wrong_type + wrong_value))
        if wrong_value:
            raise ParameterError("\n".join(wrong_value))

    def with_(self, **changes) -> "SOLSettings":
        """A copy with some fields changed."""
        _refuse_former_names(changes)
        known = {f.name for f in fields(self)}
        unknown = set(changes) - known
        if unknown:
            raise ParameterError(f"unknown SOLSettings field(s) {sorted(unknown)}; known: {sorted(known)}")
        return replace(self, **changes)

    def as_dict(self) -> dict:
        """The settings as a plain dict."""
        return asdict(self)


#: Former field names: what replaces each (files saved with them load migrated, see :mod:`solcasadi.io`).
FORMER_FIELDS = {
    "early_model": "renamed model_class",
    "early_samples": "replaced by model_class_until (None: the whole run; 0 meant model_class='full')",
    "prior_weight": "removed (no shipped system used it)",
    "explore_floor": "removed (no shipped system used it)",
    "probe_time": "removed (no shipped system used it)",
    "explore_amplitude_later": "removed (no shipped system used it; explore_amplitude holds for every episode)",
}


def _refuse_former_names(kwargs) -> None:
    former = [f"{k}: {FORMER_FIELDS[k]}" for k in kwargs if k in FORMER_FIELDS]
    if former:
        raise ArgumentError("SOLSettings has no field " + "; ".join(former))


_dataclass_init = SOLSettings.__init__


@functools.wraps(_dataclass_init)
def _init(self, *args, **kwargs):
    _refuse_former_names(kwargs)          # before the dataclass's bare "unexpected keyword"
    _dataclass_init(self, *args, **kwargs)


SOLSettings.__init__ = _init

#: The fields of :class:`SOLSettings` by component, in the order of the class body.
GROUPS = {
    "timing and control loop": ("h", "control_every", "law_filter"),
    "identification (online SINDy)": ("threshold", "capacity", "min_samples", "admit_tol", "admit_floor",
                                      "admit_noise", "ridge", "model_class", "model_class_until",
                                      "weight_sigma", "weight_metric", "forget_tol", "forget_after",
                                      "decay_samples", "sample_every"),
    "derivative estimate": ("derivative", "smooth_window", "smooth_order"),
    "exploration": ("explore_amplitude", "explore_time", "seed", "explore_episodes", "explore_fmin",
                    "explore_fmax", "forget_explore"),
    "integration of P": ("p_substeps", "p_max_substeps", "p_speed", "p_limit", "p_from_model", "p_warm_time",
                         "p_warm_step", "p_method", "law"),
    "input saturation": ("saturation",),
}

_DOC = """Tuning of the online loop (per-system defaults live in :mod:`solcasadi.systems`).

Every field is a keyword of the constructor, e.g. ``SOLSettings(h=0.005,
capacity=400)``; each field's docstring sits under it in the class body
(:mod:`solcasadi.settings`).  A field that breaks its rule raises
:class:`~solcasadi.exceptions.ParameterError` (wrong type:
:class:`~solcasadi.exceptions.ArgumentError`), one line per bad field that
names the field and its rule.  The fields by component:

Timing and control loop
    ``h`` (sample period, s), ``control_every`` (samples per control update),
    ``law_filter`` (causal filter of the state the law sees).
Identification (online SINDy)
    ``threshold`` (λ), ``capacity`` (N_d), ``min_samples``, the admission rule
    ``admit_tol``, ``admit_floor``, ``admit_noise``, the regression's ``ridge``,
    the model class ``model_class`` in %(MODEL_CLASSES)s for
    ``model_class_until`` admitted samples (None: the whole run), the row
    weights ``weight_sigma`` with ``weight_metric`` in %(WEIGHT_METRICS)s, and
    forgetting ``forget_tol``, ``forget_after``, the database's memory
    ``decay_samples`` (0: a FIFO of samples; N: exponentially weighted normal
    equations) and ``sample_every``.
Derivative estimate
    ``derivative`` in %(DERIVATIVES)s, with ``smooth_window`` and
    ``smooth_order`` for ``'smoothed'``.
Exploration
    ``explore_amplitude``, ``explore_time``, ``seed``, ``explore_episodes``,
    the band ``explore_fmin`` .. ``explore_fmax`` (Hz), and ``forget_explore``
    after a forgetting.
Integration of P
    ``p_substeps``, the bound ``p_max_substeps`` on one update's RK4 steps,
    ``p_speed``, ``p_limit``, ``p_from_model`` (P held at P₀ until the first
    model), the warm start ``p_warm_time``, ``p_warm_step``, ``p_method`` in %(P_METHODS)s, and the
    form of the update and the law ``law`` in %(LAWS)s.
Input saturation
    ``saturation`` in %(SATURATIONS)s.

Of the shipped systems only the double pendulum moves ``model_class``,
``weight_sigma``, ``weight_metric``, ``explore_episodes``, ``p_speed`` and
``p_warm_time`` (with its ``p_warm_step``) from their defaults; the noise
settings of :mod:`solcasadi.experiments.robustness` use ``derivative='smoothed'``,
``admit_noise`` and ``law_filter``, its forgetting runs ``forget_tol``,
``forget_after`` and ``forget_explore``, and its actuator study
``saturation='tanh'``.  ``explore_fmin`` and ``explore_fmax`` keep their defaults
everywhere shipped.
"""

SOLSettings.__doc__ = _DOC % {k: _choices(v) for k, v in (
    ("MODEL_CLASSES", MODEL_CLASSES), ("WEIGHT_METRICS", WEIGHT_METRICS),
    ("DERIVATIVES", DERIVATIVES), ("SATURATIONS", SATURATIONS), ("P_METHODS", P_METHODS), ("LAWS", LAWS))}


def parse_assignment(text: str) -> tuple:
    """``"FIELD=VALUE"`` → (FIELD, value), as the command line's ``--set`` reads it.

    VALUE is read as JSON (``20``, ``true``, ``null``, ``"odd"``), else as a Python
    literal (``1e-3``, ``True``, ``None``, ``(0, 1)``), else as the text itself
    (``law=sampled``).  Whether FIELD is a :class:`SOLSettings` field and VALUE fits
    it is checked by :meth:`SOLSettings.with_`.

    Raises
    ------
    ParameterError
        If ``text`` is not FIELD=VALUE with FIELD a Python name.
    """
    key, eq, raw = str(text).partition("=")
    key, raw = key.strip(), raw.strip()
    if not eq or not key.isidentifier():
        raise ParameterError(f"{text!r} is not FIELD=VALUE (e.g. --set ridge=1e-3)")
    for read in (json.loads, ast.literal_eval):
        try:
            return key, read(raw)
        except (ValueError, SyntaxError):
            pass
    return key, raw
