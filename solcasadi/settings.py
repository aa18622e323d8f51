"""SOLSettings and its components: the tuning of the online loop.

:class:`SOLSettings` holds the loop itself (the sample period ``h``, the control
rate ``control_every`` and the ``seed``) and one small frozen dataclass per part of
the method, each validated when it is made and documented field by field:

============================  ==========================================================
``identification``            :class:`Identification`: online SINDy (λ, first fit, ridge,
                              model class, admission, row weights, forgetting)
``database``                  :class:`FifoDatabase` or :class:`DecayingDatabase`
``derivative``                :class:`Midpoint`, :class:`Backward`, :class:`Measured` or
                              :class:`Smoothed`: how ẋ is obtained
``exploration``               :class:`Exploration`: the multisine added to u
``p_update``                  :class:`RK4` (the P-ODE and its law) or :class:`SampledData`
                              (the sampled-data law)
``control``                   :class:`ControlLaw`: saturation and the state the law sees
============================  ==========================================================

A variant is a type: the database is a FIFO or an exponentially weighted one, the P
update is bounded RK4 or the sampled-data law.  :data:`COMPONENTS` is the one list of
the components; the documentation's tables, the command line's ``--set`` and the code
generator read it.

``--set`` and :meth:`SOLSettings.with_` take dotted names (``identification.ridge``)
and the flat names of solcasadi 0.6 (``ridge``), mapped by :data:`FLAT_NAMES`.
"""

from __future__ import annotations

import ast
import difflib
import json
import math
from dataclasses import MISSING, dataclass, field, fields, replace
from typing import ClassVar

import numpy as np

from .exceptions import ArgumentError, ParameterError

__all__ = ["SOLSettings", "Identification", "Forgetting", "FifoDatabase", "DecayingDatabase", "Midpoint",
           "Backward", "Measured", "Smoothed", "Exploration", "RK4", "SampledData", "ControlLaw",
           "COMPONENTS", "FLAT_NAMES", "REMOVED_NAMES", "MODEL_CLASSES", "SATURATIONS", "DERIVATIVES",
           "SETTINGS_VERSION", "parse_assignment", "setting_names"]

#: Model classes of the regression (:attr:`Identification.model_class`).
MODEL_CLASSES = ("full", "linear", "odd")
#: Saturation laws (:attr:`ControlLaw.saturation`).
SATURATIONS = ("clip", "tanh")
#: The derivative estimates by kind.
DERIVATIVES = ("midpoint", "backward", "exact", "smoothed")
#: The version of the nested form of :meth:`SOLSettings.as_dict` (the JSON ``settings``).
SETTINGS_VERSION = 3


# --- field rules: (type test, type name, value test, rule text) -----------------------------------
def _is_number(v) -> bool:
    return isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(v, (bool, np.bool_))


def _is_int(v) -> bool:
    return isinstance(v, (int, np.integer)) and not isinstance(v, (bool, np.bool_))


def _number(test, text):
    return (_is_number, "a number", lambda v: math.isfinite(float(v)) and test(v), f"a finite number {text}")


def _count(test, text):
    return (_is_int, "an integer", test, f"an integer {text}")


def _choice(values):
    return (lambda v: isinstance(v, str), "a str", lambda v: v in values,
            "one of {" + ", ".join(repr(v) for v in values) + "}")


_FLAG = (lambda v: isinstance(v, (bool, np.bool_)), "a bool", lambda v: True, "True or False")
_POSITIVE = _number(lambda v: v > 0, "> 0")
_NONNEG = _number(lambda v: v >= 0, ">= 0")


class _Component:
    """Validation, copies and plain-dict forms shared by every settings component.

    Each subclass is a frozen dataclass with ``_rules`` (field -> rule), ``name``
    (the attribute of :class:`SOLSettings` it sits at) and, for a variant,
    ``kind`` (its name in the nested dict form and in the flat names of 0.6).
    """

    name: ClassVar[str] = ""
    kind: ClassVar[str] = ""
    _rules: ClassVar[dict] = {}

    def __post_init__(self):
        wrong_type, wrong_value = [], []
        for f in fields(self):
            rule = self._rules.get(f.name)
            v = getattr(self, f.name)
            if rule is None or (v is None and f.default is None):
                continue
            is_type, type_name, test, text = rule
            if not is_type(v):
                wrong_type.append(f"{self.name}.{f.name} must be {type_name}, got {type(v).__name__} {v!r}")
            elif not test(v):
                wrong_value.append(f"{self.name}.{f.name} must be {text}, got {v!r}")
        if not wrong_type and not wrong_value:
            wrong_value += self._cross()
        _raise(wrong_type, wrong_value)

    def _cross(self) -> list[str]:
        """Rules between this component's fields (messages); none by default."""
        return []

    def with_(self, **changes):
        """A copy with some fields changed (validated)."""
        own = {f.name for f in fields(self)}
        bad = sorted(set(changes) - own)
        if bad:
            raise ParameterError(f"{type(self).__name__} has no field {', '.join(bad)}; its fields: "
                                 f"{', '.join(sorted(own))}")
        return replace(self, **changes)

    def as_dict(self) -> dict:
        """The fields as a plain dict (with ``kind`` for a variant; a sub-component nested)."""
        out = {"kind": self.kind} if self.kind else {}
        for f in fields(self):
            v = getattr(self, f.name)
            out[f.name] = v.as_dict() if isinstance(v, _Component) else v
        return out


