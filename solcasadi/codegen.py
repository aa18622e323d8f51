"""Embedded C for the whole online SOL step: CasADi-generated functions plus a C99 driver.

:func:`render` turns a :class:`~solcasadi.problem.SOLProblem` and its
:class:`~solcasadi.controller.SOLSettings` into a set of C files (returned as
strings, written by :func:`generate`):

``PREFIX_funcs.c/.h``
    CasADi's code generator (``casadi.CodeGenerator``) on Φ, ∂Φ/∂x, Θ, the model
    prediction, the P-ODE right-hand side, the control law, V, one RK4 step of P
    and the control update ``sol_update``, each named ``PREFIX_<function>``
    (acados style).  The RK4 step is an MX function that *calls* the SX
    right-hand side four times, so the code grows with one RHS, not four.
``PREFIX_sol.h/.c``
    A hand-written-by-template C99 driver: ``PREFIX_sol_step`` does what
    :meth:`SOLController.step <solcasadi.controller.SOLController.step>` does
    (derivative pairing, admission, FIFO database with normal equations updated
    per sample, STLSQ with a small Cholesky on the active set, P RK4 with the
    stiff retry and reset, saturation, multisine exploration, never a
    non-finite u).  Everything lives in one fixed-size struct: no malloc, no
    mutable globals, the real type is ``casadi_real`` (double by default,
    ``-Dcasadi_real=float`` for single precision).
``Makefile``
    Builds the objects with ``-std=c99 -O3 -ffp-contract=fast -Wall -Wextra -Werror
    -pedantic`` plus ``ARCH`` (``-march=native`` when the compiler accepts it; ``make
    ARCH=`` for portable code); ``make REAL=float`` for single precision.
``PREFIX_plant.c/.h``, ``main.c``, ``bench.c``
    When a plant is given: the plant's RK4 step (same ZOH as
    :func:`solcasadi.simulate.simulate`), an example closed loop printing the
    trajectory as CSV (``make run``), and a timing program (``make bench``).

The output depends only on its inputs (no time stamps, no paths), so
``generated/SYSTEM`` can be checked byte for byte against :func:`render_system`.
"""

from __future__ import annotations

import os
import re
import tempfile
from numbers import Integral

import casadi as ca
import numpy as np

from . import __version__
from .controller import SOLSettings, episode_exploration, model_class_columns
from .exceptions import ArgumentError, ParameterError
from .problem import SOLProblem
from .settings import DERIVATIVES, SATURATIONS

__all__ = ["render", "render_system", "generate", "generate_system", "FUNCTIONS"]

#: The CasADi functions generated for the controller, in file order.
FUNCTIONS = ("phi", "dphi", "theta", "model", "p_terms", "p_rhs", "control", "value", "p_stiffness", "p_rk4",
             "sol_update")

_NAME_RE = re.compile(r"^[A-Za-z][A-Za-z0-9_]*$")


# --- CasADi functions with prefixed names -----------------------------------------------
def _renamed_sx(f: ca.Function, name: str) -> ca.Function:
    """The same SX function under another name (re-evaluated symbolically: identical operations)."""
    xin = f.sx_in()
    return ca.Function(name, xin, f.call(xin), f.name_in(), f.name_out())


def _symmetric_rhs(problem: SOLProblem, name: str) -> ca.Function:
    """``problem.rhs`` for a symmetric P: reads P's upper triangle and writes Ṗ's upper triangle mirrored.

    Feeding one symbol per pair P_ij = P_ji lets CasADi's common-subexpression
    elimination merge P(∂Φ/∂x)W with its transpose term, and the mirrored output
    drops the lower triangle: about 35-40 % fewer operations, with values equal to
    ``problem.rhs`` on symmetric P (P stays symmetric along the RK4 stages).
    """
    p = problem.p
    x = problem.bases.x
    P = ca.SX.sym("P", p, p)
    Xi = ca.SX.sym("Xi", problem.n, problem.K)
    Ps = ca.SX(p, p)
    for i in range(p):
        for j in range(i, p):
            Ps[i, j] = P[i, j]
            Ps[j, i] = P[i, j]
    E = problem.rhs(x, Ps, Xi)
    out = ca.SX(p, p)
    for i in range(p):
        for j in range(i, p):
            out[i, j] = E[i, j]
            out[j, i] = E[i, j]
    return ca.Function(name, [x, P, Xi], [out], ["x", "P", "Xi"], ["Pdot"])


#: p_rk4 is expanded to SX (faster, 4x the right-hand side's code) up to this many bases.
EXPAND_RK4_MAX_P = 8


def controller_functions(problem: SOLProblem, substeps: int, prefix: str,
                         expand_rk4: bool | None = None) -> dict[str, ca.Function]:
    """The controller's CasADi functions named ``prefix_<name>``, keyed by the short name.

    ``p_rhs`` is :func:`_symmetric_rhs` (P is symmetric on the controller's path).
    ``p_rk4`` and ``sol_update`` are rebuilt in MX around it with the same
    operations as :class:`SOLProblem` (so they call one shared ``p_rhs`` in C);
    ``expand_rk4`` (default: p <= :data:`EXPAND_RK4_MAX_P`) expands the RK4 step to
    SX, which removes the call overhead for small p at 4x the code of one RHS.
    """
    fs = {k: _renamed_sx(getattr(problem, attr), f"{prefix}_{k}") for k, attr in
          (("phi", "phi"), ("dphi", "dphi"), ("theta", "theta"), ("model", "model"),
           ("control", "control"), ("value", "value"), ("p_stiffness", "stiffness"))}
    fs["p_rhs"] = _symmetric_rhs(problem, f"{prefix}_p_rhs")
    # the per-update terms of the loop P step (G sparse as dPhi/dx; W, g, Phi dense for the loops)
    xs, Xis = problem.terms.sx_in()
    G, W, g, phi = problem.terms.call([xs, Xis])
    fs["p_terms"] = ca.Function(f"{prefix}_p_terms", [xs, Xis], [G, ca.densify(W), ca.densify(g), ca.densify(phi)],
                                problem.terms.name_in(), problem.terms.name_out())
    n, p, K = problem.n, problem.p, problem.K
    xm, Pm, Xim, dt = ca.MX.sym("x", n), ca.MX.sym("P", p, p), ca.MX.sym("Xi", n, K), ca.MX.sym("dt")
    rhs = fs["p_rhs"]
    k1 = rhs(xm, Pm, Xim)
    k2 = rhs(xm, Pm + dt / 2 * k1, Xim)
    k3 = rhs(xm, Pm + dt / 2 * k2, Xim)
    k4 = rhs(xm, Pm + dt * k3, Xim)
    Pn = Pm + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    Pn = 0.5 * (Pn + Pn.T)
    fs["p_rk4"] = ca.Function(f"{prefix}_p_rk4", [xm, Pm, Xim, dt], [Pn], ["x", "P", "Xi", "dt"], ["P_next"])
    if expand_rk4 is None:
        expand_rk4 = p <= EXPAND_RK4_MAX_P
    if expand_rk4:
        fs["p_rk4"] = fs["p_rk4"].expand(f"{prefix}_p_rk4")
    Pn = Pm
    for _ in range(substeps):
        Pn = fs["p_rk4"](xm, Pn, Xim, dt / substeps)
    fs["sol_update"] = ca.Function(
        f"{prefix}_sol_update", [xm, Pm, Xim, dt],
        [Pn, fs["control"](xm, Pn, Xim), fs["value"](xm, Pn), fs["p_stiffness"](xm, Pn, Xim)],
        ["x", "P", "Xi", "dt"], ["P_next", "u", "V", "rho"])
    return fs


def _void_unused_params(code: str) -> str:
    """Add ``(void)arg;`` for parameters a generated function body never reads.

    CasADi's entry points share one signature (arg, res, iw, w, mem) whether or
    not they use every argument, which ``-Wextra -Werror`` rejects; the cast is
    the standard C idiom and changes nothing else.
    """
    lines = code.split("\n")
    out, i = [], 0
    head = re.compile(r"^(?:static |CASADI_SYMBOL_EXPORT )*[A-Za-z_][\w \*]*?\b(\w+)\(([^()]*)\)\s*\{\s*$")
    while i < len(lines):
        line = lines[i]
        m = head.match(line)
        if not m or m.group(2).strip() in ("", "void"):
            out.append(line)
            i += 1
            continue
        j = i + 1
        while j < len(lines) and lines[j] != "}":
            j += 1
        body = "\n".join(lines[i + 1:j])
        params = [re.findall(r"(\w+)\s*$", p.strip())[0] for p in m.group(2).split(",")]
        unused = [p for p in params if not re.search(rf"\b{re.escape(p)}\b", body)]
        out.append(line)
        if unused:
            out.append("  " + " ".join(f"(void){p};" for p in unused))
        out.extend(lines[i + 1:j])
        i = j
    return "\n".join(out)


def _codegen(name: str, functions, avoid_stack: bool) -> dict[str, str]:
    """Run casadi.CodeGenerator on ``functions`` into ``name.c``/``name.h``; returns their text."""
    opts = {"with_header": True, "casadi_int": "int", "casadi_real": "double", "avoid_stack": avoid_stack}
    cg = ca.CodeGenerator(f"{name}.c", opts)
    for f in functions:
        cg.add(f)
    with tempfile.TemporaryDirectory() as d:
        cg.generate(d + os.sep)
        out = {}
        for ext in ("c", "h"):
            with open(os.path.join(d, f"{name}.{ext}"), encoding="utf-8") as fh:
                out[f"{name}.{ext}"] = fh.read()
    out[f"{name}.c"] = _void_unused_params(out[f"{name}.c"])
    return out


# --- C literals ----------------------------------------------------------------------------
def _lit(v) -> str:
    v = float(v)
    if not np.isfinite(v):
        raise ParameterError(f"cannot write the non-finite value {v} as a C constant")
    r = repr(v)
    if not any(ch in r for ch in ".en"):
        r += ".0"
    return r


def _array(values, per_line: int = 4, indent: str = "  ") -> str:
    vals = [_lit(v) for v in np.asarray(values, float).ravel(order="F")]
    if not vals:
        vals = ["0.0"]
    rows = [", ".join(vals[k:k + per_line]) for k in range(0, len(vals), per_line)]
    return "{\n" + ",\n".join(indent + r for r in rows) + "}"


#: The driver's ways of advancing P (see :func:`render`).
P_STEPS = ("loops", "casadi")
#: Rows of the loop P step's work matrices are padded to a multiple of this (fixed-length vector loops).
LD_MULTIPLE = 4


def _loop_code(spG, n: int, p: int) -> dict[str, str]:
    """C statements of Y = P G and A = G W for the loop P step, from the structural sparsity of G = dPhi/dx."""
    colind, rows = spG.colind(), spG.row()
    pg, gw = [], []
    for c in range(n):
        ks = range(colind[c], colind[c + 1])
        if not ks:
            pg.append(f"  for (i = 0; i < LD; ++i) Y[i + LD * {c}] = 0;\n")
        for q, k in enumerate(ks):
            r = rows[k]
            op = "=" if q == 0 else "+="
            pg.append(f"  for (i = 0; i < LD; ++i) Y[i + LD * {c}] {op} P[i + LD * {r}] * Gz[{k}];\n")
            gw.append(f"  for (j = 0; j < NP; ++j) A[{r} + LD * j] += Gz[{k}] * Xi[{c} + NX * j];\n")
    if not gw:
        gw.append("  (void)Gz; (void)Xi; (void)i;\n")
    else:
        gw.insert(0, "  (void)i;\n")
    return {"pg": "".join(pg), "gw": "".join(gw)}


def _int_array(values, per_line: int = 16, indent: str = "  ") -> str:
    vals = [str(int(v)) for v in np.asarray(values).ravel()] or ["0"]
    rows = [", ".join(vals[k:k + per_line]) for k in range(0, len(vals), per_line)]
    return "{\n" + ",\n".join(indent + r for r in rows) + "}"


def _work(fs) -> dict[str, int]:
    return {k: max(1, max(int(getattr(f, f"sz_{k}")()) for f in fs)) for k in ("arg", "res", "iw", "w")}


