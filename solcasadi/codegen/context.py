"""Every value the C templates need, computed from the problem, the settings, the prefix and the plant.

:func:`driver_context` gives the placeholders of ``sol.h.in``, ``sol.c.in`` and ``Makefile.in``;
:func:`plant_context` adds those of ``main.c.in``, ``bench.c.in`` and the plant's part of the
Makefile.  Numbers become C literals here (:func:`c_literal`, :func:`c_array`); the choice of each
settings component's variant becomes a 0/1 flag (``DB_FIFO``, ``PU_SAMPLED``, ``LAW_TANH``, ...)
that the templates test with ``#if`` (``ifeq`` in the Makefile): the one mechanism of the optional
code (see :mod:`solcasadi.codegen`).  The placeholders are named after the settings' components
and fields (``IDENT_THRESHOLD`` is ``identification.threshold``).
"""

from __future__ import annotations

import textwrap

import numpy as np

from .. import __version__
from .. import pupdate
from ..controller import episode_exploration, later_class_columns, model_class_columns
from ..exceptions import ParameterError
from ..identify import FIT_BUDGET, fit_can_spread
from ..problem import SOLProblem
from ..pupdate import WARM_COVERED_RTOL, WARM_UPDATES_FACTOR
from ..sampled import STEPWISE_MAX
from .renderer import fill
from ..settings import COMPONENTS, DecayingDatabase, FifoDatabase, RK4, SampledData, SOLSettings

__all__ = ["driver_context", "plant_context", "settings_doc", "c_literal", "c_array", "c_int_array",
           "MAKEFILE_CFLAGS", "VERSION"]

#: The solcasadi version written into the generated files' banners.
VERSION = __version__
#: The C flags of the generated Makefile (``codegen_bench`` builds with the same).
MAKEFILE_CFLAGS = "-std=c99 -O3 -ffp-contract=fast -Wall -Wextra -Werror -pedantic"


# --- C literals ----------------------------------------------------------------------------
def c_literal(v) -> str:
    """``v`` as a C floating constant that reads back to the same double (repr, with '.0' if integral)."""
    v = float(v)
    if not np.isfinite(v):
        raise ParameterError(f"cannot write the non-finite value {v} as a C constant")
    r = repr(v)
    if not any(ch in r for ch in ".en"):
        r += ".0"
    return r


def c_array(values, per_line: int = 4, indent: str = "  ") -> str:
    """A brace initializer of ``values`` in column-major order, ``per_line`` per line."""
    vals = [c_literal(v) for v in np.asarray(values, float).ravel(order="F")]
    if not vals:
        vals = ["0.0"]
    rows = [", ".join(vals[k:k + per_line]) for k in range(0, len(vals), per_line)]
    return "{\n" + ",\n".join(indent + r for r in rows) + "}"


def c_int_array(values, per_line: int = 16, indent: str = "  ") -> str:
    """A brace initializer of integers."""
    vals = [str(int(v)) for v in np.asarray(values).ravel()] or ["0"]
    rows = [", ".join(vals[k:k + per_line]) for k in range(0, len(vals), per_line)]
    return "{\n" + ",\n".join(indent + r for r in rows) + "}"


def _flag(v) -> int:
    return int(bool(v))


def settings_doc(st: SOLSettings, width: int = 100) -> str:
    """The settings as comment lines of the header, one component per paragraph (``component: field = value``)."""
    lines = [f"h = {st.h!r} s, control_every = {st.control_every}, seed = {st.seed}"]
    for name in COMPONENTS:
        comp = getattr(st, name)
        d = comp.as_dict()
        kind = d.pop("kind", "")
        fields = ", ".join(f"{k} = {v!r}" for k, v in d.items())
        lines.append(f"{name}: {type(comp).__name__}" + (f" ({kind})" if kind else "") + (f": {fields}" if fields else ""))
    out = []
    for line in lines:
        line = line.replace("*/", "* /")              # stays inside the comment
        out += [" *   " + w for w in textwrap.wrap(line, width - 5, subsequent_indent="    ")]
    return "\n".join(out) + "\n"