def _raise(wrong_type, wrong_value):
    if wrong_type:
        raise ArgumentError("\n".join(wrong_type + wrong_value))
    if wrong_value:
        raise ParameterError("\n".join(wrong_value))


# --- identification ---------------------------------------------------------------------------------
@dataclass(frozen=True)
class Forgetting(_Component):
    """Forgetting on a sustained large prediction error: the database is cleared and refills.

    For a plant that changes (a fault): when the relative error
    ‖ẋ − ΞΘ‖ / max(‖ẋ‖, 10⁻³) of ``after`` consecutive samples exceeds ``tol``, the
    database is cleared (Ξ is kept until the next fit) and ``explore_time`` seconds of
    exploration restart.  On the pendulum whose mass doubles at t = 5 s it recovers
    the regulation the FIFO loses (``solcasadi robustness fault``).
    """

    name: ClassVar[str] = "identification.forgetting"
    _rules: ClassVar[dict] = {"tol": _POSITIVE, "after": _count(lambda v: v >= 1, ">= 1"),
                              "explore_time": _NONNEG}

    tol: float = 0.2
    """Relative prediction error above which a sample counts as large."""
    after: int = 20
    """Consecutive large errors that clear the database."""
    explore_time: float = 0.0
    """Seconds of exploration (at the exploration's amplitude) restarted after each forgetting."""


@dataclass(frozen=True)
class Identification(_Component):
    """Online SINDy: sequentially thresholded least squares on the database's normal equations.

    A sample is admitted when its prediction error is large (the paper's rule),
    ‖ẋ − ΞΘ‖ > ``admit_tol`` · max(‖ẋ‖, ``admit_floor``), and the model is refitted before each
    control update when new samples came in (:class:`solcasadi.identify.OnlineIdentifier`).
    """

    name: ClassVar[str] = "identification"
    _rules: ClassVar[dict] = {
        "threshold": _NONNEG, "min_samples": _count(lambda v: v >= 1, ">= 1"), "ridge": _NONNEG,
        "model_class": _choice(MODEL_CLASSES), "model_class_until": _count(lambda v: v >= 1, ">= 1"),
        "admit_tol": _NONNEG, "admit_floor": _POSITIVE,
        "admit_noise": _NONNEG, "row_weight": _POSITIVE}

    threshold: float = 0.05
    """SINDy sparsity threshold λ (physical units): coefficients smaller than λ in magnitude are zero."""
    min_samples: int = 50
    """Samples in the database before the first fit."""
    ridge: float = 0.0
    """Ridge weight of the regression on the unit-norm columns (0: plain least squares).
    The cartpole's nearly collinear bases near hanging (1, x₁, x₁², cos x₁) need 10⁻⁴."""
    model_class: str = "full"
    """Which regressor columns the fits use: ``'full'`` (every column); ``'linear'``
    (x_i in W and 1·u_j in W_j, the linear model, well conditioned on the few samples of
    an episode that may end within a second); ``'odd'`` (the columns that keep the model
    odd, f(−x, −u) = −f(x, u): odd bases in W, even bases times u_j in W_j), for a plant
    symmetric about the reference, such as the double pendulum (34/36 tuning seeds
    against 32/36 for the linear class)."""
    model_class_until: int | None = None
    """Admitted samples after which the fits use every column (the full class); None:
    ``model_class`` for the whole run.  The suggested settings fit the linear model first,
    from 4(n + m) samples, and the full class from 2K: its n + m columns are determined by
    fewer samples, so an unstable plant falls for less time before its first fit."""
    admit_tol: float = 0.01
    """Relative prediction error above which a sample is admitted (the paper's rule)."""
    admit_floor: float = 1e-3
    """The least ‖ẋ‖ the relative error is taken of, in the units of ẋ: below it the plant is at
    rest and a sample is admitted only if its error exceeds ``admit_tol`` · ``admit_floor``.
    The suggested settings scale it with the plant (0.1‖s‖/τ): at 10⁻³ the planar quadrotor's
    database filled with samples at rest and its frozen policy failed on 20/20 seeds, at
    0.1‖s‖/τ it matched the LQR within 1.1× on 18/20."""
    admit_noise: float = 0.0
    """Noise-aware admission k: a sample is admitted only if its error also exceeds k·‖ν̂‖,
    ν̂ the derivative noise estimated from the measurements' second differences (0: the
    paper's rule alone).  Under measurement noise it keeps samples the noise explains out
    of the database (``solcasadi robustness noise`` uses 3)."""
    row_weight: float | None = None
    """σ of the row weight exp(−x̃ᵀQx̃/σ²) of each sample, favouring data near the
    reference in the cost's metric (None: unweighted).  The double pendulum uses 1.2."""
    forgetting: Forgetting | None = None
    """:class:`Forgetting` of the database on a sustained large error (None: the FIFO alone)."""

    def __post_init__(self):
        if self.forgetting is not None and not isinstance(self.forgetting, Forgetting):
            raise ArgumentError(f"identification.forgetting must be a Forgetting or None, got "
                                f"{type(self.forgetting).__name__}")
        super().__post_init__()