# --- the driver ------------------------------------------------------------------------------
_SOL_H = r"""/* @P@_sol.h: the online SOL controller '@P@' in C99 (generated by solcasadi @VERSION@).
 *
 * Every size is fixed at generation time; the whole controller (P, model,
 * database, normal equations, work arrays) is one @P@_sol_state, so there is
 * no malloc and no mutable global: declare as many states as controllers.
 * Real type: casadi_real (double unless compiled with -Dcasadi_real=float).
 *
 * Sizes
 *   @UP@_NX  = @NX_PAD@state dimension n
 *   @UP@_NU  = @NU_PAD@inputs m
 *   @UP@_NP  = @NP_PAD@bases p: @BASES@
 *   @UP@_NK  = @NK_PAD@regressor entries K = p(1+m), Theta = [Phi; Phi*u_1; ...; Phi*u_m]
 *   @UP@_ND  = @ND_PAD@database capacity N_d (samples kept, FIFO)
 *   @UP@_SZ_ARG, _SZ_RES, _SZ_IW, _SZ_W = @SZ_ARG@, @SZ_RES@, @SZ_IW@, @SZ_W@
 *                  work of the CasADi functions (max over the ones the driver calls)
 *   state memory: @NREAL@ reals, @NPTR@ pointers, @NLONG@ longs, @NINT@ ints, @NCHAR@ bytes;
 *                 sizeof(@P@_sol_state) = @BYTES_D@ bytes with double on LP64 (x86-64, aarch64),
 *                 @BYTES_F@ with float.
 *
 * Settings baked in: h = @H@ s, control (P, model) update every @CE@ samples,
 * derivative '@DERIV@', lambda = @THR@, min_samples = @MINS@, admit_tol = @ATOL@,
 * admit_floor = @AFLOOR@, ridge = @RIDGE@, p_substeps = @SUBS@, p_speed = @SPEED@,
 * p_limit = @PLIM@, exploration amplitude @EAMP@ for @ETIME@ s (seed @SEED@),
 * saturation '@SATNAME@', early_model '@EARLY@' (early_samples = @ES@), weight_sigma = @WSIG@
 * (metric '@WMETRIC@'), p_warm_time = @WARMT@ (p_warm_step = @WARMS@), explore_episodes = @EEP@.
 *
 * Optional levers (as SOLController): early_model 'linear' fits only the columns x_i of W and
 * 1*u_j of W_j ('odd': the columns of the odd bases in W and of the even bases times u_j in W_j)
 * while fewer than early_samples samples were admitted in total; weight_sigma > 0
 * stores each admitted row times sqrt(w), w = exp(-|xs|^2 / sigma^2), xs the sample's state
 * (weight_metric 'Q': exp(-xs'Q xs / sigma^2));
 * explore_episodes restarts the exploration at each later episode (time counted from the
 * episode's start) with that episode's own multisine, drawn as SOLController draws it (seed
 * [seed, episode]); @UP@_EXPLORE_EPISODES = @NEP@ of them are baked in, and episodes after
 * those run without exploration (SOLController keeps drawing new ones);
 * p_warm_time > 0 integrates the P-ODE for p_warm_time at the current state, in ordinary P
 * updates of p_warm_time / @WARMN@, at the first accepted fit and at the start of an episode
 * whose P was reset (if a model exists), stopping early if P is reset to P0.
 *
 * P update (as SOLController._advance_P): RK4 substeps n = p_substeps, doubled while
 * n < dt * rho / 2.5 (at most 4096), rho the stiffness bound p_stiffness from the previous
 * update (recomputed after a model change or a reset); a result that is non-finite, has
 * max|P| > p_limit or a negative diagonal entry is redone with 4x, 16x, 64x the substeps
 * (at most 16384), and if all fail P is reset to P0.  Counters: stiff_updates (n > p_substeps),
 * stiff_retries, p_resets.
 *
 * Use
 *   @P@_sol_state s;  @P@_sol_init(&s);
 *   every h seconds:  @P@_sol_step(&s, x, u);   then hold u until the next sample.
 */
#ifndef @UP@_SOL_H
#define @UP@_SOL_H

#ifdef __cplusplus
extern "C" {
#endif

#ifndef casadi_real
#define casadi_real double
#endif
#ifndef casadi_int
#define casadi_int int
#endif

typedef casadi_real @P@_real;

#define @UP@_NX @NX@
#define @UP@_NU @NU@
#define @UP@_NP @NP@
#define @UP@_NK @NK@
#define @UP@_ND @ND@
#define @UP@_SZ_ARG @SZ_ARG@
#define @UP@_SZ_RES @SZ_RES@
#define @UP@_SZ_IW @SZ_IW@
#define @UP@_SZ_W @SZ_W@

/* Return codes of @P@_sol_step */
#define @UP@_SOL_OK 0
#define @UP@_SOL_ERR_X (-1)      /* x not finite: state unchanged, u = the input held so far */
#define @UP@_SOL_ERR_XDOT (-2)   /* xdot missing (derivative 'exact') or not finite: state unchanged */
#define @UP@_SOL_ERR_CASADI (-3) /* a generated function failed (should not happen) */

typedef struct {
  /* 8-byte members first (no padding on LP64) */
  @P@_real P[@UP@_NP * @UP@_NP];      /* P, column-major (symmetric) */
  @P@_real Xi[@UP@_NX * @UP@_NK];     /* model [W, W_1..W_m], n x K column-major: xdot = Xi * Theta */
  @P@_real u[@UP@_NU];               /* input held since the last control update */
  @P@_real V;                        /* V(x) = Phi' P Phi at the last control update */
  @P@_real rho;                      /* stiffness bound of the P-ODE from the last update (if rho_valid) */
  @P@_real last_error;               /* |xdot - Xi Theta| of the last sample (NaN before any) */
  @P@_real t;                        /* controller time since init, s */
  @P@_real prev_x[@UP@_NX];          /* previous x - x_ref */
  @P@_real db_theta[@UP@_ND * @UP@_NK]; /* database rows Theta (slot-major) */
  @P@_real db_xdot[@UP@_ND * @UP@_NX];  /* database rows xdot */
  @P@_real G[@UP@_NK * @UP@_NK];      /* normal equations Theta'Theta */
  @P@_real B[@UP@_NK * @UP@_NX];      /* Theta'Xdot, column i = output i */
  /* work (no state is kept here between calls) */
  @P@_real w[@UP@_SZ_W];
  @P@_real Pa[@UP@_NP * @UP@_NP], Pb[@UP@_NP * @UP@_NP];
  @P@_real ua[@UP@_NU], va;
  @P@_real xt[@UP@_NX], xs[@UP@_NX], yd[@UP@_NX], theta[@UP@_NK];
  @P@_real Gs[@UP@_NK * @UP@_NK], Bs[@UP@_NK * @UP@_NX], ds[@UP@_NK];
  @P@_real A[@UP@_NK * @UP@_NK], EV[@UP@_NK * @UP@_NK], r[@UP@_NK], c[@UP@_NK], coef[@UP@_NK];
  @P@_real Xi_new[@UP@_NX * @UP@_NK];
  @P@_real tw[@UP@_NK], yw[@UP@_NX];     /* a weighted row */
@PW_MEMBERS@  const @P@_real* arg[@UP@_SZ_ARG];
  @P@_real* res[@UP@_SZ_RES];
  long db_total_added, fits, rejected_fits, rejected_samples;
  long samples, control_updates, stiff_updates, stiff_retries, p_resets, nonfinite_u;
  long warm_starts, warm_start_stopped; /* P warm starts done, and stopped early by a reset to P0 */
  long episode, episode_samples;      /* episodes begun after the first, samples in this one */
  /* 4-byte members */
  casadi_int iw[@UP@_SZ_IW];
  int has_prev, phase, learning, adapt_P, rho_valid;
  int db_size, db_head, db_updates, dirty, warm_pending;
  int idx[@UP@_NK];
@PW_INTS@  /* bytes */
  unsigned char usable[@UP@_NK], active[@UP@_NK], new_active[@UP@_NK];
} @P@_sol_state;

/* Fresh controller: P = P0, Xi = 0, empty database, learning and P adaptation on. */
void @P@_sol_init(@P@_sol_state* s);

/* New episode (plant restart): keeps database and model; P back to P0 if reset_P. */
void @P@_sol_reset_episode(@P@_sol_state* s, int reset_P);

/* One sample: x measured now (n values); writes u (m values) to hold until the next sample.
 * Same as SOLController.step(x).  Returns @UP@_SOL_OK or an error code. */
int @P@_sol_step(@P@_sol_state* s, const @P@_real* x, @P@_real* u);

/* As @P@_sol_step, with the measured xdot (under the previous u); needed for derivative 'exact',
 * ignored otherwise (may be 0). */
int @P@_sol_step_xdot(@P@_sol_state* s, const @P@_real* x, const @P@_real* xdot, @P@_real* u);

/* One control update's P step with the current model s->Xi, as the CasADi @P@_sol_update but with nsub
 * substeps: nsub RK4 steps of dt/nsub from the symmetric P (its upper triangle is read), then u (unsaturated),
 * V and the stiffness bound rho at Pn.  @P_STEP_DOC@
 * P and Pn are p x p column-major, distinct, and not the state's work arrays Pa, Pb. */
int @P@_sol_p_update(@P@_sol_state* s, const @P@_real* x, const @P@_real* P, @P@_real dt, long nsub,
                     @P@_real* Pn, @P@_real* u, @P@_real* V, @P@_real* rho);

/* The identification pieces, for custom loops and tests. */
/* Offer a sample (Theta row, xdot); returns 1 if admitted; *err = |xdot - Xi Theta|. */
int @P@_sol_observe(@P@_sol_state* s, const @P@_real* theta, const @P@_real* xdot, @P@_real* err);
/* The same with a row weight w > 0 (stored times sqrt(w) if admitted; OnlineIdentifier.observe). */
int @P@_sol_observe_weighted(@P@_sol_state* s, const @P@_real* theta, const @P@_real* xdot, @P@_real w,
                             @P@_real* err);
/* Refit Xi if samples were admitted since the last fit; returns 1 if the model changed. */
int @P@_sol_fit(@P@_sol_state* s);
/* STLSQ on normal equations G (K x K), B (K x n, column i = output i) into Xi (n x K, column-major);
 * uses the work arrays of s (G, B, Xi must not alias them). */
void @P@_sol_stlsq(@P@_sol_state* s, const @P@_real* G, const @P@_real* B, @P@_real* Xi);
/* The same fitting only the columns with columns[j] != 0 (the others are 0; identify.stlsq(columns=)). */
void @P@_sol_stlsq_columns(@P@_sol_state* s, const @P@_real* G, const @P@_real* B, const unsigned char* columns,
                           @P@_real* Xi);

#ifdef __cplusplus
}
#endif

#endif
"""