def _bounds(problem: SOLProblem) -> dict:
    """The input bounds as arrays with per-side flags (an infinite side is not applied), and the centre
    and half-range of saturate_tanh for the inputs with two finite bounds."""
    lo, hi = problem.u_min, problem.u_max
    flo, fhi = np.isfinite(lo), np.isfinite(hi)
    both = flo & fhi
    with np.errstate(invalid="ignore"):                # inf - inf where a side is unbounded (not used)
        mid, half = np.where(both, 0.5 * (lo + hi), 0.0), np.where(both, 0.5 * (hi - lo), 1.0)
    return {"U_LOW_ON": c_int_array(flo), "U_HIGH_ON": c_int_array(fhi),
            "U_LOW": c_array(np.where(flo, lo, 0.0)), "U_HIGH": c_array(np.where(fhi, hi, 0.0)),
            "U_MID": c_array(mid), "U_HALF": c_array(half)}


# --- the driver ------------------------------------------------------------------------------
def prior_context(vals: dict, prior) -> dict:
    """The placeholders the prior model fills (``prior.c.in``, ``prior_state.h.in`` and the driver's
    switches); without a prior each is the prior-free text, so those sources are unchanged."""
    if prior is None:
        return {"PRIOR_STATE": "", "PRIOR_FUNCS": "", "PRIOR_INIT": "", "PRIOR_DECAY_YY": "", "PRIOR_SECOND": "",
                "FIT_BEGIN": "fit_begin", "NO_MODEL": "s->fits == 0", "HAS_MODEL": "s->fits > 0"}
    # Ĝ₀ is zero outside the model class's columns: only that block is written, so a plant whose
    # first fits use a small class (the suggested settings' linear one) gets k² literals, not K²
    live = np.flatnonzero(np.any(prior.gram != 0, axis=0))
    own = dict(vals, PRIOR_XI=c_array(prior.Xi.ravel(order="F")),
               PRIOR_NG=str(len(live)), PRIOR_IDX_LEN=str(max(1, len(live))), PRIOR_IDX=c_int_array(live),
               PRIOR_G_LEN=str(max(1, len(live) ** 2)), PRIOR_G=c_array(prior.gram[np.ix_(live, live)]),
               PRIOR_B=c_array(prior.gram_xi.ravel(order="F")), PRIOR_WEIGHT=c_literal(prior.weight))
    return {"PRIOR_STATE": fill("prior_state.h.in", own), "PRIOR_FUNCS": fill("prior.c.in", own),
            # a fit is the data alone, then the data with the prior's pseudo-samples
            "FIT_BEGIN": "prior_begin",
            "PRIOR_SECOND": ("  if (prior_second(s))\n    while (s->fit_stage != FIT_DONE && s->fit_cost <= FIT_BUDGET * "
                             "(s->fit_samples + 1)) fit_piece(s, &s->fit_cost);\n"),
            # the controller acts on the prior from the first sample (SOLController.has_model), and the
            # warm start is taken there
            "PRIOR_INIT": "  memcpy(s->Xi, PRIOR_XI, sizeof(real) * NX * NK);\n  s->warm_pending = PU_WARM;\n",
            "PRIOR_DECAY_YY": "  for (i = 0; i < NX; ++i) s->yy[i] = s->yy[i] * (real)DB_BETA + xdot[i] * xdot[i];\n",
            "NO_MODEL": "0", "HAS_MODEL": "1"}


