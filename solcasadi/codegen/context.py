"""Every value the C templates need, computed from the problem, the settings, the prefix and the plant.

:func:`driver_context` gives the placeholders of ``sol.h.in``, ``sol.c.in`` and
``Makefile.in``; :func:`plant_context` adds those of ``main.c.in``, ``bench.c.in``
and the plant's Makefile rules.  Numbers become C literals here (:func:`c_literal`,
:func:`c_array`); C text that depends on the problem (the saturation per input,
the domain test) is filled from the small templates in ``templates/pieces``.
"""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np

from .. import __version__
from ..controller import episode_exploration, later_class_columns, model_class_columns
from ..settings import DecayingDatabase, SOLSettings
from ..exceptions import ParameterError
from ..problem import SOLProblem
from .. import pupdate
from ..pupdate import WARM_COVERED_RTOL, WARM_UPDATES_FACTOR
from ..sampled import STEPWISE_MAX
from .renderer import fill, piece

__all__ = ["driver_context", "plant_context", "c_literal", "c_array", "c_int_array", "MAKEFILE_CFLAGS",
           "VERSION"]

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


# --- saturation ------------------------------------------------------------------------------
def _saturation(problem: SOLProblem, law: str) -> tuple[str, str]:
    """The bodies of the C functions clip() and saturate(): only finite bounds produce code."""
    m = problem.m
    sat = [[] for _ in range(m)]
    for j in range(m):
        if np.isfinite(problem.u_min[j]):
            sat[j].append(fill("pieces/clip_low.c.in", {"J": j, "BOUND": c_literal(problem.u_min[j])}))
        if np.isfinite(problem.u_max[j]):
            sat[j].append(fill("pieces/clip_high.c.in", {"J": j, "BOUND": c_literal(problem.u_max[j])}))
    clip = "".join(t for sj in sat for t in sj) or fill("pieces/unused_u.c.in", {})
    if law == "tanh":
        lines = []
        for j in range(m):
            lo, hi = problem.u_min[j], problem.u_max[j]
            if np.isfinite(lo) and np.isfinite(hi):
                lines.append(fill("pieces/tanh_bound.c.in", {"J": j, "MID": c_literal(0.5 * (lo + hi)),
                                                             "HALF": c_literal(0.5 * (hi - lo))}))
            else:       # a one-sided or no bound: clipped, as saturate_tanh
                lines.extend(sat[j])
        saturate = "".join(lines) or fill("pieces/unused_u.c.in", {})
    else:
        saturate = fill("pieces/saturate_clip.c.in", {})
    return clip, saturate


def _flat(st: SOLSettings) -> SimpleNamespace:
    """The settings under the flat names the templates' placeholders were written for."""
    ident, db, pu, e = st.identification, st.database, st.p_update, st.exploration
    decaying = isinstance(db, DecayingDatabase)
    return SimpleNamespace(
        h=st.h, control_every=st.control_every, seed=st.seed, capacity=db.capacity, threshold=ident.threshold,
        min_samples=ident.min_samples, sample_every=1, decay_samples=db.memory if decaying else 0,
        admit_tol=ident.admit_tol, admit_floor=ident.admit_floor, ridge=ident.ridge, derivative=st.derivative.kind,
        p_substeps=getattr(pu, "substeps", 2), p_max_substeps=getattr(pu, "max_substeps", 8), p_speed=pu.speed,
        p_limit=pupdate.P_LIMIT, explore_episodes=e.every_episode,
        weight_metric="Q" if ident.row_weight is not None else "euclid",
        weight_sigma=ident.row_weight or 0.0, model_class=ident.model_class, model_class_until=ident.model_class_until,
        p_from_model=pu.hold_until_model, p_warm_time=pu.warm_time, p_warm_step=getattr(pu, "warm_step", 0.02),
        saturation=st.control.saturation, law=pu.kind)