_SOL_C = r"""/* @P@_sol.c: the online SOL step for '@P@' (generated by solcasadi @VERSION@); see @P@_sol.h. */
#include <float.h>
#include <math.h>
#include <string.h>

#include "@P@_sol.h"
#include "@P@_funcs.h"

#define NX @UP@_NX
#define NU @UP@_NU
#define NP @UP@_NP
#define NK @UP@_NK
#define ND @UP@_ND
typedef @P@_real real;
typedef @P@_sol_state state;

/* Settings baked at generation time (see the header). */
#define H_SAMPLE @H@
#define CONTROL_EVERY @CE@
#define DT_CONTROL @DT@ /* control_every * h * p_speed */
#define MIN_SAMPLES @MINS@
#define THRESHOLD @THR@
#define ADMIT_TOL @ATOL@
#define ADMIT_FLOOR @AFLOOR@
#define RIDGE @RIDGE@
#define P_SUBSTEPS @SUBS@
#define P_LIMIT @PLIM@
#define RK4_STABLE 2.5     /* |lambda dt| inside RK4's stability region (controller._RK4_STABLE) */
#define MAX_SUBSTEPS 4096  /* controller._MAX_SUBSTEPS */
#define MAX_ITER 20
#define SAMPLE_LIMIT 1e150 /* identify._SAMPLE_LIMIT, compared in double (float: only non-finite samples are refused) */
#define DERIVATIVE @DERIV_ID@ /* 0 midpoint, 1 backward, 2 exact */
#define EXPLORE_ON @EXPLORE_ON@
#define EXPLORE_TIME @ETIME@
#define N_SINES @NSINES@
#define EXPLORE_EPISODES @NEP@ /* multisines baked in: 1, or one per episode (explore_episodes) */
#define REAL_EPS (sizeof(real) == sizeof(float) ? (real)FLT_EPSILON : (real)DBL_EPSILON)
#define EARLY_ON @EARLY_ON@ /* early_model 'linear' or 'odd' with early_samples > 0 */
#define EARLY_SAMPLES @ES@LL
#define WEIGHT_ON @WEIGHT_ON@
#define WEIGHT_SIGMA2 @WSIG2@ /* weight_sigma ** 2 */
#define WEIGHT_Q @WEIGHT_Q@ /* weight_metric 'Q': the distance is xs' Q xs */
#define WARM_ON @WARM_ON@
#define WARM_STEPS @WARMN@ /* max(1, ceil(p_warm_time / p_warm_step)) */
#define WARM_DT @WARMDT@ /* p_warm_time / WARM_STEPS */
#define P_STEP_LOOPS @P_STEP_LOOPS@ /* 1: the P step as loops below; 0: the CasADi sol_update / p_rk4 */

static const real X_REF[NX] = @X_REF@;
static const real P_INIT[NP * NP] = @P0@;
#if EARLY_ON
static const unsigned char EARLY_COLS[NK] = @EARLY_COLS@; /* controller.early_columns */
#endif
#if EXPLORE_ON
static const real EXPLORE_AMP[NU] = @EAMP_ARR@;
static const real EXPLORE_W[EXPLORE_EPISODES * NU * N_SINES] = @EW@; /* 2 pi f, episode- then input-major */
static const real EXPLORE_PHASE[EXPLORE_EPISODES * NU * N_SINES] = @EPH@;
#endif
#if WEIGHT_ON && WEIGHT_Q
static const real Q_WEIGHT[NX * NX] = @QW@; /* the problem's Q, row-major */
#endif

/* u := clip(u, u_min, u_max); NaN stays NaN (as numpy's minimum/maximum). */
static void clip(real* u) {
@CLIP@}

/* The saturation law '@SATNAME@' (SOLProblem.saturate / saturate_tanh). */
static void saturate(real* u) {
@SATURATE@}

/* The exploration of episode ep at time t (zero after EXPLORE_TIME, or past the baked episodes). */
static void explore(long ep, real t, real* e) {
  int j;
#if EXPLORE_ON
  int i;
  const real *w, *ph;
  if (t >= EXPLORE_TIME || ep >= EXPLORE_EPISODES) {
    for (j = 0; j < NU; ++j) e[j] = 0;
    return;
  }
  w = EXPLORE_W + ep * NU * N_SINES;
  ph = EXPLORE_PHASE + ep * NU * N_SINES;
  for (j = 0; j < NU; ++j) {
    real acc = 0;
    for (i = 0; i < N_SINES; ++i) acc += sin(w[j * N_SINES + i] * t + ph[j * N_SINES + i]);
    e[j] = EXPLORE_AMP[j] * (acc / N_SINES);
  }
#else
  (void)ep; (void)t;
  for (j = 0; j < NU; ++j) e[j] = 0;
#endif
}

/* --- CasADi calls ------------------------------------------------------------------------- */
static int call_theta(state* s, const real* x, const real* u, real* theta) {
  s->arg[0] = x; s->arg[1] = u; s->res[0] = theta;
  return @P@_theta(s->arg, s->res, s->iw, s->w, 0);
}

static int call_control_value(state* s, const real* x, const real* P, real* u, real* V) {
  int rc;
  s->arg[0] = x; s->arg[1] = P; s->arg[2] = s->Xi; s->res[0] = u;
  rc = @P@_control(s->arg, s->res, s->iw, s->w, 0);
  s->arg[0] = x; s->arg[1] = P; s->res[0] = V;
  return rc | @P@_value(s->arg, s->res, s->iw, s->w, 0);
}

#if !P_STEP_LOOPS
static int call_update(state* s, const real* x, const real* P, real dt, real* Pn, real* u, real* V, real* rho) {
  s->arg[0] = x; s->arg[1] = P; s->arg[2] = s->Xi; s->arg[3] = &dt;
  s->res[0] = Pn; s->res[1] = u; s->res[2] = V; s->res[3] = rho;
  return @P@_sol_update(s->arg, s->res, s->iw, s->w, 0);
}
#endif

static int call_stiffness(state* s, const real* x, const real* P, real* rho) {
  s->arg[0] = x; s->arg[1] = P; s->arg[2] = s->Xi; s->res[0] = rho;
  return @P@_p_stiffness(s->arg, s->res, s->iw, s->w, 0);
}

/* P_out after nsub RK4 steps of dt/nsub from P (through the ping-pong buffers Pa, Pb). */
#if !P_STEP_LOOPS
static int call_rk4_steps(state* s, const real* x, long nsub, real dt, real** P_out) {
  long i;
  int rc = 0;
  real hsub = dt / (real)nsub;
  const real* Pin = s->P;
  real* Pdst = s->Pa;
  for (i = 0; i < nsub; ++i) {
    s->arg[0] = x; s->arg[1] = Pin; s->arg[2] = s->Xi; s->arg[3] = &hsub; s->res[0] = Pdst;
    rc |= @P@_p_rk4(s->arg, s->res, s->iw, s->w, 0);
    Pin = Pdst;
    Pdst = (Pdst == s->Pa) ? s->Pb : s->Pa;
  }
  *P_out = (real*)Pin;
  return rc;
}
#endif

#if P_STEP_LOOPS
/* --- the P step as loops (problem.SOLProblem.rhs_terms): per stage, for symmetric P,
 *   Pdot = Qbar + X + X' - gamma P - (P g) R^-1 (P g)',  X = (P G) W,
 * with G = dPhi/dx (its sparsity baked in below), W = Xi[:, :p] (its zeros skipped at run time) and
 * g_j = G W_j Phi computed once per update.  Work matrices have LD >= p rows (zero padding), so the
 * column loops have a fixed length the compiler vectorises.  Only the upper triangle of Pdot is
 * formed and mirrored: the P-ODE keeps P symmetric, and RK4 of a symmetric P stays exactly symmetric. */
#define LD @LD@
static const real QBAR_LD[LD * NP] = @QBAR@; /* Qbar, LD-padded columns */
static const real RINV[NU] = @RINV@;
static const real R_DIAG[NU] = @RDIAG@;
#define GAMMA @GAMMA@

/* Y = P G (G's nonzeros Gz in CasADi's column-compressed order) */
static void pw_PG(const real* restrict P, const real* restrict Gz, real* restrict Y) {
  int i;
@PG_CODE@}

/* A = G W, rows of G times W (for the stiffness bound) */
static void pw_GW(const real* restrict Gz, const real* restrict Xi, real* restrict A) {
  int i, j;
  for (j = 0; j < NP; ++j) for (i = 0; i < LD; ++i) A[i + LD * j] = 0;
@GW_CODE@}

/* One RK4 stage at Pin: K = Pdot(Pin), and with it (fused, column by column)
 *   stage 1: Acc = K,       Snext = Pc + h/2 K     stage 2: Acc += 2K, Snext = Pc + h/2 K
 *   stage 3: Acc += 2K,     Snext = Pc + h K       stage 4: Pc += h/6 (Acc + K)
 * K_ij = Qbar_ij + (X_ij + X_ji) - gamma P_ij - sum_l (Pg_il Pg_jl) / r_l is formed in an order that is
 * symmetric in (i, j), so K, the stages and P stay exactly symmetric without a mirror pass.
 * Padding rows (and X's padding columns) are 0 and stay 0. */
static void pw_stage(state* s, const real* restrict Pin, int stage, real h, real* Pc, real* restrict Acc,
                     real* restrict Snext) { /* Pc: not restrict, it is Pin in stage 0 */
  int i, j, k, l;
  real* restrict Y = s->pw_Y;
  real* restrict X = s->pw_X;
  real* restrict Pg = s->pw_Pg;
  const real* restrict g = s->pw_g;
  const real* restrict W = s->Xi; /* W = Xi[:, :p], W[k, j] = Xi[k + NX j] */
  real hs = stage == 2 ? h : h / 2, h6 = h / 6; /* the stage-3 slope steps a whole h */
  pw_PG(Pin, s->pw_Gz, Y);
  for (j = 0; j < NP; ++j) { /* X = Y W, skipping W's zeros (a sparse model costs less) */
    real acc[LD]; /* a local accumulator: provably unaliased, so the i loop vectorises */
    for (i = 0; i < LD; ++i) acc[i] = 0;
    for (k = 0; k < NX; ++k) {
      real w = W[k + NX * j];
      if (w == 0) continue;
      for (i = 0; i < LD; ++i) acc[i] += Y[i + LD * k] * w;
    }
    for (i = 0; i < LD; ++i) X[i + LD * j] = acc[i];
  }
  for (l = 0; l < NU; ++l) { /* Pg = P g */
    real acc[LD];
    for (i = 0; i < LD; ++i) acc[i] = 0;
    for (k = 0; k < NP; ++k) {
      real a = g[k + LD * l];
      for (i = 0; i < LD; ++i) acc[i] += Pin[i + LD * k] * a;
    }
    for (i = 0; i < LD; ++i) Pg[i + LD * l] = acc[i];
  }
  for (j = 0; j < NP; ++j) {
    real Kj[LD], Xr[LD];
    const real* restrict Xj = X + LD * j;
    const real* restrict Pj = Pin + LD * j;
    const real* restrict Qj = QBAR_LD + LD * j;
    for (i = 0; i < LD; ++i) Xr[i] = X[j + LD * i]; /* row j of X: (X')[:, j] */
    for (i = 0; i < LD; ++i) Kj[i] = Qj[i] + (Xj[i] + Xr[i]) - (real)GAMMA * Pj[i];
    for (l = 0; l < NU; ++l) {
      const real* restrict Pgl = Pg + LD * l;
      real c = Pg[j + LD * l], ri = RINV[l];
      for (i = 0; i < LD; ++i) Kj[i] -= (Pgl[i] * c) * ri;
    }
    {
      real* Pcj = Pc + LD * j;
      real* restrict Aj = Acc + LD * j;
      real* restrict Sj = Snext + LD * j;
      if (stage == 0) {
        for (i = 0; i < LD; ++i) { Aj[i] = Kj[i]; Sj[i] = Pcj[i] + hs * Kj[i]; }
      } else if (stage < 3) {
        for (i = 0; i < LD; ++i) { Aj[i] += 2 * Kj[i]; Sj[i] = Pcj[i] + hs * Kj[i]; }
      } else {
        for (i = 0; i < LD; ++i) Pcj[i] += h6 * (Aj[i] + Kj[i]);
      }
    }
  }
}

int @P@_sol_p_update(state* s, const real* x, const real* P, real dt, long nsub, real* Pn, real* u, real* V,
                     real* rho) {
  long sub;
  int i, j, k, l;
  real h = dt / (real)nsub;
  real* restrict Pc = s->pw_P;
  real* restrict S1 = s->pw_S;
  real* restrict S2 = s->pw_K;
  real* restrict Acc = s->pw_acc;
  /* the per-update terms: G (nonzeros), g, Phi from CasADi */
  s->arg[0] = x; s->arg[1] = s->Xi;
  s->res[0] = s->pw_Gz; s->res[1] = 0; s->res[2] = s->pw_gd; s->res[3] = s->pw_phi;
  if (@P@_p_terms(s->arg, s->res, s->iw, s->w, 0)) return 1;
  for (l = 0; l < NU; ++l) for (i = 0; i < LD; ++i) s->pw_g[i + LD * l] = i < NP ? s->pw_gd[i + NP * l] : 0;
  for (k = 0; k < LD * LD; ++k) s->pw_X[k] = 0; /* X's padding columns */
  for (j = 0; j < NP; ++j) { /* P's upper triangle, mirrored, padded */
    for (i = 0; i <= j; ++i) Pc[i + LD * j] = Pc[j + LD * i] = P[i + NP * j];
    for (i = NP; i < LD; ++i) Pc[i + LD * j] = 0;
  }
  for (sub = 0; sub < nsub; ++sub) {
    pw_stage(s, Pc, 0, h, Pc, Acc, S1);
    pw_stage(s, S1, 1, h, Pc, Acc, S2);
    pw_stage(s, S2, 2, h, Pc, Acc, S1);
    pw_stage(s, S1, 3, h, Pc, Acc, S2);
  }
  for (j = 0; j < NP; ++j) for (i = 0; i < NP; ++i) Pn[i + NP * j] = Pc[i + LD * j];
  {
    real Pphi[LD], Pg[LD * NU], rows[LD], acc, big = 0;
    /* u = -g' P Phi / r, V = Phi' P Phi, at Pn */
    for (i = 0; i < LD; ++i) Pphi[i] = 0;
    for (k = 0; k < NP; ++k) for (i = 0; i < LD; ++i) Pphi[i] += Pc[i + LD * k] * s->pw_phi[k];
    for (l = 0; l < NU; ++l) {
      acc = 0;
      for (i = 0; i < NP; ++i) acc += s->pw_g[i + LD * l] * Pphi[i];
      u[l] = -acc / R_DIAG[l];
    }
    acc = 0;
    for (i = 0; i < NP; ++i) acc += s->pw_phi[i] * Pphi[i];
    *V = acc;
    /* rho = 2 max_i sum_j |A_c,ij|, A_c = G W - g R^-1 (Pn g)' - gamma/2 I (column by column) */
    for (l = 0; l < NU; ++l) {
      for (i = 0; i < LD; ++i) Pg[i + LD * l] = 0;
      for (k = 0; k < NP; ++k) for (i = 0; i < LD; ++i) Pg[i + LD * l] += Pc[i + LD * k] * s->pw_g[k + LD * l];
    }
    pw_GW(s->pw_Gz, s->Xi, S1);
    for (i = 0; i < LD; ++i) rows[i] = 0;
    for (j = 0; j < NP; ++j) {
      for (i = 0; i < LD; ++i) {
        real a = S1[i + LD * j];
        for (l = 0; l < NU; ++l) a -= s->pw_g[i + LD * l] * (RINV[l] * Pg[j + LD * l]);
        if (i == j) a -= (real)GAMMA / 2;
        rows[i] += fabs(a);
      }
    }
    for (i = 0; i < NP; ++i) if (!(rows[i] <= big)) big = rows[i]; /* a NaN row propagates */
    *rho = 2 * big;
  }
  return 0;
}
#else
int @P@_sol_p_update(state* s, const real* x, const real* P, real dt, long nsub, real* Pn, real* u, real* V,
                     real* rho) {
  long i;
  int rc = 0;
  real hsub = dt / (real)nsub;
  if (nsub == P_SUBSTEPS) return call_update(s, x, P, dt, Pn, u, V, rho);
  memcpy(Pn, P, sizeof(real) * NP * NP);
  for (i = 0; i < nsub; ++i) { /* Pn -> Pa -> Pn */
    s->arg[0] = x; s->arg[1] = Pn; s->arg[2] = s->Xi; s->arg[3] = &hsub; s->res[0] = s->Pa;
    rc |= @P@_p_rk4(s->arg, s->res, s->iw, s->w, 0);
    memcpy(Pn, s->Pa, sizeof(real) * NP * NP);
  }
  rc |= call_control_value(s, x, Pn, u, V);
  rc |= call_stiffness(s, x, Pn, rho);
  return rc;
}
#endif

/* --- database and regression (identify.py) ---------------------------------------------- */
static void db_refresh(state* s) {
  int a, b, r, i;
  for (a = 0; a < NK; ++a) {
    for (b = a; b < NK; ++b) {
      real acc = 0;
      for (r = 0; r < s->db_size; ++r) acc += s->db_theta[r * NK + a] * s->db_theta[r * NK + b];
      s->G[a + NK * b] = acc;
      s->G[b + NK * a] = acc;
    }
    for (i = 0; i < NX; ++i) {
      real acc = 0;
      for (r = 0; r < s->db_size; ++r) acc += s->db_theta[r * NK + a] * s->db_xdot[r * NX + i];
      s->B[a + NK * i] = acc;
    }
  }
  s->db_updates = 0;
}

static void db_add(state* s, const real* theta, const real* xdot) {
  int a, b, i, slot = s->db_head;
  if (s->db_size == ND) {
    const real* ot = s->db_theta + slot * NK;
    const real* oy = s->db_xdot + slot * NX;
    for (b = 0; b < NK; ++b) for (a = 0; a < NK; ++a) s->G[a + NK * b] -= ot[a] * ot[b];
    for (i = 0; i < NX; ++i) for (a = 0; a < NK; ++a) s->B[a + NK * i] -= ot[a] * oy[i];
  } else {
    s->db_size += 1;
  }
  memcpy(s->db_theta + slot * NK, theta, sizeof(real) * NK);
  memcpy(s->db_xdot + slot * NX, xdot, sizeof(real) * NX);
  for (b = 0; b < NK; ++b) for (a = 0; a < NK; ++a) s->G[a + NK * b] += theta[a] * theta[b];
  for (i = 0; i < NX; ++i) for (a = 0; a < NK; ++a) s->B[a + NK * i] += theta[a] * xdot[i];
  s->db_head = (slot + 1) % ND;
  s->db_total_added += 1;
  s->db_updates += 1;
  if (s->db_updates >= ND) db_refresh(s);
}

static real norm2(const real* v, int n) {
  int i;
  real acc = 0;
  for (i = 0; i < n; ++i) acc += v[i] * v[i];
  return sqrt(acc);
}

int @P@_sol_observe_weighted(state* s, const real* theta, const real* xdot, real w, real* err) {
  int i, j, admit;
  real e = 0, ny;
  /* a non-finite sample, or one whose square would overflow Theta'Theta, is never stored */
  for (j = 0; j < NK; ++j) if (!(fabs((double)theta[j]) < SAMPLE_LIMIT)) break;
  for (i = 0; i < NX && j == NK; ++i) if (!(fabs((double)xdot[i]) < SAMPLE_LIMIT)) break;
  if (j < NK || i < NX) {
    s->rejected_samples += 1;
    if (err) *err = (real)INFINITY;
    return 0;
  }
  for (i = 0; i < NX; ++i) {
    real pred = 0;
    for (j = 0; j < NK; ++j) pred += s->Xi[i + NX * j] * theta[j];
    s->r[i] = xdot[i] - pred;
  }
  e = norm2(s->r, NX);
  ny = norm2(xdot, NX);
  if (ny < (real)ADMIT_FLOOR) ny = (real)ADMIT_FLOOR;
  admit = s->db_size < MIN_SAMPLES || s->fits == 0 || e > (real)ADMIT_TOL * ny;
  if (admit) {
    if (w != 1) { /* the row times sqrt(w): weighted least squares on the same normal equations */
      real sw = sqrt(w);
      for (j = 0; j < NK; ++j) s->tw[j] = theta[j] * sw;
      for (i = 0; i < NX; ++i) s->yw[i] = xdot[i] * sw;
      db_add(s, s->tw, s->yw);
    } else {
      db_add(s, theta, xdot);
    }
    s->dirty = 1;
  }
  if (err) *err = e;
  return admit;
}

int @P@_sol_observe(state* s, const real* theta, const real* xdot, real* err) {
  return @P@_sol_observe_weighted(s, theta, xdot, 1, err);
}

/* Upper Cholesky A = U'U in place (U in the upper triangle), as LAPACK potrf: fails on a pivot <= 0. */
static int cholesky(real* A, int n) {
  int i, j, k;
  for (j = 0; j < n; ++j) {
    real ajj = A[j + n * j];
    for (k = 0; k < j; ++k) ajj -= A[k + n * j] * A[k + n * j];
    if (!(ajj > 0)) return 1;
    ajj = sqrt(ajj);
    A[j + n * j] = ajj;
    for (i = j + 1; i < n; ++i) {
      real aji = A[j + n * i];
      for (k = 0; k < j; ++k) aji -= A[k + n * j] * A[k + n * i];
      A[j + n * i] = aji / ajj;
    }
  }
  return 0;
}

/* Minimum-norm solution of the symmetric system A x = b (numpy.linalg.lstsq, rcond = eps * n):
 * cyclic Jacobi eigendecomposition A = V diag(l) V', x = sum over |l_k| > cutoff of v_k (v_k'b) / l_k.
 * A is destroyed; V is n x n work. */
static void minnorm_solve(real* A, real* V, int n, const real* b, real* x) {
  int sweep, p, q, k;
  real lmax = 0, cutoff;
  for (p = 0; p < n; ++p) for (q = 0; q < n; ++q) V[p + n * q] = (p == q) ? 1 : 0;
  for (sweep = 0; sweep < 60; ++sweep) {
    real off = 0, tot = 0;
    for (p = 0; p < n; ++p) {
      for (q = 0; q < n; ++q) {
        tot += A[p + n * q] * A[p + n * q];
        if (p != q) off += A[p + n * q] * A[p + n * q];
      }
    }
    if (!(off > REAL_EPS * REAL_EPS * tot)) break;
    for (p = 0; p < n - 1; ++p) {
      for (q = p + 1; q < n; ++q) {
        real apq = A[p + n * q], th, t, c, sn;
        if (apq == 0) continue;
        th = (A[q + n * q] - A[p + n * p]) / (2 * apq);
        t = (th >= 0 ? 1 : -1) / (fabs(th) + sqrt(th * th + 1));
        c = 1 / sqrt(t * t + 1);
        sn = t * c;
        for (k = 0; k < n; ++k) { /* columns p, q */
          real akp = A[k + n * p], akq = A[k + n * q];
          A[k + n * p] = c * akp - sn * akq;
          A[k + n * q] = sn * akp + c * akq;
        }
        for (k = 0; k < n; ++k) { /* rows p, q */
          real apk = A[p + n * k], aqk = A[q + n * k];
          A[p + n * k] = c * apk - sn * aqk;
          A[q + n * k] = sn * apk + c * aqk;
        }
        for (k = 0; k < n; ++k) {
          real vkp = V[k + n * p], vkq = V[k + n * q];
          V[k + n * p] = c * vkp - sn * vkq;
          V[k + n * q] = sn * vkp + c * vkq;
        }
      }
    }
  }
  for (k = 0; k < n; ++k) if (fabs(A[k + n * k]) > lmax) lmax = fabs(A[k + n * k]);
  cutoff = REAL_EPS * (real)n * lmax;
  for (p = 0; p < n; ++p) x[p] = 0;
  for (k = 0; k < n; ++k) {
    real lk = A[k + n * k], vb = 0;
    if (!(fabs(lk) > cutoff)) continue;
    for (p = 0; p < n; ++p) vb += V[p + n * k] * b[p];
    for (p = 0; p < n; ++p) x[p] += V[p + n * k] * (vb / lk);
  }
}

/* c[idx[0..na-1]] = solve(Gs[idx, idx] (+ ridge I), Bs[idx, out]) as identify._solve. */
static void solve_active(state* s, int na, int out) {
  int a, b, k;
  real* A = s->A;
  for (b = 0; b < na; ++b) {
    for (a = 0; a < na; ++a) A[a + na * b] = s->Gs[s->idx[a] + NK * s->idx[b]];
    s->r[b] = s->Bs[s->idx[b] + NK * out];
  }
  if (RIDGE > 0) for (a = 0; a < na; ++a) A[a + na * a] += (real)RIDGE;
  if (cholesky(A, na) == 0) {
    for (a = 0; a < na; ++a) { /* U'y = r */
      real acc = s->r[a];
      for (k = 0; k < a; ++k) acc -= A[k + na * a] * s->coef[k];
      s->coef[a] = acc / A[a + na * a];
    }
    for (a = na - 1; a >= 0; --a) { /* U c = y */
      real acc = s->coef[a];
      for (k = a + 1; k < na; ++k) acc -= A[a + na * k] * s->coef[k];
      s->coef[a] = acc / A[a + na * a];
    }
  } else {
    for (b = 0; b < na; ++b) {
      for (a = 0; a < na; ++a) A[a + na * b] = s->Gs[s->idx[a] + NK * s->idx[b]];
    }
    if (RIDGE > 0) for (a = 0; a < na; ++a) A[a + na * a] += (real)RIDGE;
    minnorm_solve(A, s->EV, na, s->r, s->coef);
  }
  for (a = 0; a < NK; ++a) s->c[a] = 0;
  for (a = 0; a < na; ++a) s->c[s->idx[a]] = s->coef[a];
}

void @P@_sol_stlsq_columns(state* s, const real* G, const real* B, const unsigned char* columns, real* Xi) {
  int i, j, it, na;
  real dmax = 0;
  for (j = 0; j < NK; ++j) {
    real g = G[j + NK * j];
    s->ds[j] = sqrt(g > 0 ? g : 0);
    if (s->ds[j] > dmax) dmax = s->ds[j];
  }
  for (j = 0; j < NK; ++j) {
    s->usable[j] = s->ds[j] > (real)1e-12 * (dmax > 1 ? dmax : 1) && (!columns || columns[j]);
    if (!s->usable[j]) s->ds[j] = 1;
  }
  for (j = 0; j < NK; ++j) {
    for (i = 0; i < NK; ++i) s->Gs[i + NK * j] = G[i + NK * j] / (s->ds[i] * s->ds[j]);
    for (i = 0; i < NX; ++i) s->Bs[j + NK * i] = B[j + NK * i] / s->ds[j];
  }
  for (i = 0; i < NX; ++i) {
    memcpy(s->active, s->usable, NK);
    for (it = 0; it < MAX_ITER; ++it) {
      int same = 1;
      na = 0;
      for (j = 0; j < NK; ++j) if (s->active[j]) s->idx[na++] = j;
      if (na > 0) {
        solve_active(s, na, i);
      } else {
        for (j = 0; j < NK; ++j) s->c[j] = 0;
      }
      for (j = 0; j < NK; ++j) {
        s->coef[j] = s->c[j] / s->ds[j];
        s->new_active[j] = s->active[j] && fabs(s->coef[j]) >= (real)THRESHOLD;
        if (s->new_active[j] != s->active[j]) same = 0;
      }
      if (same) break;
      memcpy(s->active, s->new_active, NK);
    }
    for (j = 0; j < NK; ++j) Xi[i + NX * j] = s->active[j] ? s->coef[j] : 0;
  }
}

void @P@_sol_stlsq(state* s, const real* G, const real* B, real* Xi) {
  @P@_sol_stlsq_columns(s, G, B, 0, Xi);
}

int @P@_sol_fit(state* s) {
  int k;
  if (!s->dirty || s->db_size < MIN_SAMPLES) return 0;
  s->dirty = 0;
#if EARLY_ON
  @P@_sol_stlsq_columns(s, s->G, s->B, (long long)s->db_total_added < EARLY_SAMPLES ? EARLY_COLS : 0, s->Xi_new);
#else
  @P@_sol_stlsq(s, s->G, s->B, s->Xi_new);
#endif
  for (k = 0; k < NX * NK; ++k) {
    if (!isfinite(s->Xi_new[k])) {
      s->rejected_fits += 1;
      return 0;
    }
  }
  memcpy(s->Xi, s->Xi_new, sizeof(real) * NX * NK);
  s->fits += 1;
  return 1;
}

/* --- P and control (controller.py) --------------------------------------------------------- */
/* controller._plausible: finite, max|P| <= p_limit and no diagonal entry below -1e-9 max(1, max|P|)
 * (from P0 >= 0 the forward P-ODE keeps P >= 0: a negative diagonal is an RK4 overshoot). */
static int p_ok(const real* P) {
  int k;
  real big = 0, dmin = 0;
  for (k = 0; k < NP * NP; ++k) {
    if (!isfinite(P[k])) return 0;
    if (fabs(P[k]) > big) big = fabs(P[k]);
  }
  if (big > (real)P_LIMIT) return 0;
  for (k = 0; k < NP; ++k) if (P[k + NP * k] < dmin) dmin = P[k + NP * k];
  return dmin >= (real)(-1e-9) * (big > 1 ? big : 1);
}

/* RK4 of the P-ODE over dt with n substeps chosen from the stiffness bound rho (RK4 stable for
 * dt/n rho <= 2.5); if the result is implausible retry 4x, 16x, 64x finer, else P = P0. */
static int advance_P(state* s, const real* xt, real dt, int model_changed, real* u) {
  int attempt, rc;
  long n = P_SUBSTEPS, m;
  real* Pn;
  real rho_n = 0, need;
  if (model_changed || !s->rho_valid) {
    if (call_stiffness(s, xt, s->P, &s->rho)) return @UP@_SOL_ERR_CASADI;
    s->rho_valid = 1;
  }
  need = dt * s->rho / (real)RK4_STABLE;
  while ((!isfinite(s->rho) || (real)n < need) && n < MAX_SUBSTEPS) n *= 2;
  if (n > P_SUBSTEPS) s->stiff_updates += 1;
  m = n;
  for (attempt = 0; attempt < 4; ++attempt) {
    if (m > 4 * MAX_SUBSTEPS) m = 4 * MAX_SUBSTEPS;
#if P_STEP_LOOPS
    rc = @P@_sol_p_update(s, xt, s->P, dt, m, s->Pa, u, &s->va, &rho_n);
    Pn = s->Pa;
#else
    if (m == P_SUBSTEPS) {
      rc = call_update(s, xt, s->P, dt, s->Pa, u, &s->va, &rho_n);
      Pn = s->Pa;
    } else {
      rc = call_rk4_steps(s, xt, m, dt, &Pn);
      rc |= call_control_value(s, xt, Pn, u, &s->va);
      rc |= call_stiffness(s, xt, Pn, &rho_n);
    }
#endif
    if (rc) return @UP@_SOL_ERR_CASADI;
    if (p_ok(Pn)) {
      memcpy(s->P, Pn, sizeof(real) * NP * NP);
      s->V = s->va;
      s->rho = rho_n;
      return 0;
    }
    s->stiff_retries += 1;
    m *= 4;
  }
  s->p_resets += 1;
  memcpy(s->P, P_INIT, sizeof(real) * NP * NP);
  s->rho_valid = 0;
  rc = call_control_value(s, xt, s->P, u, &s->va);
  s->V = s->va;
  return rc ? @UP@_SOL_ERR_CASADI : 0;
}

/* controller._warm_start: WARM_STEPS ordinary P updates of WARM_DT at xt, stopped by a reset to P0. */
static int warm_start(state* s, const real* xt) {
  long k, resets = s->p_resets;
  int rc;
  s->warm_pending = 0;
  for (k = 0; k < WARM_STEPS; ++k) {
    rc = advance_P(s, xt, (real)WARM_DT, k == 0, s->ua);
    if (rc) return rc;
    if (s->p_resets > resets) {
      s->warm_start_stopped += 1;
      break;
    }
  }
  s->warm_starts += 1;
  return 0;
}

static int control_update(state* s, const real* xt, int model_changed) {
  int j, rc = 0, finite = 1;
  real e[NU];
  if (s->adapt_P) {
    rc = advance_P(s, xt, (real)DT_CONTROL, model_changed, s->ua);
  } else {
    rc = call_control_value(s, xt, s->P, s->ua, &s->va);
    s->V = s->va;
  }
  if (rc) return @UP@_SOL_ERR_CASADI;
  if (EXPLORE_EPISODES > 1 && s->episode > 0)   /* explore_episodes: this episode's own multisine */
    explore(s->episode, (real)s->episode_samples * (real)H_SAMPLE, e);
  else
    explore(0, s->t, e);
  for (j = 0; j < NU; ++j) s->ua[j] += e[j];
  saturate(s->ua);
  for (j = 0; j < NU; ++j) if (!isfinite(s->ua[j])) finite = 0;
  if (!finite) {
    s->nonfinite_u += 1;
    for (j = 0; j < NU; ++j) s->ua[j] = 0;
    clip(s->ua);
  }
  memcpy(s->u, s->ua, sizeof(real) * NU);
  s->control_updates += 1;
  return 0;
}

/* --- public -------------------------------------------------------------------------------- */
void @P@_sol_reset_episode(state* s, int reset_P) {
  int j;
  if (reset_P) {
    memcpy(s->P, P_INIT, sizeof(real) * NP * NP);
    s->rho_valid = 0;
    s->warm_pending = WARM_ON && s->fits > 0;
  }
  if (s->episode_samples > 0) s->episode += 1;   /* a reset before the first step is no new episode */
  s->episode_samples = 0;
  s->phase = 0;
  s->has_prev = 0;
  for (j = 0; j < NU; ++j) s->u[j] = 0;
  s->V = 0;
  s->last_error = (real)NAN;
}

void @P@_sol_init(state* s) {
  memset(s, 0, sizeof(*s));
  memcpy(s->P, P_INIT, sizeof(real) * NP * NP);
  s->learning = 1;
  s->adapt_P = 1;
  @P@_sol_reset_episode(s, 0);
}

int @P@_sol_step_xdot(state* s, const real* x, const real* xdot, real* u) {
  int i, rc;
  real w = 1;
  for (i = 0; i < NX; ++i) {
    if (!isfinite(x[i])) {
      memcpy(u, s->u, sizeof(real) * NU);
      return @UP@_SOL_ERR_X;
    }
  }
  if (xdot) {
    for (i = 0; i < NX; ++i) {
      if (!isfinite(xdot[i])) {
        memcpy(u, s->u, sizeof(real) * NU);
        return @UP@_SOL_ERR_XDOT;
      }
    }
  }
  if (DERIVATIVE == 2 && !xdot && s->has_prev && s->learning) {
    memcpy(u, s->u, sizeof(real) * NU);
    return @UP@_SOL_ERR_XDOT;
  }
  for (i = 0; i < NX; ++i) s->xt[i] = x[i] - X_REF[i];
  if (s->has_prev && s->learning) {
    for (i = 0; i < NX; ++i) {
      if (DERIVATIVE == 0) {
        s->xs[i] = (real)0.5 * (s->prev_x[i] + s->xt[i]);
        s->yd[i] = (s->xt[i] - s->prev_x[i]) / (real)H_SAMPLE;
      } else if (DERIVATIVE == 1) {
        s->xs[i] = s->prev_x[i];
        s->yd[i] = (s->xt[i] - s->prev_x[i]) / (real)H_SAMPLE;
      } else {
        s->xs[i] = s->xt[i];
        s->yd[i] = xdot[i];
      }
    }
    if (call_theta(s, s->xs, s->u, s->theta)) return @UP@_SOL_ERR_CASADI;
#if WEIGHT_ON
    { /* row weight by closeness of the paired state */
      real q = 0;
#if WEIGHT_Q
      int k;
      for (k = 0; k < NX; ++k) {
        real qk = 0;
        for (i = 0; i < NX; ++i) qk += s->xs[i] * Q_WEIGHT[i * NX + k];
        q += qk * s->xs[k];
      }
#else
      for (i = 0; i < NX; ++i) q += s->xs[i] * s->xs[i];
#endif
      w = exp(-q / (real)WEIGHT_SIGMA2);
    }
#endif
    @P@_sol_observe_weighted(s, s->theta, s->yd, w, &s->last_error);
  }
  if (s->phase == 0) {
    int changed = 0;
    if (s->learning) {
      int first = s->fits == 0;
      changed = @P@_sol_fit(s);
      if (changed && first && WARM_ON) s->warm_pending = 1;
    }
    if (s->warm_pending && s->adapt_P) {
      rc = warm_start(s, s->xt);
      if (rc) return rc;
      changed = 1; /* P moved a long way: refresh the stiffness bound */
    }
    rc = control_update(s, s->xt, changed);
    if (rc) return rc;
  }
  memcpy(s->prev_x, s->xt, sizeof(real) * NX);
  s->has_prev = 1;
  s->phase = (s->phase + 1) % CONTROL_EVERY;
  s->t += (real)H_SAMPLE;
  s->samples += 1;
  s->episode_samples += 1;
  memcpy(u, s->u, sizeof(real) * NU);
  return @UP@_SOL_OK;
}

int @P@_sol_step(state* s, const real* x, real* u) {
  return @P@_sol_step_xdot(s, x, 0, u);
}
"""