def driver_context(problem: SOLProblem, settings: SOLSettings, prefix: str, work: dict, P0: np.ndarray,
                   episodes: int, prior=None) -> dict:
    """The placeholders of ``sol.h.in``, ``sol.c.in`` and ``Makefile.in``.

    ``work`` are the work sizes of the CasADi functions the driver calls
    (:func:`~solcasadi.codegen.functions.work_sizes`); ``prior`` a
    :class:`~solcasadi.prior.ProjectedPrior` or None (:func:`prior_context`).
    """
    st = settings
    n, m, p, K = problem.n, problem.m, problem.p, problem.K
    ident, db, pu, e = st.identification, st.database, st.p_update, st.exploration
    Nd = db.capacity
    lit = c_literal

    # exploration, drawn as the controller draws it (one per episode with exploration.every_episode)
    n_ep = int(episodes) if e.every_episode else 1
    if n_ep < 1:
        raise ParameterError(f"episodes must be >= 1, got {episodes!r}")
    sines = [episode_exploration(m, st, k) for k in range(n_ep)]
    ms = sines[0]
    cols = model_class_columns(problem, st)
    later = later_class_columns(problem, st)
    sampled = isinstance(pu, SampledData)
    rk4 = pu if isinstance(pu, RK4) else RK4()
    n_warm = max(1, int(np.ceil(pu.warm_time / rk4.warm_step)))    # as PUpdate.warm_start
    T = st.control_every * st.h                                      # as SOLController's SampledUpdate
    dt = st.control_every * st.h * pu.speed
    sigma = ident.row_weight
    vals = {
        "P": prefix, "UP": prefix.upper(), "VERSION": VERSION, "NX": n, "NU": m, "NP": p, "NK": K, "ND": Nd,
        **{f"{k}_PAD": f"{v:<6}" for k, v in (("NX", n), ("NU", m), ("NP", p), ("NK", K), ("ND", Nd))},
        "BASES": ", ".join(problem.bases.names).replace("*/", "* /"),   # stays inside the comment
        "SETTINGS_DOC": settings_doc(st),
        "SZ_ARG": work["arg"], "SZ_RES": work["res"], "SZ_IW": work["iw"], "SZ_W": work["w"],
        "NE": p + m, "NLS": 2 * p * p + 2 * p * m + m * m,
        # the variants
        "DB_FIFO": _flag(isinstance(db, FifoDatabase)), "DB_DECAYING": _flag(isinstance(db, DecayingDatabase)),
        "DERIV_MIDPOINT": _flag(st.derivative.kind == "midpoint"),
        "DERIV_BACKWARD": _flag(st.derivative.kind == "backward"),
        "DERIV_MEASURED": _flag(st.derivative.kind == "exact"),
        "PU_RK4": _flag(not sampled), "PU_SAMPLED": _flag(sampled),
        "LAW_CLIP": _flag(st.control.saturation == "clip"), "LAW_TANH": _flag(st.control.saturation == "tanh"),
        "FIT_SPREAD": _flag(fit_can_spread(K, n)),
        # the loop and the identification
        "LOOP_H": lit(st.h), "LOOP_CONTROL_EVERY": st.control_every, "LOOP_SEED": st.seed,
        "IDENT_THRESHOLD": lit(ident.threshold), "IDENT_MIN_SAMPLES": ident.min_samples,
        "IDENT_RIDGE": lit(ident.ridge), "IDENT_ADMIT_TOL": lit(ident.admit_tol),
        "IDENT_ADMIT_FLOOR": lit(ident.admit_floor), "IDENT_MODEL_CLASS": ident.model_class,
        "IDENT_CLASS_MASK": _flag(cols is not None),
        "IDENT_CLASS_COLS": c_int_array(cols if cols is not None else np.zeros(K, bool)),
        "IDENT_CLASS_UNTIL": -1 if ident.model_class_until is None else int(ident.model_class_until),
        "IDENT_LATER_MASK": _flag(later is not None),
        "IDENT_LATER_COLS": c_int_array(later if later is not None else np.zeros(K, bool)),
        "IDENT_ROW_WEIGHT": _flag(sigma is not None),
        "IDENT_ROW_WEIGHT_SIGMA2": lit(sigma ** 2 if sigma is not None else 1.0),
        "Q_WEIGHT": c_array(np.asarray(problem.Q, float).ravel()), "FIT_BUDGET": FIT_BUDGET,
        "DB_BETA": lit(1.0 - 1.0 / db.memory if isinstance(db, DecayingDatabase) else 1.0),
        # the exploration
        "EXPLORE_ON": _flag(np.any(ms.amplitude) and ms.duration > 0), "EXPLORE_TIME": lit(ms.duration),
        "EXPLORE_EVERY_EPISODE": _flag(e.every_episode), "EXPLORE_EPISODES": n_ep, "N_SINES": ms.freqs.shape[1],
        "EXPLORE_AMP": c_array(ms.amplitude),
        "EXPLORE_W": c_array(np.concatenate([(2 * np.pi * q.freqs).ravel() for q in sines])),
        "EXPLORE_PHASE": c_array(np.concatenate([q.phases.ravel() for q in sines])),
        # the P update
        "PU_DT": lit(dt), "PU_HOLD_UNTIL_MODEL": _flag(pu.hold_until_model),
        "PU_SUBSTEPS": rk4.substeps, "PU_MAX_SUBSTEPS": rk4.max_substeps,
        "PU_WARM": _flag(pu.warm_time > 0), "PU_WARM_TIME": lit(pu.warm_time), "PU_WARM_STEPS": n_warm,
        "PU_WARM_DT": lit(pu.warm_time / n_warm if pu.warm_time > 0 else 0.0),
        "PU_WARM_MAX": WARM_UPDATES_FACTOR * n_warm, "PU_WARM_RTOL": lit(WARM_COVERED_RTOL),
        "PU_WARM_CHUNK": pupdate.warm_chunk(problem, rk4.substeps),
        "PU_SD_ITERS": lit(dt / T), "PU_SD_WARM": max(1, int(round(pu.warm_time / T))),
        "PU_SD_STEPWISE": STEPWISE_MAX, "P_LIMIT": lit(pupdate.P_LIMIT),
        "X_REF": c_array(problem.x_ref), "P0": c_array(P0), **_bounds(problem),
        # the P step bench.c times (what sol_step runs) and its substeps
        "PSTEP": "sol_p_sampled" if sampled else "sol_p_update", "SD_K": int(np.floor(dt / T + 1e-9)),
        "CFLAGS": MAKEFILE_CFLAGS, "HAS_PLANT": 0,
    }
    return {**vals, **prior_context(vals, prior)}