# --- database ---------------------------------------------------------------------------------------
@dataclass(frozen=True)
class FifoDatabase(_Component):
    """The paper's database: the last ``capacity`` admitted samples, first in first out.

    Each sample is kept as (x − x_ref, u, ẋ) and its normal equations ΘᵀΘ, ΘᵀẊ are
    updated per sample (:class:`solcasadi.identify.Database`).
    """

    name: ClassVar[str] = "database"
    kind: ClassVar[str] = "fifo"
    _rules: ClassVar[dict] = {"capacity": _count(lambda v: v >= 1, ">= 1")}

    capacity: int = 400
    """N_d, the number of samples kept."""


@dataclass(frozen=True)
class DecayingDatabase(_Component):
    """Exponentially weighted normal equations: no sample is stored.

    Each admitted sample multiplies the weight of the earlier ones by 1 − 1/``memory``,
    so the memory is O(K²) instead of O(N_d (2n + m)): the double pendulum's float C
    state is 23 kB instead of the 283 kB of a FIFO of 5000 samples, at the same
    regulation rate on its tuning seeds.
    """

    name: ClassVar[str] = "database"
    kind: ClassVar[str] = "decaying"
    _rules: ClassVar[dict] = {"memory": _count(lambda v: v >= 1, ">= 1")}

    memory: int = 5000
    """Admitted samples after which a sample's weight has fallen to 1/e."""

    @property
    def capacity(self) -> int:
        """The size reported for the database (admitted samples, at most ``memory``)."""
        return self.memory


# --- derivative -------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Midpoint(_Component):
    """ẋ ≈ (x_k − x_{k−1})/h paired with the midpoint state: second-order accurate (the default)."""

    name: ClassVar[str] = "derivative"
    kind: ClassVar[str] = "midpoint"


@dataclass(frozen=True)
class Backward(_Component):
    """ẋ ≈ (x_k − x_{k−1})/h paired with x_{k−1}: the paper's first-order pairing (Table 1)."""

    name: ClassVar[str] = "derivative"
    kind: ClassVar[str] = "backward"


@dataclass(frozen=True)
class Measured(_Component):
    """The measured ẋ, passed as ``SOLController.step(x, xdot=...)`` (Table 1's exact derivative)."""

    name: ClassVar[str] = "derivative"
    kind: ClassVar[str] = "exact"


@dataclass(frozen=True)
class Smoothed(_Component):
    """The least-squares slope over a window of midpoint pairs, for noisy measurements.

    The noise of one difference, √2σ/h, falls to about √(12/w³)σ/h over w intervals
    (:class:`solcasadi.identify.SmoothedDifference`); ``solcasadi robustness noise``
    uses w = 20.
    """

    name: ClassVar[str] = "derivative"
    kind: ClassVar[str] = "smoothed"
    _rules: ClassVar[dict] = {"window": _count(lambda v: v >= 1, ">= 1"), "order": _count(lambda v: v >= 1, ">= 1")}

    window: int = 8
    """Intervals w of the window (w + 1 samples)."""
    order: int = 2
    """Polynomial order of the local fit: ≤ 2 the least-squares line; ≥ 3 Savitzky–Golay of that order."""

    def _cross(self):
        if self.order > max(2, self.window):
            return [f"derivative.order must be <= window ({self.window}) when above 2, got {self.order}"]
        return []


# --- exploration ------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Exploration(_Component):
    """A seeded multisine added to u while the model forms (with W = 0 the law gives u = 0).

    Five sines per input with frequencies drawn in [``f_min``, ``f_max``] Hz
    (:class:`solcasadi.exploration.Multisine`), peak ``amplitude``, for ``time`` seconds.
    """

    name: ClassVar[str] = "exploration"
    _rules: ClassVar[dict] = {"amplitude": _NONNEG, "time": _NONNEG, "every_episode": _FLAG,
                              "f_min": _POSITIVE, "f_max": _POSITIVE}

    amplitude: float = 0.0
    """Peak of the multisine."""
    time: float = 0.0
    """Seconds of exploration from the controller's first step."""
    every_episode: bool = False
    """Restart the exploration at every episode, with a multisine of its own (seeded by
    (seed, episode)); False: only the first ``time`` seconds of the controller's life.
    The double pendulum uses True: without it a failed episode could repeat identically
    (9/12 tuning seeds against 8/12)."""
    f_min: float = 0.2
    """Lowest frequency of the multisine in Hz."""
    f_max: float = 5.0
    """Highest frequency of the multisine in Hz.  The suggested settings put the band at
    [0.05, 1.25]/τ (0.2–5 Hz at τ = 0.25 s): the DC motor (τ = 0.9 ms) explored at 0.2–5 Hz
    froze a policy within 1.1× of the LQR's cost on 3 of 5 seeds, at 55–1400 Hz on 5 of 5."""

    def _cross(self) -> list[str]:
        if self.f_min > self.f_max:
            return [f"exploration.f_min must be <= exploration.f_max, got {self.f_min!r} > {self.f_max!r}"]
        return []