_MAIN_C = r"""/* main.c: closed loop of the generated SOL controller '@P@' against the generated plant.
 * The plant is RK4 over each sample period h with u held (zero-order hold), as
 * solcasadi.simulate.simulate.  Prints t, x, u, J as CSV (the last row has no u).
 *
 *   ./@P@_example [-q] [duration [x0_1 ... x0_n]]
 *   -q: no CSV; a one-line summary on stderr (no stdio buffer: the run allocates no heap).
 */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <math.h>

#include "@P@_sol.h"
#include "@P@_plant.h"

#define NX @UP@_NX
#define NU @UP@_NU

static const double X0_DEFAULT[NX] = @X0@;
static const double DURATION_DEFAULT = @DURATION@;
static const double H = @H@;
@DOMAIN@
@PLANT_FUNCS@
int main(int argc, char** argv) {
  @P@_sol_state ctrl;
  @P@_real x[NX], xn[NX], u[NU], dJ, J = 0;@XD_DECL@
  double duration = DURATION_DEFAULT;
  int quiet = 0, a = 1, i, rc;
  long k, N, k_end;
  const char* stop = "timeout";
  if (a < argc && strcmp(argv[a], "-q") == 0) { quiet = 1; ++a; }
  if (a < argc) duration = strtod(argv[a++], 0);
  for (i = 0; i < NX; ++i) x[i] = (@P@_real)(a < argc ? strtod(argv[a++], 0) : X0_DEFAULT[i]);
  N = (long)floor(duration / H + 0.5);
  k_end = N;
  @P@_sol_init(&ctrl);
  if (!quiet) {
    printf("t");
    for (i = 0; i < NX; ++i) printf(",x%d", i + 1);
    for (i = 0; i < NU; ++i) printf(",u%d", i + 1);
    printf(",J\n");
  }
  for (k = 0; k < N; ++k) {
    @P@_real t = (@P@_real)((double)k * H);
    rc = @STEP_CALL@;@U_PREV@
    if (rc != @UP@_SOL_OK) { fprintf(stderr, "sol_step failed with %d at k=%ld\n", rc, k); return 1; }
    if (!quiet) {
      printf("%.17g", (double)t);
      for (i = 0; i < NX; ++i) printf(",%.17g", (double)x[i]);
      for (i = 0; i < NU; ++i) printf(",%.17g", (double)u[i]);
      printf(",%.17g\n", (double)J);
    }
    plant_step(x, u, t, (@P@_real)H, xn, &dJ);
    J += dJ;
    memcpy(x, xn, sizeof(x));
    for (i = 0; i < NX; ++i) if (!isfinite(x[i])) stop = "diverged";
@DOMAIN_CHECK@    if (strcmp(stop, "timeout") != 0) { k_end = k + 1; break; }
  }
  if (!quiet) {
    printf("%.17g", (double)k_end * H);
    for (i = 0; i < NX; ++i) printf(",%.17g", (double)x[i]);
    for (i = 0; i < NU; ++i) printf(",");
    printf(",%.17g\n", (double)J);
  } else {
    fprintf(stderr, "stop=%s samples=%ld J=%.17g x=", stop, k_end, (double)J);
    for (i = 0; i < NX; ++i) fprintf(stderr, "%s%.17g", i ? "," : "", (double)x[i]);
    fprintf(stderr, " fits=%ld db=%d admitted=%ld rejected_samples=%ld control_updates=%ld stiff_updates=%ld stiff_retries=%ld p_resets=%ld"
            " nonfinite_u=%ld warm_starts=%ld\n",
            ctrl.fits, ctrl.db_size, ctrl.db_total_added, ctrl.rejected_samples, ctrl.control_updates, ctrl.stiff_updates, ctrl.stiff_retries,
            ctrl.p_resets,
            ctrl.nonfinite_u, ctrl.warm_starts);
  }
  return 0;
}
"""

