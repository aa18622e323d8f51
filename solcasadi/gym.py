"""Learn to control a gymnasium environment online: ``solcasadi.gym.learn(env)``.

One SOLController drives the environment through its public ``reset``/``step``
API over a number of episodes; the model, the database and P carry over from
one episode to the next (the learning accumulates).  The reward is ignored:
the controller minimises its own quadratic cost, and the environment only
supplies states, time and input bounds.

What is taken from the environment
----------------------------------
* **h**, the sample period: ``env.unwrapped.dt`` (MuJoCo: timestep × frame
  skip; Pendulum-v1: 0.05 s).  Without it, ``1/metadata['render_fps']`` with a
  warning; or pass ``h=``.
* **the input bounds**: the ``Box`` action space's ``low``/``high`` (any
  bounds, asymmetric ones included; the law is saturated at them).  The
  controller's u = 0 is the action ``u_rest``, by default the centre of the
  action space (where ``RescaleAction`` keeps the env's zero); its bounds are
  the action space's less ``u_rest``.
* **the state**: a callable ``state(env) -> ndarray``.  Defaults: Pendulum-v1
  → [θ, θ̇] from ``env.unwrapped.state``; MuJoCo envs → ``concatenate(qpos,
  qvel)`` of ``env.unwrapped.data`` (the full simulator state, which is not
  always the observation); any other env → the observation itself.
* **angles**: only the state indices given in ``angles`` are wrapped to
  (−π, π] (Pendulum-v1: θ; MuJoCo: none unless declared).  When a declared
  angle wraps between two samples no derivative is formed across the jump.

The default problem (see :func:`default_problem`)
-------------------------------------------------
* bases Φ = {1, x, x²} (component-wise squares), or per env:
  Pendulum-v1 → {1, x, sin x} (its θ̈ is linear in sin θ and u);
* Q = diag(1/s_i²) for state scales s (default 1; Pendulum-v1 s = (1, √10),
  the proportions of its reward θ² + 0.1θ̇²), R = 1/a² for the action
  half-range a (full input at a unit-scale error; Pendulum-v1 R = 0.01, its
  reward's proportion ×10, which keeps the law inside |u| ≤ 2 near upright),
  γ = 0.1.

The default settings (see :func:`default_settings`)
---------------------------------------------------
:func:`solcasadi.suggest_settings` (problem, h, episodes) with the fields
that an episode which may end (terminate) within a second needs changed:
exploration at 5 % of the action half-range for 1 s (the suggested quarter
of the range topples InvertedPendulum's pole), the first fit after 2n+2
samples (the pole falls before 2K), the linear model class for the whole
run (ten samples cannot fit the full class, and a plant held at rest gives
no data for it later), P warmed up for 0.5 s of P-time when a model first
appears, no ridge, the sampled-data law of :mod:`solcasadi.sampled`
(``p_update=SampledData()``: MuJoCo's 20–50 ms steps are coarse against a
balancing loop) and the rows weighted by exp(−x̃ᵀQx̃/0.25)
(``identification.row_weight=0.5``: an episode ends far from the reference,
where the linear model does not hold).
For every env, P runs at real time, so that a step fits in the env's dt
(the suggested 10× costs InvertedPendulum 0.27 dt of CPU per step at the
median, against 0.02, and Pendulum-v1 2.9 dt on the step of its first fit).
Pendulum-v1, whose episodes do not end early, takes the other suggested
settings as they are.
Any setting can be overridden with ``settings={...}`` (the names of
:meth:`SOLSettings.with_ <solcasadi.SOLSettings.with_>`, e.g.
``{"identification.ridge": 1e-4}``).
"""

from __future__ import annotations

import time
import warnings
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from . import bases as B
from .controller import SOLController
from .settings import SampledData, SOLSettings
from .exceptions import ArgumentError, DimensionError, ParameterError
from .problem import SOLProblem
from .suggest import DEFAULT_TIME_SCALE, full_class_samples, suggest_settings

__all__ = ["learn", "LearnResult", "EpisodeRecord", "env_id", "default_state", "default_angles",
           "default_problem", "default_settings", "rest_action", "default_success", "sample_period", "action_bounds",
           "pendulum_v1_state", "mujoco_state", "wrap_angles"]