# --- P update and law -------------------------------------------------------------------------------
_P_RULES = {"speed": _POSITIVE, "hold_until_model": _FLAG, "warm_time": _NONNEG}


@dataclass(frozen=True)
class RK4(_Component):
    """The paper's form: the P-ODE integrated by RK4 over each control interval, and u = −R⁻¹g'PΦ.

    The RK4 substeps come from a stiffness bound of the P-ODE, at most
    ``max_substeps``; where stability needs more, the update integrates only the
    P-time those steps reach stably (:class:`solcasadi.pupdate.PUpdate`), so one update
    costs at most 2 · ``max_substeps`` RK4 steps.
    """

    name: ClassVar[str] = "p_update"
    kind: ClassVar[str] = "continuous"
    _rules: ClassVar[dict] = {**_P_RULES, "substeps": _count(lambda v: v >= 1, ">= 1"),
                              "max_substeps": _count(lambda v: v >= 1, ">= 1"), "warm_step": _POSITIVE}

    substeps: int = 2
    """RK4 steps of P per control update, at least."""
    max_substeps: int = 8
    """The most RK4 steps of one update: every update of the pendulum, Lorenz and the
    cartpole then fits the 10 ms control period on a 168 MHz Cortex-M4F."""
    speed: float = 1.0
    """P-ODE time per real second (1: the paper).  The suggested settings use 10: P from
    P₀ = 0 must converge before an unstable plant drifts away (cart-pendulum 15/20
    against 5/20 at 1)."""
    hold_until_model: bool = False
    """Hold P at P₀ until the first model is fitted (False: integrate from the first step,
    the paper's loop).  Under Lorenz's stiff first model a P grown without a model gave
    inputs of 10⁴–10⁵ (13/20 seeds left D); held, 20/20.  The suggested settings hold it."""
    warm_time: float = 0.0
    """P-time integrated at the current state when the first model appears and at an
    episode start whose P was reset (0: no warm start).  A control update runs at most
    :func:`solcasadi.pupdate.warm_chunk` of its updates; the rest follow at the next control
    updates, so that no step pays for all of a large plant's warm start."""
    warm_step: float = 0.02
    """P-time of each update of that warm start (at most twice ceil(warm_time/warm_step)
    updates, to make up what a capped update did not cover)."""

    def _cross(self):
        if self.max_substeps < self.substeps:
            return [f"p_update.max_substeps must be >= substeps ({self.substeps}), got {self.max_substeps}"]
        return []


@dataclass(frozen=True)
class SampledData(_Component):
    """The sampled-data form (:mod:`solcasadi.sampled`): the model's zero-order hold over the
    control interval, P by the discrete Riccati difference equation, the discrete LQR law.

    For sample periods not small against the closed loop's time constants: the double
    pendulum regulates 97/120 of its ±0.2 rad starts (seeds 600–719) against 90/120 with
    the continuous law.
    """

    name: ClassVar[str] = "p_update"
    kind: ClassVar[str] = "sampled"
    _rules: ClassVar[dict] = dict(_P_RULES)

    speed: float = 1.0
    """Riccati iterations per control interval (a fraction carries over to the next)."""
    hold_until_model: bool = False
    """Hold P at P₀ until the first model is fitted."""
    warm_time: float = 0.0
    """P-time of the warm start when the first model appears and at an episode start whose
    P was reset: round(warm_time / T) iterations at once (0: none)."""


@dataclass(frozen=True)
class ControlLaw(_Component):
    """How the law's input meets the bounds, and which state it sees."""

    name: ClassVar[str] = "control"
    _rules: ClassVar[dict] = {"saturation": _choice(SATURATIONS), "state_filter": _count(lambda v: v >= 1, ">= 1")}

    saturation: str = "clip"
    """``'clip'`` cuts u at the bounds; ``'tanh'`` maps it through c + r·tanh((u − c)/r)
    (c, r the centre and half-width of the bounds: smooth, never at the bounds), for an
    actuator that must not bang (``solcasadi robustness limits``)."""
    state_filter: int = 1
    """L: the law and the P update see the newest-sample value of the least-squares line
    through the last L measured states (a causal Savitzky–Golay filter; 1: the measured
    state).  It cuts white noise to √((4L−2)/(L(L+1))) with no lag on a ramp;
    ``solcasadi robustness noise`` uses 10.  Identification always sees the raw samples."""