_BENCH_C = r"""/* bench.c: time the generated controller '@P@' (make bench).
 * 1. full @P@_sol_step in the closed loop against the plant, each call timed, >= 2e4 samples
 *    (the plant restarts from x0, P from P0, when it leaves D; the database and model stay);
 * 2. the P step + control law (p_substeps RK4 steps of P, then u, V and the stiffness bound) on the
 *    learned x, P, Xi, in 200 batches of up to 100 calls (about 50 us each): the driver's
 *    @P@_sol_p_update (what sol_step runs), CasADi's @P@_sol_update, and the driver's on a dense Xi.
 * Medians, in microseconds.  Timing only: the numbers vary with the machine and its load.
 */
#define _POSIX_C_SOURCE 199309L
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include <math.h>

#include "@P@_sol.h"
#include "@P@_funcs.h"
#include "@P@_plant.h"

#define NX @UP@_NX
#define NU @UP@_NU
#define NSTEP 20000
#define NBATCH 200
#define NREP 100

static const double X0_DEFAULT[NX] = @X0@;
static const double H = @H@;
@DOMAIN@
static double now_us(void) {
  struct timespec ts;
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return (double)ts.tv_sec * 1e6 + (double)ts.tv_nsec * 1e-3;
}

static int cmp(const void* a, const void* b) {
  double x = *(const double*)a, y = *(const double*)b;
  return (x > y) - (x < y);
}

static double median(double* v, int n) {
  qsort(v, (size_t)n, sizeof(double), cmp);
  return n % 2 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
}

@PLANT_FUNCS@
int main(void) {
  static @P@_sol_state ctrl; /* static here only to keep large states off the stack of the bench */
  @P@_real x[NX], xn[NX], u[NU], dJ, dt = (@P@_real)@DT@, Pn[@UP@_NP * @UP@_NP], uu[NU], V, rho;@XD_DECL@
  double* all = malloc(sizeof(double) * NSTEP);
  double* ctl = malloc(sizeof(double) * NSTEP);
  double* idf = malloc(sizeof(double) * NSTEP);
  static @P@_real Xi_l[NX * @UP@_NK], Xi_d[NX * @UP@_NK], Pw[@UP@_NP * @UP@_NP];
  static double batch[3][NBATCH];
  double t0, t1, tmax = 0, tsum = 0, sink = 0;
  int i, nc = 0, ni = 0, restarts = 0, nrep, nnz_w = 0;
  long k;
  const @P@_real* arg[@UP@_SZ_ARG];
  @P@_real* res[@UP@_SZ_RES];
  if (!all || !ctl || !idf) return 1;
  @P@_sol_init(&ctrl);
  for (i = 0; i < NX; ++i) x[i] = (@P@_real)X0_DEFAULT[i];
  for (k = 0; k < NSTEP; ++k) {
    int phase = ctrl.phase;
    t0 = now_us();
    @STEP_CALL@;@U_PREV@
    t1 = now_us();
    all[k] = t1 - t0;
    if (phase == 0) ctl[nc++] = t1 - t0; else idf[ni++] = t1 - t0;
    tsum += t1 - t0;
    if (t1 - t0 > tmax) tmax = t1 - t0;
    plant_step(x, u, (@P@_real)((double)k * H), (@P@_real)H, xn, &dJ);
    memcpy(x, xn, sizeof(x));
    for (i = 0; i < NX; ++i) {
      if (!isfinite(x[i])@BENCH_DOMAIN@) { /* left D: restart the plant, keep learning */
        for (i = 0; i < NX; ++i) x[i] = (@P@_real)X0_DEFAULT[i];
        @P@_sol_reset_episode(&ctrl, 1);
        restarts += 1;
        break;
      }
    }
  }
  /* the P step + control law, three ways in interleaved batches (same load for all three):
   * 0 the driver's @P@_sol_p_update (what sol_step runs) on the learned Xi, 1 CasADi's @P@_sol_update on the
   * learned Xi, 2 the driver's step on a dense Xi (every zero coefficient replaced by 1e-3: the worst case) */
  memcpy(Xi_l, ctrl.Xi, sizeof(Xi_l));
  for (i = 0; i < NX * @UP@_NK; ++i) Xi_d[i] = ctrl.Xi[i] != 0 ? ctrl.Xi[i] : (@P@_real)1e-3;
  for (i = 0; i < NX * @UP@_NP; ++i) nnz_w += ctrl.Xi[i] != 0;
  for (i = 0; i < 21; ++i) { /* calibrate: batches of about 50 us, so preemption rarely hits one */
    t0 = now_us();
    arg[0] = ctrl.xt; arg[1] = ctrl.P; arg[2] = ctrl.Xi; arg[3] = &dt;
    res[0] = Pn; res[1] = uu; res[2] = &V; res[3] = &rho;
    @P@_sol_update(arg, res, ctrl.iw, ctrl.w, 0);
    batch[0][i] = now_us() - t0;
  }
  nrep = (int)(50.0 / median(batch[0], 21));
  if (nrep < 1) nrep = 1;
  if (nrep > NREP) nrep = NREP;
  for (i = 0; i < NBATCH; ++i) {
    int r, mode;
    for (mode = 0; mode < 3; ++mode) {
      memcpy(ctrl.Xi, mode == 2 ? Xi_d : Xi_l, sizeof(Xi_l));
      memcpy(Pw, ctrl.P, sizeof(Pw));
      t0 = now_us();
      for (r = 0; r < nrep; ++r) {
        if (mode == 1) {
          arg[0] = ctrl.xt; arg[1] = Pw; arg[2] = ctrl.Xi; arg[3] = &dt;
          res[0] = Pn; res[1] = uu; res[2] = &V; res[3] = &rho;
          @P@_sol_update(arg, res, ctrl.iw, ctrl.w, 0);
        } else {
          @P@_sol_p_update(&ctrl, ctrl.xt, Pw, dt, @SUBS@, Pn, uu, &V, &rho);
        }
        sink += (double)uu[0];
      }
      t1 = now_us();
      batch[mode][i] = (t1 - t0) / nrep;
    }
  }
  memcpy(ctrl.Xi, Xi_l, sizeof(Xi_l));
  printf("system @P@ (%s)\n", sizeof(@P@_real) == sizeof(float) ? "float" : "double");
  printf("sizeof(@P@_sol_state) = %lu bytes\n", (unsigned long)sizeof(@P@_sol_state));
  printf("P step + control law, median of %d batches of %d calls (%d substeps; nonzeros of the learned W: %d of %d):\n",
         NBATCH, nrep, @SUBS@, nnz_w, NX * @UP@_NP);
  printf("  driver @P@_sol_p_update (@P_STEP@), learned Xi: %.3f us\n", median(batch[0], NBATCH));
  printf("  CasADi @P@_sol_update, learned Xi: %.3f us\n", median(batch[1], NBATCH));
  printf("  driver @P@_sol_p_update (@P_STEP@), dense Xi: %.3f us\n", median(batch[2], NBATCH));
  printf("full sol_step over %d samples: median %.3f us, mean %.3f us, max %.1f us\n", NSTEP,
         median(all, NSTEP), tsum / NSTEP, tmax);
  printf("  control-update samples (%d): median %.3f us; identification-only samples (%d): median %.3f us\n",
         nc, median(ctl, nc), ni, median(idf, ni));
  printf("  fits %ld, database %d, plant restarts %d (checksum %g)\n", ctrl.fits, ctrl.db_size, restarts, sink);
  free(all); free(ctl); free(idf);
  return 0;
}
"""