# --- the driver ------------------------------------------------------------------------------
def driver_context(problem: SOLProblem, settings: SOLSettings, prefix: str, work: dict, P0: np.ndarray,
                   episodes: int) -> dict:
    """The placeholders of ``sol.h.in``, ``sol.c.in`` and ``Makefile.in``.

    ``work`` are the work sizes of the CasADi functions the driver calls
    (:func:`~solcasadi.codegen.functions.work_sizes`).
    """
    st, s = settings, _flat(settings)
    n, m, p, K, Nd = problem.n, problem.m, problem.p, problem.K, s.capacity

    # exploration, drawn as the controller draws it (one per episode with explore_episodes)
    n_ep = int(episodes) if s.explore_episodes else 1
    if n_ep < 1:
        raise ParameterError(f"episodes must be >= 1, got {episodes!r}")
    sines = [episode_exploration(m, st, e) for e in range(n_ep)]
    ms = sines[0]
    explore_on = int(np.any(ms.amplitude) and ms.duration > 0)
    clip, saturate = _saturation(problem, s.saturation)

    wk = work
    early = model_class_columns(problem, st)
    later = later_class_columns(problem, st)
    n_warm = max(1, int(np.ceil(s.p_warm_time / s.p_warm_step)))    # as SOLController._warm_start
    lit = c_literal
    ex = (lambda name: "")
    sampled = s.law == "sampled"
    T = s.control_every * s.h                                    # as SOLController's SampledUpdate
    iters = s.control_every * s.h * s.p_speed / T                # its dt / T: iterations per update
    sd_vals = {"P": prefix, "UP": prefix.upper(), "T_HOLD": lit(T), "NE": p + m, "SD_STEPWISE": STEPWISE_MAX,
               "NL": 2 * p * p + 2 * p * m + m * m,
               "SD_ITERS": lit(iters),
               "SD_WARM": max(1, int(round(s.p_warm_time / T)))}
    sd = (lambda name: piece(name, sd_vals) + "\n" if sampled else "")
    return {
        "P": prefix, "UP": prefix.upper(), "VERSION": VERSION, "NX": n, "NU": m, "NP": p, "NK": K, "ND": Nd,
        **{f"{k}_PAD": f"{v:<6}" for k, v in (("NX", n), ("NU", m), ("NP", p), ("NK", K), ("ND", Nd))},
        "BASES": ", ".join(problem.bases.names).replace("*/", "* /"),   # stays inside the comment
        "SZ_ARG": wk["arg"], "SZ_RES": wk["res"], "SZ_IW": wk["iw"], "SZ_W": wk["w"],
        "H": lit(s.h), "CE": s.control_every, "DT": lit(s.control_every * s.h * s.p_speed),
        "DERIV": s.derivative, "DERIV_ID": {"midpoint": 0, "backward": 1, "exact": 2}[s.derivative],
        "THR": lit(s.threshold), "MINS": s.min_samples, "SEVERY": s.sample_every,
        "DECAY_ON": int(s.decay_samples > 0),
        "DECAY_BETA": lit(1.0 - 1.0 / s.decay_samples if s.decay_samples else 1.0),
        "DB_MEMBERS": "" if s.decay_samples else fill("pieces/db_members.h.in", {"P": prefix, "UP": prefix.upper()}),
        "DB_DOC": (fill("pieces/db_doc_decay.h.in", {"N": s.decay_samples}) if s.decay_samples
                   else fill("pieces/db_doc_fifo.h.in", {})),
        "ATOL": lit(s.admit_tol), "AFLOOR": lit(s.admit_floor), "RIDGE": lit(s.ridge),
        "SUBS": s.p_substeps, "MAXSUBS": s.p_max_substeps or 0, "SPEED": lit(s.p_speed), "PLIM": lit(s.p_limit),
        "EAMP": ", ".join(lit(a) for a in ms.amplitude), "ETIME": lit(ms.duration), "SEED": s.seed,
        "EXPLORE_ON": explore_on, "NSINES": ms.freqs.shape[1],
        "EAMP_ARR": c_array(ms.amplitude),
        "EW": c_array(np.concatenate([(2 * np.pi * q.freqs).ravel() for q in sines])),
        "EPH": c_array(np.concatenate([q.phases.ravel() for q in sines])), "NEP": n_ep,
        "EEP": int(s.explore_episodes),
        "WMETRIC": s.weight_metric, "WEIGHT_Q": int(s.weight_metric == "Q"),
        "QW": c_array(np.asarray(problem.Q, float).ravel()),
        "X_REF": c_array(problem.x_ref), "P0": c_array(P0), "SATURATE": saturate, "CLIP": clip,
        "SATNAME": s.saturation,
        "EARLY": s.model_class, "EARLY_ON": int(early is not None),
        "ES": -1 if s.model_class_until is None else int(s.model_class_until),
        "MODEL_UNTIL": ("model_class_until = None: the whole run" if s.model_class_until is None
                        else f"model_class_until = {s.model_class_until}"),
        "EARLY_COLS": c_int_array(early if early is not None else np.zeros(K, bool)),
        "LATER_ON": int(later is not None),
        "LATER_COLS": c_int_array(later if later is not None else np.zeros(K, bool)),
        "WSIG": lit(s.weight_sigma), "WEIGHT_ON": int(s.weight_sigma > 0),
        "WSIG2": lit(s.weight_sigma ** 2 if s.weight_sigma > 0 else 1.0),
        "P_FROM_MODEL": int(s.p_from_model),
        "WARMT": lit(s.p_warm_time), "WARMS": lit(s.p_warm_step), "WARM_ON": int(s.p_warm_time > 0),
        "WARMN": n_warm, "WARMDT": lit(s.p_warm_time / n_warm if s.p_warm_time > 0 else 0.0),
        "WARMMAX": WARM_UPDATES_FACTOR * n_warm, "WARMRTOL": lit(WARM_COVERED_RTOL),
        # p_method 'exact': the exact update's C; nothing at all with the default 'rk4'
        "EXACT_DOC": ex("pieces/p_exact_doc.h.in"), "EXACT_STATE": ex("pieces/p_exact_state.h.in"),
        "EXACT_DECL": ex("pieces/p_exact_decl.h.in"), "EXACT_FUNCS": ex("pieces/p_exact.c.in"),
        "EXACT_CALL": ex("pieces/p_exact_call.c.in"),
        # law 'sampled': the sampled-data law's C (solcasadi.sampled); nothing with 'continuous'
        "SD_DOC": sd("pieces/sd_doc.h.in"), "SD_SIZES": sd("pieces/sd_sizes.h.in"),
        "SD_STATE": sd("pieces/sd_state.h.in"), "SD_DECL": sd("pieces/sd_decl.h.in"),
        "SD_FUNCS": sd("pieces/sd_funcs.c.in"),
        "SD_CALL": sd("pieces/sd_call.c.in"), "SD_WARM_CALL": sd("pieces/sd_warm_call.c.in"),
        "LAW_VALUE": "sd_control_value" if sampled else "call_control_value",
        # the P step bench.c times: what sol_step runs
        "PSTEP": "sol_p_sampled" if sampled else "sol_p_update",
        "PSTEP_CALL": piece("pieces/pstep_sampled.c.in" if sampled else "pieces/pstep_rk4.c.in",
                            {"P": prefix, "SUBS": s.p_substeps,
                             "SD_K": int(np.floor(iters + 1e-9))}),
        "CFLAGS": MAKEFILE_CFLAGS, "PLANT_VARS": "", "PLANT_RULES": "", "ALL_EXTRA": "",
    }