# --- what the env provides ------------------------------------------------------------------------
def env_id(env) -> str:
    """The registered id of an env (``'Pendulum-v1'``), or '' for an unregistered one."""
    spec = getattr(env, "spec", None) or getattr(getattr(env, "unwrapped", env), "spec", None)
    return getattr(spec, "id", "") or ""


def _family(env) -> str:
    """'pendulum' for Pendulum-v*, 'mujoco' for an env with MuJoCo data, else 'other'."""
    if env_id(env).startswith("Pendulum-"):
        return "pendulum"
    data = getattr(env.unwrapped, "data", None)
    if data is not None and hasattr(data, "qpos") and hasattr(data, "qvel"):
        return "mujoco"
    return "other"


def action_bounds(env) -> tuple[np.ndarray, np.ndarray]:
    """(low, high) of a Box action space, as float vectors.

    Raises
    ------
    ArgumentError
        If ``env.action_space`` is not a gymnasium ``Box`` (SOL's law is continuous).
    """
    from gymnasium import spaces
    space = getattr(env, "action_space", None)
    if not isinstance(space, spaces.Box):
        raise ArgumentError(f"env.action_space must be a gymnasium.spaces.Box (continuous inputs), "
                            f"got {space!r}; SOL computes a continuous input")
    low = np.asarray(space.low, dtype=float).reshape(-1)
    high = np.asarray(space.high, dtype=float).reshape(-1)
    return low, high


def sample_period(env, h: float | None = None) -> float:
    """The env's time between steps: ``h`` if given, else ``env.unwrapped.dt``, else 1/render_fps."""
    if h is None:
        h = getattr(env.unwrapped, "dt", None)
        if h is None:
            fps = (getattr(env, "metadata", None) or {}).get("render_fps")
            if not fps:
                raise ParameterError("h: the env has no dt attribute and no metadata['render_fps']; "
                                     "pass h= (seconds between env.step calls)")
            warnings.warn(f"the env has no dt; using h = 1/render_fps = {1.0 / fps:g} s (pass h= if wrong)",
                          stacklevel=3)
            h = 1.0 / fps
    try:
        h = float(h)
    except (TypeError, ValueError):
        raise ParameterError(f"h must be a number of seconds > 0, got {h!r}") from None
    if not (np.isfinite(h) and h > 0):
        raise ParameterError(f"h must be a number of seconds > 0, got {h!r}")
    return h


def wrap_angles(x: np.ndarray, angles) -> np.ndarray:
    """x with the entries at ``angles`` wrapped to (−π, π]; the others untouched."""
    x = np.array(x, dtype=float)
    if len(angles):
        a = x[angles]
        x[angles] = np.pi - np.mod(np.pi - a, 2 * np.pi)
    return x


def pendulum_v1_state(env) -> np.ndarray:
    """Pendulum-v1's [θ, θ̇] (θ = 0 upright, not wrapped) from ``env.unwrapped.state``."""
    return np.asarray(env.unwrapped.state, dtype=float).reshape(-1).copy()


def mujoco_state(env) -> np.ndarray:
    """A MuJoCo env's full state ``concatenate(data.qpos, data.qvel)``."""
    d = env.unwrapped.data
    return np.concatenate([np.asarray(d.qpos, dtype=float).ravel(), np.asarray(d.qvel, dtype=float).ravel()])


def default_state(env) -> Callable:
    """The state callable used when none is given (module docstring)."""
    fam = _family(env)
    if fam == "pendulum":
        return pendulum_v1_state
    if fam == "mujoco":
        return mujoco_state
    last = {}

    def observation_state(env_):      # the last observation learn() saw
        return np.asarray(last["obs"], dtype=float).ravel()
    observation_state.last = last
    return observation_state


def default_angles(env) -> list[int]:
    """The state indices wrapped by default: θ (index 0) on Pendulum-v1, none elsewhere."""
    return [0] if _family(env) == "pendulum" else []


def default_success(env, h: float) -> Callable:
    """Pendulum-v1: |θ| < 0.1 over the last second; any other env: the episode ran to its
    time limit without terminating."""
    if _family(env) == "pendulum":
        last = max(1, int(round(1.0 / h)))

        def upright(rec):
            x = np.asarray(rec["x"])
            return bool(len(x) > last and np.all(np.abs(x[-last:, 0]) < 0.1))
        return upright

    limit = getattr(getattr(env, "spec", None), "max_episode_steps", None)

    def full_length(rec):
        return bool(not rec["terminated"] and (limit is None or rec["steps"] >= limit))
    return full_length