# The plant of the main and bench examples (both drive the same generated plant).
_PLANT_STEP = r"""static void plant_step(const @P@_real* x, const @P@_real* u, @P@_real t, @P@_real h, @P@_real* xn, @P@_real* dJ) {
  const @P@_real* arg[@PL_ARG@];
  @P@_real* res[@PL_RES@];
  casadi_int iw[@PL_IW@];
  @P@_real w[@PL_W@];
  arg[0] = x; arg[1] = u; arg[2] = &t; arg[3] = &h;
  res[0] = xn; res[1] = dJ;
  @P@_plant_rk4(arg, res, iw, w, 0);
}
"""

_PLANT_XDOT = r"""
/* the measured derivative under the input held over the last sample (derivative 'exact') */
static void plant_xdot(const @P@_real* x, const @P@_real* u, @P@_real* xd) {
  const @P@_real* arg[@PF_ARG@];
  @P@_real* res[@PF_RES@];
  casadi_int iw[@PF_IW@];
  @P@_real w[@PF_W@];
  arg[0] = x; arg[1] = u; res[0] = xd;
  @P@_plant_f(arg, res, iw, w, 0);
}
"""

#: The C flags of the generated Makefile (``codegen_bench`` builds with the same).
MAKEFILE_CFLAGS = "-std=c99 -O3 -ffp-contract=fast -Wall -Wextra -Werror -pedantic"