# --- the example and the benchmark with a plant ------------------------------------------------
def plant_context(vals: dict, pstep, pxdot, x0: np.ndarray, duration: float, domain,
                  tolerance: float | None = None, initial_set=None, reset_P: bool = True) -> dict:
    """``vals`` (:func:`driver_context`) plus the placeholders of ``main.c.in``, ``bench.c.in`` and the
    Makefile's plant rules; ``pstep`` is the plant's CasADi RK4 step, ``pxdot`` its ẋ = f(x, u) when the
    controller measures the derivative exactly (else None).  ``tolerance`` (regulation test),
    ``initial_set`` ((low, high), the box ``--seed`` draws x0 from) and ``reset_P`` (P at a later
    episode) are the example's, as :class:`~solcasadi.systems.base.System` has them."""
    prefix = vals["P"]
    exact = pxdot is not None
    if domain is not None:
        n = len(x0)
        lo, hi = (np.asarray(d, float).reshape(n) for d in domain)
        dom = fill("pieces/domain.c.in", {"D_LOW": c_array(lo), "D_HIGH": c_array(hi)})
        dom_check = fill("pieces/domain_check.c.in", {})
    else:
        dom, dom_check = "", ""
    sz = (lambda f: {k: max(1, int(getattr(f, f"sz_{k}")())) for k in ("arg", "res", "iw", "w")})
    pl = sz(pstep)
    n = len(x0)
    if initial_set is not None:
        init_lo, init_hi = (np.asarray(d, float).reshape(n) for d in initial_set)
    else:
        init_lo = init_hi = np.zeros(n)
    if tolerance is not None and not (np.isfinite(tolerance) and tolerance > 0):
        raise ParameterError(f"tolerance must be a finite number > 0, got {tolerance!r}")
    pv = dict(vals, X0=c_array(x0), DURATION=c_literal(duration), DOMAIN=dom, DOMAIN_CHECK=dom_check,
              TOL=c_literal(-1.0 if tolerance is None else tolerance),
              TOL_DOC="(none)" if tolerance is None else repr(float(tolerance)), HOLD=c_literal(1.0),
              RESET_P=int(bool(reset_P)), HAS_INIT=int(initial_set is not None),
              INIT_LOW=c_array(init_lo), INIT_HIGH=c_array(init_hi),
              U_PREV_RESET=piece("pieces/u_prev_reset.c.in") if exact else "",
              BENCH_DOMAIN=piece("pieces/bench_domain.c.in") if domain is not None else "",
              XD_DECL=piece("pieces/xdot_decl.c.in", {"P": prefix}) if exact else "",
              STEP_CALL=piece("pieces/step_call_xdot.c.in" if exact else "pieces/step_call.c.in", {"P": prefix}),
              U_PREV=piece("pieces/u_prev.c.in") if exact else "",
              PL_ARG=pl["arg"], PL_RES=pl["res"], PL_IW=pl["iw"], PL_W=pl["w"])
    funcs = fill("plant_step.c.in", pv)
    if exact:
        pf = sz(pxdot)
        funcs += fill("plant_xdot.c.in", dict(vals, PF_ARG=pf["arg"], PF_RES=pf["res"], PF_IW=pf["iw"],
                                              PF_W=pf["w"]))
    pv["PLANT_FUNCS"] = funcs
    pv.update(PLANT_VARS=fill("Makefile.plant_vars.in", vals), PLANT_RULES=fill("Makefile.plant_rules.in", vals),
              ALL_EXTRA=piece("pieces/Makefile.all_example.in", vals))
    return pv