#: Every component: (attribute of SOLSettings, its variants).  The one list the docs, the
#: flat-name mapping and the code generator read.
COMPONENTS = {
    "identification": (Identification,),
    "database": (FifoDatabase, DecayingDatabase),
    "derivative": (Midpoint, Backward, Measured, Smoothed),
    "exploration": (Exploration,),
    "p_update": (RK4, SampledData),
    "control": (ControlLaw,),
}
_KINDS = {name: {cls.kind: cls for cls in variants} for name, variants in COMPONENTS.items() if len(variants) > 1}


@dataclass(frozen=True)
class SOLSettings:
    """The tuning of the online loop: the loop itself and one component per part of the method.

    Parameters
    ----------
    h : float
        Sample period in seconds (paper: 5 ms).
    control_every : int
        Control, P and model update every this many samples (paper: 2, i.e. 100 Hz).
    seed : int
        Seed of the exploration signal.
    identification : Identification
    database : FifoDatabase or DecayingDatabase
    derivative : Midpoint, Backward, Measured or Smoothed
    exploration : Exploration
    p_update : RK4 or SampledData
    control : ControlLaw

    Examples
    --------
    >>> from solcasadi import settings as S
    >>> s = S.SOLSettings(h=0.005, exploration=S.Exploration(amplitude=0.5, time=1.0),
    ...                   database=S.FifoDatabase(capacity=200))
    >>> s.with_(**{"identification.ridge": 1e-4}).identification.ridge
    0.0001
    """

    h: float = 0.005
    """Sample period in seconds (paper: 5 ms)."""
    control_every: int = 2
    """Control (and P, and model) update every this many samples (paper: 2, i.e. 100 Hz)."""
    seed: int = 0
    """Seed of the exploration signal."""
    identification: Identification = Identification()
    """Online SINDy (:class:`Identification`)."""
    database: FifoDatabase | DecayingDatabase = FifoDatabase()
    """The samples the regression sees (:class:`FifoDatabase` or :class:`DecayingDatabase`)."""
    derivative: Midpoint | Backward | Measured | Smoothed = Midpoint()
    """How ẋ is obtained (:class:`Midpoint`, :class:`Backward`, :class:`Measured`, :class:`Smoothed`)."""
    exploration: Exploration = Exploration()
    """The exploration signal (:class:`Exploration`)."""
    p_update: RK4 | SampledData = RK4()
    """The P update and the form of the law (:class:`RK4` or :class:`SampledData`)."""
    control: ControlLaw = ControlLaw()
    """Saturation and the state the law sees (:class:`ControlLaw`)."""

    _rules: ClassVar[dict] = {"h": _POSITIVE, "control_every": _count(lambda v: v >= 1, ">= 1"),
                              "seed": _count(lambda v: v >= 0, ">= 0")}

    def __post_init__(self):
        wrong_type, wrong_value = [], []
        for name, (is_type, type_name, test, text) in self._rules.items():
            v = getattr(self, name)
            if not is_type(v):
                wrong_type.append(f"{name} must be {type_name}, got {type(v).__name__} {v!r}")
            elif not test(v):
                wrong_value.append(f"{name} must be {text}, got {v!r}")
        for name, variants in COMPONENTS.items():
            v = getattr(self, name)
            if not isinstance(v, variants):
                wrong_type.append(f"{name} must be {' or '.join(c.__name__ for c in variants)}, "
                                  f"got {type(v).__name__} {v!r}")
        if not wrong_type:
            wrong_value += self._cross()
        _raise(wrong_type, wrong_value)

    def _cross(self) -> list[str]:
        out = []
        cap = self.database.capacity
        if self.identification.min_samples > cap:
            out.append(f"identification.min_samples must be <= the database's {cap} samples, got "
                       f"{self.identification.min_samples}")
        if self.identification.admit_noise > 0 and isinstance(self.derivative, Measured):
            out.append("identification.admit_noise must be 0 with a Measured derivative (no noise to estimate), "
                       f"got {self.identification.admit_noise!r}")
        return out

    # --- changes ------------------------------------------------------------------------------
    def with_(self, **changes) -> "SOLSettings":
        """A copy with some settings changed.

        Keys are loop fields (``h``), components (``p_update=SampledData()``), dotted
        component fields (``"identification.ridge"``, ``"p_update.speed"``) or the flat
        names of solcasadi 0.6 (:data:`FLAT_NAMES`: ``ridge``, ``law='sampled'``, ...).
        A name that is none of these raises :class:`ParameterError` with the names it
        is close to.
        """
        return _apply(self, changes)

    def as_dict(self) -> dict:
        """The nested form (the JSON ``settings``): version, loop fields, one dict per component."""
        out = {"version": SETTINGS_VERSION, "h": self.h, "control_every": self.control_every, "seed": self.seed}
        for name in COMPONENTS:
            out[name] = getattr(self, name).as_dict()
        return out

    @classmethod
    def from_dict(cls, d: dict) -> "SOLSettings":
        """Settings from :meth:`as_dict`'s nested form, or from the flat dict of solcasadi 0.6.

        Raises
        ------
        ParameterError
            On an unknown or removed name (the message names it and its replacement).
        """
        if not isinstance(d, dict):
            raise ArgumentError(f"settings must be a dict, got {type(d).__name__}")
        if "version" not in d:
            return from_flat(d)
        if d["version"] != SETTINGS_VERSION:
            raise ParameterError(f"settings version {d['version']!r} is not {SETTINGS_VERSION}, the one this "
                                 "solcasadi reads")
        kw = {k: d[k] for k in ("h", "control_every", "seed") if k in d}
        for name, variants in COMPONENTS.items():
            if name in d:
                kw[name] = _component_from_dict(name, variants, d[name])
        unknown = sorted(set(d) - set(kw) - {"version"})
        if unknown:
            raise ParameterError(f"settings has unknown entries {unknown}")
        return cls(**kw)