# --- the example and the benchmark with a plant ------------------------------------------------
def plant_context(vals: dict, pstep, pxdot, x0: np.ndarray, duration: float, domain,
                  tolerance: float | None = None, initial_set=None, reset_P: bool = True) -> dict:
    """``vals`` (:func:`driver_context`) plus the placeholders of ``main.c.in``, ``bench.c.in``,
    ``plant.c.in`` and the Makefile's plant rules; ``pstep`` is the plant's CasADi RK4 step,
    ``pxdot`` its ẋ = f(x, u) when the controller measures the derivative (else None).
    ``tolerance`` (regulation test), ``initial_set`` ((low, high), the box ``--seed`` draws x0
    from) and ``reset_P`` (P at a later episode) are the example's, as
    :class:`~solcasadi.systems.base.System` has them."""
    n = len(x0)
    if domain is not None:
        lo, hi = (np.asarray(d, float).reshape(n) for d in domain)
    else:
        lo = hi = np.zeros(n)
    sz = (lambda f: {k: max(1, int(getattr(f, f"sz_{k}")())) for k in ("arg", "res", "iw", "w")})
    pl = sz(pstep)
    pf = sz(pxdot) if pxdot is not None else {"arg": 1, "res": 1, "iw": 1, "w": 1}
    if initial_set is not None:
        init_lo, init_hi = (np.asarray(d, float).reshape(n) for d in initial_set)
    else:
        init_lo = init_hi = np.zeros(n)
    if tolerance is not None and not (np.isfinite(tolerance) and tolerance > 0):
        raise ParameterError(f"tolerance must be a finite number > 0, got {tolerance!r}")
    pv = dict(vals, X0=c_array(x0), DURATION=c_literal(duration), HAS_DOMAIN=_flag(domain is not None),
              D_LOW=c_array(lo), D_HIGH=c_array(hi),
              TOL=c_literal(-1.0 if tolerance is None else tolerance),
              TOL_DOC="(none)" if tolerance is None else repr(float(tolerance)), HOLD=c_literal(1.0),
              RESET_P=int(bool(reset_P)), HAS_INIT=int(initial_set is not None),
              INIT_LOW=c_array(init_lo), INIT_HIGH=c_array(init_hi),
              PL_ARG=pl["arg"], PL_RES=pl["res"], PL_IW=pl["iw"], PL_W=pl["w"],
              PF_ARG=pf["arg"], PF_RES=pf["res"], PF_IW=pf["iw"], PF_W=pf["w"], HAS_PLANT=1)
    pv["PLANT_FUNCS"] = fill("plant.c.in", pv)
    return pv