_MAKEFILE = """# Makefile for the generated SOL controller '@P@' (solcasadi @VERSION@).
#   make              library objects + the example closed loop (@P@_example)
#   make REAL=float   the same in single precision (make clean first when switching)
#   make run          the example: CSV of t, x, u, J on stdout
#   make bench        timing of sol_step and of the P step + control law
#   make ARCH=        portable code for any CPU of the family (default: -march=native if $(CC) accepts it)
#   make ARCH=-mcpu=cortex-m7 CC=arm-none-eabi-gcc ...   cross-compiling: name the target CPU
# -ffp-contract=fast lets the compiler fuse a*b+c into one FMA (ISO C mode forbids it by default):
# the results differ from the unfused ones in the last bits only.
CC ?= cc
REAL ?= double
CFLAGS ?= @CFLAGS@
ifeq ($(origin ARCH), undefined)
ARCH := $(shell $(CC) -march=native -E -x c /dev/null >/dev/null 2>&1 && echo -march=native)
endif
CPPFLAGS += -Dcasadi_real=$(REAL)
LDLIBS += -lm

LIB_OBJ = @P@_funcs.o @P@_sol.o
@PLANT_VARS@
.PHONY: all run bench clean
all: $(LIB_OBJ)@ALL_EXTRA@

%.o: %.c
\t$(CC) $(CPPFLAGS) $(CFLAGS) $(ARCH) -c $< -o $@

@P@_sol.o: @P@_sol.c @P@_sol.h @P@_funcs.h
@P@_funcs.o: @P@_funcs.c @P@_funcs.h
@PLANT_RULES@
clean:
\trm -f *.o @P@_example @P@_bench
"""

_PLANT_VARS = "PLANT_OBJ = @P@_plant.o\n"
_PLANT_RULES = """@P@_plant.o: @P@_plant.c @P@_plant.h
main.o: main.c @P@_sol.h @P@_plant.h
bench.o: bench.c @P@_sol.h @P@_funcs.h @P@_plant.h

@P@_example: main.o $(LIB_OBJ) $(PLANT_OBJ)
\t$(CC) $(CFLAGS) $(ARCH) $^ -o $@ $(LDLIBS)

@P@_bench: bench.o $(LIB_OBJ) $(PLANT_OBJ)
\t$(CC) $(CFLAGS) $(ARCH) $^ -o $@ $(LDLIBS)

run: @P@_example
\t./@P@_example

bench: @P@_bench
\t./@P@_bench
"""


def _fill(template: str, values: dict) -> str:
    out = template
    for k, v in values.items():
        out = out.replace(f"@{k}@", str(v))
    left = re.findall(r"@[A-Z_0-9]+@", out)
    if left:
        raise RuntimeError(f"template placeholders left unfilled: {sorted(set(left))}")
    return out


def _state_bytes(nreal, nptr, nlong, nint, nchar, real_size):
    """sizeof the state struct on LP64 given the member counts (members are ordered by alignment)."""
    b8 = nptr * 8 + nlong * 8
    size = nreal * real_size
    if real_size == 4 and b8 and size % 8:       # pointers after the float block need 8-alignment
        size += 4
    size += b8 + nint * 4 + nchar
    return size + (-size) % 8


#: SOLSettings fields the C driver implements (for derivative and saturation: these values).
_C_DERIVATIVES = tuple(d for d in DERIVATIVES if d != "smoothed")
_C_SATURATIONS = SATURATIONS
_C_FIELDS = {"h", "control_every", "threshold", "capacity", "min_samples", "derivative", "admit_tol",
             "admit_floor", "ridge", "p_substeps", "p_speed", "p_limit", "explore_amplitude", "explore_time",
             "seed", "saturation", "model_class", "model_class_until", "weight_sigma", "weight_metric", "p_warm_time",
             "p_warm_step", "explore_episodes", "explore_fmin", "explore_fmax"}


#: The C counts admitted samples in a long long; ``model_class_until=None`` (the whole run)
#: becomes this bound, 10^9 admitted samples (at least 11.5 days at 1 kHz).
_C_WHOLE_RUN = 10 ** 9


def _c_model_class_until(s: SOLSettings) -> int:
    """EARLY_SAMPLES of the C: admitted samples under ``model_class`` (0 for 'full')."""
    if s.model_class == "full":
        return 0
    return _C_WHOLE_RUN if s.model_class_until is None else int(s.model_class_until)


def unsupported_settings(settings: SOLSettings) -> list[str]:
    """The settings (``name=value``) the generated C does not implement; empty if it mirrors Python.

    A field outside the implemented set counts only when it differs from its
    default (new optional levers default to the old behaviour), and fields that
    only matter together with another one (``smooth_window``, ``smooth_order`` with
    ``derivative='smoothed'``; ``forget_after``, ``forget_explore`` with
    ``forget_tol > 0``; ``model_class_until`` with ``model_class`` 'linear' or 'odd';
    ``p_warm_step`` with ``p_warm_time > 0``; ``weight_metric`` with
    ``weight_sigma > 0``) only then.  Not implemented in C: ``derivative='smoothed'``,
    forgetting (``forget_tol > 0``), ``admit_noise`` and ``law_filter``.
    """
    from dataclasses import fields
    default = SOLSettings()
    inert = {"smooth_window": settings.derivative != "smoothed",
             "smooth_order": settings.derivative != "smoothed",
             "forget_after": settings.forget_tol == 0, "forget_explore": settings.forget_tol == 0,
             "model_class_until": settings.model_class == "full",
             "p_warm_step": getattr(settings, "p_warm_time", 0.0) == 0,
             "weight_metric": getattr(settings, "weight_sigma", 0.0) == 0}
    bad = []
    if settings.derivative not in _C_DERIVATIVES:
        bad.append(f"derivative={settings.derivative!r}")
    if settings.saturation not in _C_SATURATIONS:
        bad.append(f"saturation={settings.saturation!r}")
    for f in fields(settings):
        if f.name in _C_FIELDS or inert.get(f.name, False):
            continue
        v, d = getattr(settings, f.name), getattr(default, f.name)
        same = (v is d) or (type(v) is type(d) and np.array_equal(np.asarray(v, dtype=object), np.asarray(d, dtype=object)))
        if not same:
            bad.append(f"{f.name}={v!r}")
    return bad


def _check_supported(settings: SOLSettings) -> None:
    bad = unsupported_settings(settings)
    if bad:
        raise ParameterError(
            "the generated C does not implement the setting(s) " + ", ".join(bad)
            + f"; it would not behave as SOLController. Supported: derivative in {_C_DERIVATIVES}, saturation in "
              f"{_C_SATURATIONS}, and the other fields at their defaults")


def _check_prefix(prefix):
    if not isinstance(prefix, str) or not _NAME_RE.match(prefix):
        raise ArgumentError(f"prefix must be a C identifier (letters, digits, _; starting with a letter), got {prefix!r}")
    return prefix