def rest_action(env, u_rest=None) -> np.ndarray:
    """The action taken as the controller's u = 0: ``u_rest`` if given, else the centre of the
    action space where both bounds are finite (0 where not).

    The centre is where a wrapper that rescales a symmetric action space (``RescaleAction``)
    keeps the env's own zero.
    """
    low, high = action_bounds(env)
    if u_rest is None:
        return np.where(np.isfinite(low) & np.isfinite(high), 0.5 * (low + high), 0.0)
    try:
        a = np.array(u_rest, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise ArgumentError(f"u_rest must be a numeric vector of {low.size} entries, got {u_rest!r}") from None
    if a.size == 1 and low.size > 1:
        a = np.full(low.size, a[0])
    if a.shape != low.shape:
        raise DimensionError(f"u_rest must have {low.size} entries (the action space's), got {a.size}")
    if not np.all(np.isfinite(a)) or np.any(a < low) or np.any(a > high):
        raise ParameterError(f"u_rest must lie inside the action space [{low}, {high}], got {a}")
    return a


def default_problem(env, n: int, *, bases=None, Q=None, R=None, gamma=None, state_scale=None,
                    u_rest=None) -> SOLProblem:
    """The SOL problem of an env with an n-dimensional state (choices in the module docstring).

    Its input is the action less ``rest_action(env, u_rest)``; its bounds are the action
    space's, shifted by the same amount (asymmetric when the rest is off-centre).
    """
    low, high = action_bounds(env)
    u0 = rest_action(env, u_rest)
    m = low.size
    fam = _family(env)
    if bases is None:
        bases = (B.constant(n) + B.linear(n) + B.sin(n) if fam == "pendulum"
                 else B.constant(n) + B.linear(n) + B.power(n, 2))
    if Q is None:
        s = np.ones(n) if state_scale is None else np.asarray(state_scale, dtype=float).reshape(-1)
        if state_scale is None and fam == "pendulum":
            s = np.array([1.0, np.sqrt(10.0)])
        if s.shape != (n,) or not np.all(np.isfinite(s)) or np.any(s <= 0):
            raise ParameterError(f"state_scale must be {n} finite numbers > 0, got {state_scale!r}")
        Q = np.diag(1.0 / s ** 2)
    if R is None:
        half = 0.5 * (high - low)
        half = np.where(np.isfinite(half) & (half > 0), half, 1.0)
        R = 1.0 / half ** 2
        if fam == "pendulum":
            R = 0.01 * np.ones(m)   # its reward's proportions (u weight 0.001) ×10, inside |u| ≤ 2
    if gamma is None:
        gamma = 0.1
    u_min = np.where(np.isfinite(low), low - u0, -np.inf)
    u_max = np.where(np.isfinite(high), high - u0, np.inf)
    return SOLProblem(bases, m, Q=Q, R=R, gamma=gamma, u_min=u_min, u_max=u_max)


def default_settings(env, problem: SOLProblem, h: float, seed: int = 0, episodes: int = 1) -> SOLSettings:
    """:func:`solcasadi.suggest_settings` for the problem, with the fields an env needs changed
    (module docstring): a MuJoCo env's episode can end before a fit from 2K samples."""
    low, high = action_bounds(env)
    half = 0.5 * (high - low)
    half = float(np.min(np.where(np.isfinite(half), half, 1.0)))
    n = problem.n
    s = suggest_settings(problem, h, episodes=episodes, seed=seed)
    # the envs' measured runs keep the full class from its first fit, the absolute admission
    # floor and no warm start; a step must fit in the env's dt: faster P-time costs RK4 substeps
    ident = s.identification.with_(model_class="full", model_class_until=None, admit_floor=1e-3,
                                   min_samples=full_class_samples(problem, h, DEFAULT_TIME_SCALE))
    if _family(env) == "pendulum":
        return s.with_(identification=ident, p_update=s.p_update.with_(speed=1.0, warm_time=0.0, warm_step=0.02))
    return s.with_(identification=ident.with_(min_samples=2 * n + 2, ridge=0.0, model_class="linear",
                                              row_weight=0.5),
                   exploration=s.exploration.with_(amplitude=0.05 * half, time=1.0),
                   p_update=SampledData(speed=1.0, hold_until_model=s.p_update.hold_until_model, warm_time=0.5))


def _settings(env, problem, h, seed, episodes, settings) -> SOLSettings:
    if settings is None or isinstance(settings, dict):
        base = default_settings(env, problem, h, seed, episodes)
        try:
            s = base.with_(**(settings or {}))
        except (TypeError, ValueError) as e:
            raise ParameterError(f"settings: {e}") from None
        if "seed" not in (settings or {}):
            s = s.with_(seed=seed)
    elif isinstance(settings, SOLSettings):
        s = settings
    else:
        raise ArgumentError(f"settings must be a SOLSettings, a dict of overrides or None, "
                            f"got {type(settings).__name__}")
    if not np.isclose(s.h, h, rtol=1e-9, atol=0.0):
        raise ParameterError(f"settings.h = {s.h:g} s but the env steps every {h:g} s; "
                             "the model would be identified on the wrong time scale")
    return s


# --- results --------------------------------------------------------------------------------------
class EpisodeRecord(dict):
    """One episode: a dict whose keys are also attributes (``rec.steps``, ``rec['return']``).

    Keys: ``episode`` (0-based), ``steps``, ``terminated``, ``truncated``
    (the env's time limit; reported apart from termination), ``return`` (the sum
    of the env's rewards; also ``return_``), ``success`` (the predicate's verdict),
    ``x`` (steps+1 × n states, angles wrapped), ``u`` (steps × m inputs applied),
    ``rewards``, ``step_time`` (wall seconds of each controller + env step),
    ``step_cpu`` (CPU seconds of this thread in each step: the wall time less the
    time the OS gave to other processes),
    ``p_resets`` (P resets to P₀ by the controller during the episode).
    """

    def __getattr__(self, name):
        try:
            return self["return" if name == "return_" else name]
        except KeyError:
            raise AttributeError(name) from None


@dataclass
class LearnResult:
    """What :func:`learn` returns.

    Attributes
    ----------
    episodes : list of EpisodeRecord
    controller : SOLController
        The learned controller (model ``Xi``, ``P``, ``equations()``); keep stepping it,
        or freeze it with ``controller.learning = False``.
    problem : SOLProblem
    settings : SOLSettings
    h : float
        The env's sample period.
    state, angles, u_rest :
        The state callable, the wrapped state indices and the rest action used.
    """

    episodes: list
    controller: SOLController
    problem: SOLProblem
    settings: SOLSettings
    h: float
    state: Callable = field(repr=False, default=None)
    angles: list = field(default_factory=list)
    u_rest: np.ndarray = None

    @property
    def first_success(self) -> int | None:
        """Index of the first successful episode (None if none)."""
        return next((r["episode"] for r in self.episodes if r["success"]), None)

    @property
    def steps_to_success(self) -> int | None:
        """Environment steps up to the end of the first successful episode (None if none)."""
        k = self.first_success
        return None if k is None else int(sum(r["steps"] for r in self.episodes[:k + 1]))

    @property
    def success(self) -> bool:
        """Whether any episode succeeded."""
        return self.first_success is not None

    def step_time_ratio(self, clock: str = "wall") -> tuple[float, float]:
        """(median, worst) time of one controller + env step divided by h; ``clock`` 'wall' or 'cpu'."""
        if clock not in ("wall", "cpu"):
            raise ParameterError(f"clock must be 'wall' or 'cpu', got {clock!r}")
        key = "step_time" if clock == "wall" else "step_cpu"
        t = np.concatenate([r[key] for r in self.episodes]) if self.episodes else np.zeros(1)
        return float(np.median(t) / self.h), float(np.max(t) / self.h)


# --- the loop -------------------------------------------------------------------------------------
def _as_indices(name, idx, n):
    try:
        a = [int(i) for i in idx]
    except (TypeError, ValueError):
        raise ArgumentError(f"{name} must be a list of state indices, got {idx!r}") from None
    if any(i < -n or i >= n for i in a):
        raise DimensionError(f"{name} must hold indices in [0, {n}), got {idx!r}")
    return [i % n for i in a]


def _check_learn_arguments(episodes, seed, max_steps, **callables) -> None:
    """The plain arguments of :func:`learn`, each named in its error."""
    if isinstance(episodes, bool) or not isinstance(episodes, (int, np.integer)) or episodes < 1:
        raise ParameterError(f"episodes must be an int >= 1, got {episodes!r}")
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)):
        raise ParameterError(f"seed must be an int, got {seed!r}")
    if max_steps is not None and (isinstance(max_steps, bool) or not isinstance(max_steps, (int, np.integer))
                                  or max_steps < 1):
        raise ParameterError(f"max_steps must be an int >= 1 or None, got {max_steps!r}")
    for name, fn in callables.items():
        if fn is not None and not callable(fn):
            raise ArgumentError(f"{name} must be a callable, got {type(fn).__name__}")