def _component_from_dict(name, variants, d):
    d = dict(d)
    kind = d.pop("kind", "")
    cls = _KINDS[name].get(kind) if name in _KINDS else variants[0]
    if cls is None:
        raise ParameterError(f"{name} kind {kind!r} is not one of {sorted(_KINDS[name])}")
    if name == "identification" and isinstance(d.get("forgetting"), dict):
        d["forgetting"] = Forgetting(**d["forgetting"])
    own = {f.name for f in fields(cls)}
    bad = sorted(set(d) - own)
    if bad:
        raise ParameterError(f"{name} ({cls.__name__}) has no field {', '.join(bad)}")
    return cls(**d)


# --- names: dotted, flat (solcasadi 0.6) and removed ------------------------------------------------
#: The flat field names of solcasadi 0.6 and the dotted name each maps to.  Four of them pick a
#: variant instead: ``decay_samples`` (0: FifoDatabase, N: DecayingDatabase(memory=N)), ``law``
#: ('continuous': RK4, 'sampled': SampledData), ``derivative`` (a kind of :data:`DERIVATIVES`),
#: and the zero of ``weight_sigma``, ``forget_tol`` and ``law_filter`` (off).
FLAT_NAMES = {
    "threshold": "identification.threshold", "min_samples": "identification.min_samples",
    "ridge": "identification.ridge", "model_class": "identification.model_class",
    "model_class_until": "identification.model_class_until",
    "admit_tol": "identification.admit_tol", "admit_noise": "identification.admit_noise",
    "admit_floor": "identification.admit_floor", "weight_sigma": "identification.row_weight",
    "forget_tol": "identification.forgetting.tol", "forget_after": "identification.forgetting.after",
    "forget_explore": "identification.forgetting.explore_time",
    "capacity": "database.capacity", "decay_samples": "database.memory",
    "derivative": "derivative", "smooth_window": "derivative.window", "smooth_order": "derivative.order",
    "explore_amplitude": "exploration.amplitude", "explore_time": "exploration.time",
    "explore_episodes": "exploration.every_episode", "explore_fmin": "exploration.f_min",
    "explore_fmax": "exploration.f_max",
    "law": "p_update", "p_substeps": "p_update.substeps", "p_max_substeps": "p_update.max_substeps",
    "p_speed": "p_update.speed", "p_from_model": "p_update.hold_until_model",
    "p_warm_time": "p_update.warm_time", "p_warm_step": "p_update.warm_step",
    "saturation": "control.saturation", "law_filter": "control.state_filter",
}

#: Names that no longer exist, with what replaces them (an error names the replacement).
REMOVED_NAMES = {
    "sample_every": "removed in 0.7 (no shipped system used it): sample at the period you want the model to see",
    "p_method": "removed in 0.7: the P update is RK4 (p_update=RK4(), bounded by max_substeps) or "
                "SampledData; the exact Riccati flow gave fewer regulated starts",
    "weight_metric": "removed in 0.7: the row weight is exp(-x'Qx/sigma^2), in the cost's metric",
    "p_limit": "removed in 0.7: an update past max|P| = 1e8 (solcasadi.pupdate.P_LIMIT) is rejected",
    "early_model": "renamed model_class in 0.6, now identification.model_class",
    "early_samples": "renamed model_class_until in 0.6, now identification.model_class_until",
    "prior_weight": "removed (no shipped system used it)",
    "explore_floor": "removed (no shipped system used it)",
    "probe_time": "removed (no shipped system used it)",
    "explore_amplitude_later": "removed (exploration.amplitude holds for every episode)",
}

_LOOP = ("h", "control_every", "seed")


def setting_names() -> list[str]:
    """Every name :meth:`SOLSettings.with_` takes: loop fields, components, dotted fields, flat names."""
    names = list(_LOOP) + list(COMPONENTS)
    for name, variants in COMPONENTS.items():
        for cls in variants:
            names += [f"{name}.{f.name}" for f in fields(cls) if f"{name}.{f.name}" not in names]
    names += ["identification.forgetting." + f.name for f in fields(Forgetting)]
    return names + list(FLAT_NAMES)