def render(problem: SOLProblem, settings: SOLSettings | None = None, prefix: str = "sol", plant=None,
           x0=None, duration: float = 10.0, domain=None, P0=None, avoid_stack: bool = False,
           expand_rk4: bool | None = None, p_step: str | None = None, episodes: int = 16) -> dict[str, str]:
    """The C sources of the online SOL controller for ``problem``, as {file name: text}.

    Parameters
    ----------
    problem : SOLProblem
        Bases, cost, reference and bounds (any user problem).
    settings : SOLSettings, optional
        Tuning of the online loop, baked into the C (default ``SOLSettings()``).
        The exploration frequencies and phases are drawn from ``settings.seed``
        exactly as :class:`~solcasadi.exploration.Multisine` draws them.
    prefix : str
        C name prefix: functions are ``prefix_phi``, ..., the driver ``prefix_sol_step``.
    plant : solcasadi.simulate.Plant, optional
        With a plant, also the plant's RK4 step in C, an example ``main.c`` that runs
        the closed loop and prints CSV, a ``bench.c`` and their Makefile targets.
    x0 : array_like, optional
        Default initial state of the example (default zeros).
    duration : float
        Default run length of the example in seconds.
    domain : (lower, upper), optional
        The example stops when x leaves this box (as :func:`~solcasadi.simulate.simulate`).
    P0 : array_like, shape (p, p), optional
        Initial P (default zeros, as :class:`~solcasadi.controller.SOLController`).
    avoid_stack : bool
        CasADi's ``avoid_stack`` option (work in the caller's arrays, not on the stack).
    expand_rk4 : bool, optional
        Expand the RK4 step of P to SX (default: when p <= :data:`EXPAND_RK4_MAX_P`).
    episodes : int
        With ``settings.explore_episodes``, the number of episodes whose own
        multisine is baked in (default 16; :func:`render_system` uses the
        system's episode count); later episodes run without exploration.
    p_step : {'loops', 'casadi'}, optional
        How the driver advances P: ``loops`` runs the RK4 stages as C loops over the
        per-update terms G, W, g (G's sparsity baked in, W's zeros skipped, fixed-length
        column loops that vectorise); ``casadi`` calls the generated ``sol_update`` /
        ``p_rk4`` (default: with the shipped flags, -O3 -ffp-contract=fast -march=native,
        CASADI's straight-line symmetric RHS is faster than the loops at p = 5 and p = 13;
        see docs/codegen.md).

    Returns
    -------
    dict of str to str
    """
    if not isinstance(problem, SOLProblem):
        raise ArgumentError(f"problem must be a SOLProblem, got {type(problem).__name__}")
    s = settings or SOLSettings()
    if not isinstance(s, SOLSettings):
        raise ArgumentError(f"settings must be a SOLSettings, got {type(s).__name__}")
    prefix = _check_prefix(prefix)
    _check_supported(s)
    n, m, p, K, Nd = problem.n, problem.m, problem.p, problem.K, s.capacity
    if P0 is None:
        P0 = np.zeros((p, p))
    P0 = np.asarray(P0, float)
    if P0.shape != (p, p) or not np.all(np.isfinite(P0)):
        raise ParameterError(f"P0 must be a finite ({p}, {p}) array, got shape {P0.shape}")
    if not (isinstance(duration, (int, float)) and duration > 0):
        raise ParameterError(f"duration must be a number > 0, got {duration!r}")
    up = prefix.upper()

    fs = controller_functions(problem, s.p_substeps, prefix, expand_rk4)
    files = _codegen(f"{prefix}_funcs", [fs[k] for k in FUNCTIONS], avoid_stack)
    wk = _work([fs[k] for k in ("theta", "control", "value", "p_stiffness", "p_rk4", "sol_update", "p_terms")])
    if p_step is None:
        p_step = "casadi"
    if p_step not in P_STEPS:
        raise ParameterError(f"p_step must be one of {P_STEPS}, got {p_step!r}")
    loops = p_step == "loops"
    ld = -(-p // LD_MULTIPLE) * LD_MULTIPLE
    spG = fs["p_terms"].sparsity_out(0)
    nnzG = spG.nnz()
    pw = _loop_code(spG, n, p)

    # exploration, drawn as the controller draws it (one per episode with explore_episodes)
    n_ep = int(episodes) if s.explore_episodes else 1
    if n_ep < 1:
        raise ParameterError(f"episodes must be >= 1, got {episodes!r}")
    sines = [episode_exploration(m, s, e) for e in range(n_ep)]
    ms = sines[0]
    explore_on = int(np.any(ms.amplitude) and ms.duration > 0)
    n_sines = ms.freqs.shape[1]

    # saturation: only finite bounds produce code
    sat = [[] for _ in range(m)]
    for j in range(m):
        if np.isfinite(problem.u_min[j]):
            sat[j].append(f"  if (u[{j}] < (real){_lit(problem.u_min[j])}) u[{j}] = (real){_lit(problem.u_min[j])};\n")
        if np.isfinite(problem.u_max[j]):
            sat[j].append(f"  if (u[{j}] > (real){_lit(problem.u_max[j])}) u[{j}] = (real){_lit(problem.u_max[j])};\n")
    clip = "".join(t for sj in sat for t in sj) or "  (void)u;\n"
    if s.saturation == "tanh":
        lines = []
        for j in range(m):
            lo, hi = problem.u_min[j], problem.u_max[j]
            if np.isfinite(lo) and np.isfinite(hi):
                c, r = _lit(0.5 * (lo + hi)), _lit(0.5 * (hi - lo))
                lines.append(f"  u[{j}] = (real){c} + (real){r} * tanh((u[{j}] - (real){c}) / (real){r});\n")
            else:       # a one-sided or no bound: clipped, as saturate_tanh
                lines.extend(sat[j])
        saturate = "".join(lines) or "  (void)u;\n"
    else:
        saturate = "  clip(u);\n"

    counts = dict(
        nreal=(p * p + n * K + m + 4 + n + Nd * K + Nd * n + K * K + K * n + wk["w"] + 2 * p * p + m + 1
               + 3 * n + K + K * K + K * n + K + 2 * K * K + 3 * K + n * K + K + n),
        nptr=wk["arg"] + wk["res"], nlong=14, nint=wk["iw"] + 10 + K, nchar=3 * K)
    if loops:
        counts["nreal"] += nnzG + p * m + ld * m + p + 4 * ld * p + ld * ld + ld * n + ld * m
    deriv_id = {"midpoint": 0, "backward": 1, "exact": 2}[s.derivative]
    early = model_class_columns(problem, s)
    n_warm = max(1, int(np.ceil(s.p_warm_time / s.p_warm_step)))    # as SOLController._warm_start
    vals = {
        "P": prefix, "UP": up, "VERSION": __version__, "NX": n, "NU": m, "NP": p, "NK": K, "ND": Nd,
        **{f"{k}_PAD": f"{v:<6}" for k, v in (("NX", n), ("NU", m), ("NP", p), ("NK", K), ("ND", Nd))},
        "BASES": ", ".join(problem.bases.names).replace("*/", "* /"),   # stays inside the comment
        "SZ_ARG": wk["arg"], "SZ_RES": wk["res"], "SZ_IW": wk["iw"], "SZ_W": wk["w"],
        "NREAL": counts["nreal"], "NPTR": counts["nptr"], "NLONG": counts["nlong"], "NINT": counts["nint"],
        "NCHAR": counts["nchar"], "BYTES_D": _state_bytes(real_size=8, **counts),
        "BYTES_F": _state_bytes(real_size=4, **counts),
        "H": _lit(s.h), "CE": s.control_every, "DT": _lit(s.control_every * s.h * s.p_speed),
        "DERIV": s.derivative, "DERIV_ID": deriv_id, "THR": _lit(s.threshold), "MINS": s.min_samples,
        "ATOL": _lit(s.admit_tol), "AFLOOR": _lit(s.admit_floor), "RIDGE": _lit(s.ridge),
        "SUBS": s.p_substeps, "SPEED": _lit(s.p_speed), "PLIM": _lit(s.p_limit),
        "EAMP": ", ".join(_lit(a) for a in ms.amplitude), "ETIME": _lit(ms.duration), "SEED": s.seed,
        "EXPLORE_ON": explore_on, "NSINES": n_sines,
        "EAMP_ARR": _array(ms.amplitude), "EW": _array(np.concatenate([(2 * np.pi * q.freqs).ravel() for q in sines])),
        "EPH": _array(np.concatenate([q.phases.ravel() for q in sines])), "NEP": n_ep, "EEP": int(s.explore_episodes),
        "WMETRIC": s.weight_metric, "WEIGHT_Q": int(s.weight_metric == "Q"), "QW": _array(np.asarray(problem.Q, float).ravel()),
        "X_REF": _array(problem.x_ref), "P0": _array(P0), "SATURATE": saturate, "CLIP": clip,
        "SATNAME": s.saturation,
        "EARLY": s.model_class, "ES": _c_model_class_until(s), "EARLY_ON": int(early is not None),
        "EARLY_COLS": _int_array(early if early is not None else np.zeros(K, bool)),
        "WSIG": _lit(s.weight_sigma), "WEIGHT_ON": int(s.weight_sigma > 0),
        "WSIG2": _lit(s.weight_sigma ** 2 if s.weight_sigma > 0 else 1.0),
        "WARMT": _lit(s.p_warm_time), "WARMS": _lit(s.p_warm_step), "WARM_ON": int(s.p_warm_time > 0),
        "P_STEP_LOOPS": int(loops), "LD": ld, "QBAR": _array(np.vstack([problem.Qbar, np.zeros((ld - p, p))])), "RINV": _array(1.0 / problem.r),
        "RDIAG": _array(problem.r), "GAMMA": _lit(problem.gamma), "PG_CODE": pw["pg"], "GW_CODE": pw["gw"],
        "P_STEP_DOC": ("Loops (p_step='loops'): G's sparsity baked in, W's zeros skipped, upper triangle only."
                       if loops else "Calls the CasADi functions (p_step='casadi')."),
        "PW_MEMBERS": (f"  {prefix}_real pw_Gz[{max(1, nnzG)}], pw_gd[{p * m}], pw_g[{ld * m}], pw_phi[{p}]; "
                       "/* P step: per-update terms */\n"
                       f"  {prefix}_real pw_P[{ld * p}], pw_S[{ld * p}], pw_K[{ld * p}], pw_acc[{ld * p}], "
                       f"pw_X[{ld * ld}], pw_Y[{ld * n}], pw_Pg[{ld * m}]; "
                       f"/* P step: {ld}-row padded work */\n") if loops else "",
        "PW_INTS": "", "P_STEP": p_step,
        "WARMN": n_warm, "WARMDT": _lit(s.p_warm_time / n_warm if s.p_warm_time > 0 else 0.0),
    }
    files[f"{prefix}_sol.h"] = _fill(_SOL_H, vals)
    files[f"{prefix}_sol.c"] = _fill(_SOL_C, vals)

    if plant is not None:
        pstep = _renamed_sx(plant.step, f"{prefix}_plant_rk4")
        if pstep.size1_in(0) != n or pstep.size1_in(1) != m:
            raise ParameterError(f"the plant has {pstep.size1_in(0)} states and {pstep.size1_in(1)} inputs; "
                                 f"the problem has n={n}, m={m}")
        exact = s.derivative == "exact"
        plant_fs = [pstep]
        if exact:   # the example measures ẋ = f(x, u_prev) as simulate(..., exact_derivative=True)
            plant_fs.append(_renamed_sx(plant.f, f"{prefix}_plant_f"))
        files.update(_codegen(f"{prefix}_plant", plant_fs, avoid_stack))
        x0 = np.zeros(n) if x0 is None else np.asarray(x0, float).reshape(n)
        if domain is not None:
            lo, hi = (np.asarray(d, float).reshape(n) for d in domain)
            dom = (f"static const double D_LOW[NX] = {_array(lo)};\n"
                   f"static const double D_HIGH[NX] = {_array(hi)};\n")
            dom_check = ("    if (strcmp(stop, \"timeout\") == 0)\n"
                         "      for (i = 0; i < NX; ++i) if (x[i] < D_LOW[i] || x[i] > D_HIGH[i]) stop = \"domain\";\n")
        else:
            dom, dom_check = "", ""
        pv = dict(vals, X0=_array(x0), DURATION=_lit(duration), DOMAIN=dom, DOMAIN_CHECK=dom_check,
                  BENCH_DOMAIN=" || x[i] < D_LOW[i] || x[i] > D_HIGH[i]" if domain is not None else "",
                  PLANT_XDOT=_fill(_PLANT_XDOT, dict(vals, PF_ARG=max(1, plant_fs[-1].sz_arg()),
                                                     PF_RES=max(1, plant_fs[-1].sz_res()),
                                                     PF_IW=max(1, plant_fs[-1].sz_iw()),
                                                     PF_W=max(1, plant_fs[-1].sz_w()))) if exact else "",
                  XD_DECL=(f"\n  {prefix}_real xd[NX], u_prev[NU] = {{0}}; /* u_prev: the input held over the last sample */"
                           if exact else ""),
                  STEP_CALL=(f"(plant_xdot(x, u_prev, xd), {prefix}_sol_step_xdot(&ctrl, x, xd, u))" if exact
                             else f"{prefix}_sol_step(&ctrl, x, u)"),
                  U_PREV="\n    memcpy(u_prev, u, sizeof(u));" if exact else "",
                  PL_ARG=max(1, pstep.sz_arg()), PL_RES=max(1, pstep.sz_res()),
                  PL_IW=max(1, pstep.sz_iw()), PL_W=max(1, pstep.sz_w()))
        pv["PLANT_FUNCS"] = _fill(_PLANT_STEP, pv) + pv.pop("PLANT_XDOT")
        files["main.c"] = _fill(_MAIN_C, pv)
        files["bench.c"] = _fill(_BENCH_C, pv)
        mk = dict(vals, PLANT_VARS=_fill(_PLANT_VARS, vals), PLANT_RULES=_fill(_PLANT_RULES, vals),
                  ALL_EXTRA=f" {prefix}_example")
    else:
        mk = dict(vals, PLANT_VARS="", PLANT_RULES="", ALL_EXTRA="")
    files["Makefile"] = _fill(_MAKEFILE, dict(mk, CFLAGS=MAKEFILE_CFLAGS)).replace("\\t", "\t")
    return dict(sorted(files.items()))


def render_system(system, seed: int = 0, avoid_stack: bool = False) -> dict[str, str]:
    """:func:`render` for a benchmark of :mod:`solcasadi.systems` (name or System), prefix = its name.

    The example starts from the system's first paper x₀ (else its seeded draw) and runs
    its documented duration inside its domain D; the exploration uses ``seed``.
    """
    from .systems import System, get_system
    sy = get_system(system) if isinstance(system, str) else system
    if not isinstance(sy, System):
        raise ArgumentError(f"system must be a name or a System, got {type(system).__name__}")
    if isinstance(seed, bool) or not isinstance(seed, Integral) or seed < 0:
        raise ParameterError(f"seed must be an int >= 0, got {seed!r}")
    x0 = sy.paper_x0[0] if sy.paper_x0 else sy.sample_x0(0)
    return render(sy.problem(), sy.settings.with_(seed=int(seed)), prefix=sy.name, plant=sy.plant(),
                  x0=x0, duration=sy.duration, domain=sy.domain, avoid_stack=avoid_stack, episodes=sy.episodes)


def _write(files: dict[str, str], out_dir: str) -> list[str]:
    os.makedirs(out_dir, exist_ok=True)
    paths = []
    for name, text in files.items():
        path = os.path.join(out_dir, name)
        with open(path, "w", encoding="utf-8", newline="\n") as fh:
            fh.write(text)
        paths.append(path)
    return paths


def generate(problem: SOLProblem, out_dir: str, settings: SOLSettings | None = None, prefix: str = "sol",
             **kwargs) -> list[str]:
    """Write :func:`render`'s files into ``out_dir``; returns their paths.

    Examples
    --------
    >>> from solcasadi import bases as B, SOLProblem, SOLSettings
    >>> from solcasadi.codegen import generate
    >>> pr = SOLProblem(B.linear(2) + B.sin(2), m=1, Q=[[1, 0], [0, 1]], R=2.0)
    >>> generate(pr, "build/myctrl", SOLSettings(capacity=100), prefix="myctrl")  # doctest: +SKIP
    """
    return _write(render(problem, settings, prefix, **kwargs), out_dir)


def generate_system(system, out_dir: str, seed: int = 0, avoid_stack: bool = False) -> list[str]:
    """Write :func:`render_system`'s files into ``out_dir``; returns their paths."""
    return _write(render_system(system, seed, avoid_stack), out_dir)