def _continued_controller(controller, n: int, m: int, h: float) -> SOLController:
    """A controller given to :func:`learn` to go on with, checked against the env."""
    if not isinstance(controller, SOLController):
        raise ArgumentError(f"controller must be a SOLController, got {type(controller).__name__}")
    problem = controller.problem
    if problem.n != n or problem.m != m:
        raise DimensionError(f"controller: its problem has n={problem.n}, m={problem.m}; "
                             f"the env gives n={n}, m={m}")
    if not np.isclose(controller.settings.h, h):
        raise ParameterError(f"controller.settings.h = {controller.settings.h:g} s but the env steps every {h:g} s")
    return controller


def _run_episode(env, ctrl: SOLController, ep: int, state_fn, observed, n: int, angles, u0,
                 limit: int) -> EpisodeRecord:
    """One episode of :func:`learn` from the env's current state: step until it ends or ``limit`` steps."""
    dtype = env.action_space.dtype
    resets0 = ctrl.stats.p_resets
    xs, us, rs, ts, cs = [_state(state_fn, env, n, angles)], [], [], [], []
    terminated = truncated = False
    steps = 0
    while steps < limit:
        t0, c0 = time.perf_counter(), time.thread_time()
        if len(xs) > 1 and angles and np.any(np.abs(xs[-1][angles] - xs[-2][angles]) > np.pi):
            ctrl.break_derivative()          # an angle wrapped at ±π: no difference across the jump
        u = u0 + ctrl.step(xs[-1])
        obs, r, terminated, truncated, _ = env.step(np.asarray(u, dtype=dtype))
        if observed is not None:
            observed["obs"] = obs
        x = _state(state_fn, env, n, angles)
        ts.append(time.perf_counter() - t0)
        cs.append(time.thread_time() - c0)
        steps += 1
        xs.append(x)
        us.append(np.asarray(u, dtype=float).copy())
        rs.append(float(r))
        if terminated or truncated:
            break
    if not (terminated or truncated):
        truncated = True                     # cut by max_steps
    rec = EpisodeRecord(episode=ep, steps=steps, terminated=bool(terminated),
                        truncated=bool(truncated and not terminated), x=np.array(xs),
                        u=np.array(us).reshape(steps, -1), rewards=np.array(rs), step_time=np.array(ts),
                        step_cpu=np.array(cs), p_resets=ctrl.stats.p_resets - resets0)
    rec["return"] = float(np.sum(rs))
    return rec