def _unknown(key: str) -> ParameterError:
    if key in REMOVED_NAMES:
        return ParameterError(f"setting {key!r} is {REMOVED_NAMES[key]}")
    close = difflib.get_close_matches(key, setting_names(), n=3, cutoff=0.6)
    hint = f"; did you mean {' or '.join(repr(c) for c in close)}?" if close else \
        "; the settings: docs/settings.rst (solcasadi.settings.setting_names())"
    return ParameterError(f"unknown setting {key!r}{hint}")


_VARIANT_FIELDS = {"database.memory", "p_update", "derivative"}


def _apply(s: SOLSettings, changes: dict) -> SOLSettings:
    """``s`` with ``changes`` (loop, component, dotted or flat names) applied, validated once."""
    loop, comps, dotted = {}, {}, {}
    for key, v in changes.items():
        if not isinstance(key, str):
            raise ArgumentError(f"setting names must be str, got {key!r}")
        if key in _LOOP:
            loop[key] = v
        elif key in COMPONENTS and not (key in FLAT_NAMES and isinstance(v, str)):
            comps[key] = v
        elif key in FLAT_NAMES:
            dotted[FLAT_NAMES[key]] = (key, v)
        elif "." in key and key.split(".")[0] in COMPONENTS:
            dotted[key] = (key, v)
        else:
            raise _unknown(key)
    # variants first (a kind switch carries the fields both variants have), then fields
    cur = {name: comps.get(name, getattr(s, name)) for name in COMPONENTS}
    fields_of = {}                                       # plain fields, set together per component
    for target in sorted(dotted, key=lambda t: t not in _VARIANT_FIELDS and not t.endswith(("row_weight", ".tol"))):
        key, v = dotted[target]
        cur = _set(cur, target, key, v, fields_of)
    for name, changed in fields_of.items():             # so a rule between two fields sees both changes
        cur[name] = cur[name].with_(**changed)
    return replace(s, **loop, **cur)


def _switch(comp, cls, **extra):
    """A component of variant ``cls`` with the fields it shares with ``comp`` kept."""
    own = {f.name for f in fields(cls)}
    kept = {f.name: getattr(comp, f.name) for f in fields(comp) if f.name in own}
    return cls(**{**kept, **extra})


def _set(cur: dict, target: str, key: str, v, fields_of: dict) -> dict:
    cur = dict(cur)
    if target == "database.memory":                      # decay_samples: 0 is a FIFO
        if not _is_int(v):
            raise ArgumentError(f"{key} must be an integer, got {type(v).__name__} {v!r}")
        if v < 0:
            raise ParameterError(f"{key} must be an integer >= 0 (0: a FIFO database), got {v!r}")
        cur["database"] = DecayingDatabase(memory=v) if v else FifoDatabase(
            capacity=getattr(cur["database"], "capacity", FifoDatabase.capacity))
        return cur
    if target in ("p_update", "derivative") and not isinstance(v, str):
        raise ArgumentError(f"{key} must be a str, got {type(v).__name__} {v!r}")
    if target == "p_update":                             # law
        cls = {"continuous": RK4, "sampled": SampledData}.get(v)
        if cls is None:
            raise ParameterError(f"{key} must be one of {{'continuous', 'sampled'}}, got {v!r}")
        cur["p_update"] = cur["p_update"] if isinstance(cur["p_update"], cls) else _switch(cur["p_update"], cls)
        return cur
    if target == "derivative":
        cls = _KINDS["derivative"].get(v)
        if cls is None:
            raise ParameterError(f"{key} must be one of {set(DERIVATIVES)}, got {v!r}")
        cur["derivative"] = cur["derivative"] if isinstance(cur["derivative"], cls) else cls()
        return cur
    if target == "identification.row_weight" and key == "weight_sigma" and _is_number(v) and v == 0:
        v = None                                         # 0.6's "unweighted"
    if target == "control.state_filter" and key == "law_filter" and _is_int(v) and v == 0:
        v = 1                                            # 0.6's "off"
    parts = target.split(".")
    comp = cur[parts[0]]
    if parts[1:2] == ["forgetting"] and len(parts) == 3:  # identification.forgetting.FIELD
        forgetting = comp.forgetting
        if parts[2:] == ["tol"] and key == "forget_tol" and _is_number(v) and v == 0:
            cur[parts[0]] = comp.with_(forgetting=None)  # 0.6's forget_tol=0: off
            return cur
        if forgetting is None:
            if parts[2:] != ["tol"]:
                raise ParameterError(f"{key} sets a field of identification.forgetting, which is off; turn it "
                                     "on first (identification.forgetting.tol, or forget_tol in 0.6's names)")
            forgetting = Forgetting()
        cur[parts[0]] = comp.with_(forgetting=forgetting.with_(**{parts[2]: v}))
        return cur
    name = parts[1]
    if name not in {f.name for f in fields(comp)}:
        other = [c.__name__ for c in COMPONENTS[parts[0]] if name in {f.name for f in fields(c)}]
        if other:
            raise ParameterError(f"{key} is a field of {' and '.join(other)}, but this {parts[0]} is "
                                 f"{type(comp).__name__}")
        raise _unknown(key)
    fields_of.setdefault(parts[0], {})[name] = v
    return cur