def learn(env, episodes: int = 5, seed: int = 0, *, state: Callable | None = None, angles=None,
          bases=None, Q=None, R=None, gamma=None, state_scale=None, settings=None, h: float | None = None,
          reset_P: bool = False, reset_state: Callable | None = None, reset_options: dict | None = None,
          success: Callable | None = None, max_steps: int | None = None, stop_on_success: bool = False,
          u_rest=None, controller: SOLController | None = None) -> LearnResult:
    """Learn online to control ``env`` over ``episodes`` episodes.

    Parameters
    ----------
    env : gymnasium.Env
        Any env with a ``Box`` action space.
    episodes : int
        Episodes to run (fewer with ``stop_on_success``).
    seed : int
        Seeds the env's first reset (later episodes continue the env's own random stream, so
        runs with seeds S and S+1 share no episode), the exploration and ``reset_state``'s rng.
    state : callable(env) -> array, optional
        The controller's state (default: :func:`default_state`).
    angles : list of int, optional
        State indices to wrap to (−π, π] (default: :func:`default_angles`; ``[]``: none).
    bases, Q, R, gamma, state_scale : optional
        Problem pieces (default: :func:`default_problem`).
    settings : SOLSettings or dict, optional
        A complete SOLSettings (its ``h`` must equal the env's), or a dict of fields to
        change in :func:`default_settings`.
    h : float, optional
        Override the env's sample period.
    reset_P : bool
        Reset P to P₀ at the start of every episode after the controller's first (default False:
        P carries over; with ``controller`` given, its first episode here is reset too).
    reset_state : callable(env, rng), optional
        Called after each ``env.reset``; sets the initial state (e.g.
        ``env.unwrapped.set_state(qpos, qvel)`` or ``env.unwrapped.state = ...``).
        ``rng`` is a ``numpy.random.Generator`` seeded by (seed, episode).
    reset_options : dict, optional
        Passed to ``env.reset(options=...)`` (Pendulum-v1: ``{'x_init': 0.3, 'y_init': 0.3}``).
    success : callable(EpisodeRecord) -> bool, optional
        Whether an episode succeeded (default: :func:`default_success`).
    max_steps : int, optional
        Cut an episode after this many steps (reported as truncated); default: the env's own limit.
    stop_on_success : bool
        Stop after the first successful episode.
    u_rest : array_like, optional
        The action that is the controller's u = 0 (default: :func:`rest_action`, the centre of
        the action space); the controller's bounds are the action space's less u_rest.
    controller : SOLController, optional
        Continue with this controller (its problem and settings) instead of a new one.

    Returns
    -------
    LearnResult

    Raises
    ------
    ArgumentError
        ``env`` without a Box action space; ``state``/``success``/``reset_state`` not callable.
    DimensionError
        A state of changing length, or angle indices out of range.
    ParameterError
        A bad ``h``, ``episodes`` or ``settings``.
    """
    low, _ = action_bounds(env)
    _check_learn_arguments(episodes, seed, max_steps, state=state, reset_state=reset_state, success=success)
    h = sample_period(env, h)
    state_fn = state or default_state(env)
    observed = getattr(state_fn, "last", None)      # the observation-as-state default

    obs, _ = env.reset(seed=int(seed), options=reset_options)
    if observed is not None:
        observed["obs"] = obs
    x0 = np.asarray(state_fn(env), dtype=float).reshape(-1)
    n = x0.size
    angles = _as_indices("angles", default_angles(env) if angles is None else angles, n)
    if controller is None:
        problem = default_problem(env, n, bases=bases, Q=Q, R=R, gamma=gamma, state_scale=state_scale,
                                  u_rest=u_rest)
        if problem.m != low.size:
            raise DimensionError(f"bases/R: the problem has {problem.m} inputs, the action space {low.size}")
        ctrl = SOLController(problem, _settings(env, problem, h, int(seed), int(episodes), settings))
    else:
        ctrl = _continued_controller(controller, n, low.size, h)
    judge = success or default_success(env, h)
    u0 = rest_action(env, u_rest)
    limit = max_steps if max_steps is not None else (
        getattr(getattr(env, "spec", None), "max_episode_steps", None) or 10 ** 9)

    records = []
    for ep in range(int(episodes)):
        if ep > 0:      # the env's own rng goes on from the first reset: seeds S and S+1 share no episode
            obs, _ = env.reset(options=reset_options)
        if reset_state is not None:
            reset_state(env, np.random.default_rng([int(seed), ep]))
        if observed is not None:
            observed["obs"] = obs
        ctrl.reset_episode(reset_P=reset_P and ctrl.stats.samples > 0)   # not before its very first step
        rec = _run_episode(env, ctrl, ep, state_fn, observed, n, angles, u0, limit)
        rec["success"] = bool(judge(rec))
        records.append(rec)
        if stop_on_success and rec["success"]:
            break
    return LearnResult(records, ctrl, ctrl.problem, ctrl.settings, h, state_fn, angles, u0)


def _state(state_fn, env, n, angles) -> np.ndarray:
    x = np.asarray(state_fn(env), dtype=float).reshape(-1)
    if x.size != n:
        raise DimensionError(f"state: the state callable returned {x.size} entries, first {n}")
    return wrap_angles(x, angles)