def from_flat(d: dict) -> SOLSettings:
    """Settings from the flat dict of solcasadi 0.6 (a saved file of format 2, a JSON ``settings``).

    Fields the chosen variants do not have (0.6 kept them, unused: ``p_substeps`` under
    ``law='sampled'``, ``smooth_window`` with another derivative) are dropped; a removed
    setting at its 0.6 default is dropped too, at any other value it is refused, since
    the controller would not behave as saved.
    """
    d = dict(d)
    if "early_model" in d:                               # format 1's name of the model class
        model, until = d.pop("early_model"), d.pop("early_samples", 0)
        d["model_class"] = "full" if until == 0 else model
        d["model_class_until"] = None if until == 0 or until >= 10 ** 9 else until
    if not d.get("weight_sigma") or d.get("weight_metric") == "Q":
        d.pop("weight_metric", None)                     # unused without weights; Q is the one kept
    if d.get("model_class", "full") == "full":
        d.pop("model_class_until", None)                 # unused with the full class
    inert = {"sample_every": 1, "p_method": "rk4", "p_limit": 1e8, "weight_metric": "Q",
             "prior_weight": 0.0, "explore_floor": 0.0, "probe_time": 0.0, "explore_amplitude_later": None}
    for name, value in inert.items():
        if name in d and d.pop(name) != value:
            raise ParameterError(f"setting {name}: {REMOVED_NAMES[name]}; a controller saved with another value "
                                 "would not behave as saved")
    if "p_max_substeps" in d and d["p_max_substeps"] is None:
        raise ParameterError("setting p_max_substeps=None (unbounded RK4): removed in 0.7; every P update is "
                             "bounded (p_update.max_substeps)")
    s = SOLSettings().with_(law=d.pop("law", "continuous"), decay_samples=d.pop("decay_samples", 0),
                            derivative=d.pop("derivative", "midpoint"))
    if isinstance(s.database, DecayingDatabase):
        d.pop("capacity", None)                          # the decaying database's size is its memory
    if not d.get("forget_tol"):
        d.pop("forget_after", None)
        d.pop("forget_explore", None)
    for key in list(d):
        comp, _, name = FLAT_NAMES.get(key, "").partition(".")
        if comp in ("p_update", "derivative") and name not in {f.name for f in fields(getattr(s, comp))}:
            d.pop(key)                                   # a field the variant does not have: it was unused
    return s.with_(**d)


def parse_assignment(text: str) -> tuple:
    """``"NAME=VALUE"`` → (NAME, value), as the command line's ``--set`` reads it.

    NAME is a loop field, a dotted component field (``identification.ridge``) or a flat
    name of 0.6 (``ridge``).  VALUE is read as JSON (``20``, ``true``, ``null``,
    ``"odd"``), else as a Python literal (``1e-3``, ``True``, ``None``), else as the
    text itself (``law=sampled``).  Whether NAME exists and VALUE fits it is checked by
    :meth:`SOLSettings.with_`.

    Raises
    ------
    ParameterError
        If ``text`` is not NAME=VALUE with NAME a dotted Python name.
    """
    key, eq, raw = str(text).partition("=")
    key, raw = key.strip(), raw.strip()
    if not eq or not all(part.isidentifier() for part in key.split(".")):
        raise ParameterError(f"{text!r} is not NAME=VALUE (e.g. --set identification.ridge=1e-3)")
    for read in (json.loads, ast.literal_eval):
        try:
            return key, read(raw)
        except (ValueError, SyntaxError):
            pass
    return key, raw


def _refuse_flat_keywords(kwargs) -> None:
    """A flat 0.6 keyword given to the constructor: say where it went."""
    own = {f.name for f in fields(SOLSettings)}
    for k in kwargs:
        if k in own:
            continue
        if k in FLAT_NAMES:
            raise ArgumentError(f"SOLSettings has no field {k!r}: it is {FLAT_NAMES[k]} "
                                f"(SOLSettings().with_({k}=...) maps the 0.6 name)")
        if k in REMOVED_NAMES:
            raise ArgumentError(f"SOLSettings has no field {k!r}: {REMOVED_NAMES[k]}")


_dataclass_init = SOLSettings.__init__


def _init(self, *args, **kwargs):
    _refuse_flat_keywords(kwargs)           # before the dataclass's bare "unexpected keyword"
    _dataclass_init(self, *args, **kwargs)


_init.__doc__, _init.__wrapped__ = _dataclass_init.__doc__, _dataclass_init
SOLSettings.__init__ = _init
del MISSING, field
