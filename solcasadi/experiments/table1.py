"""The paper's Table 1: identified models and value functions, ours beside the paper's.

For the pendulum and the Lorenz system, with the exact ẋ and with finite
differences, :func:`table1_run` runs one learning trial and keeps Ξ and P;
:func:`table1_markdown` writes the identified equations and V(x) next to the
paper's (transcribed below from the LaTeX of Table 1), term by term, with the
relative difference |ours − paper| / |paper| of every coefficient.

Coordinates.  The paper writes the Lorenz model with exact ẋ in the original
coordinates (σ = 10, ρ = 28 appear as printed) but the one from differences in
the shifted x − x_ref (its ẋ₃ has −8.483 x₁ − 8.483 x₂, i.e. −√72 from the
shift to (−√72, −√72, 27)); both value functions are in x − x_ref.  Our model
lives in x − x_ref, so where the paper's is in original coordinates we
re-express ours there by :func:`to_original_coordinates` (exact when the span
of Φ is closed under translation, as polynomials are; the residual is reported).

Finite differences.  The paper uses the first-order ``(x_{k+1} − x_k)/h``
paired with x_k, which is our ``derivative='backward'``; our default pairing
``'midpoint'`` (second order) is listed too, against the same paper column.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field

import numpy as np

from ..exceptions import ParameterError
from ..readable import _join, equation_terms, value_terms
from ..systems import SYSTEMS, get_system

__all__ = ["PAPER_TABLE1", "TABLE1_X0", "Table1Run", "table1_run", "table1_markdown",
           "to_original_coordinates", "true_coefficients", "term_key"]

_S72 = math.sqrt(72.0)

#: The runs of Table 1: x0 per system.  Pendulum: the paper's second start of
#: Fig. pend1; Lorenz: from one equilibrium to the other (Fig. lorenz_state).
TABLE1_X0 = {"pendulum": [3.27, 1.92], "lorenz": [_S72, _S72, 27.0]}

#: Paper column name per derivative method of ours.
_COLUMN = {"exact": "exact", "backward": "difference", "midpoint": "difference"}

#: The paper's Table 1, transcribed: per system and column, the coordinates the
#: model is written in, the model (one {term: coefficient} per state) and V(x).
PAPER_TABLE1 = {
    "pendulum": {
        "exact": {
            "coordinates": "shifted",
            "model": [{"x2": -1.000},
                      {"x2": -1.000, "sin(x1)": -19.600, "u": 40.000}],
            "value": {"x1^2": 1.974, "x1*x2": -0.058, "x2^2": 0.036, "sin(x1)*x1": -2.2,
                      "sin(x1)*x2": -0.077, "sin(x1)^2": 1.548},
        },
        "difference": {
            "coordinates": "shifted",
            "model": [{"x2": -1.011},
                      {"x2": -0.995, "sin(x1)": -19.665, "u": 40.098}],
            "value": {"x1^2": 2.049, "x1*x2": -0.058, "x2^2": 0.036, "sin(x1)*x1": -2.371,
                      "sin(x1)*x2": -0.077, "sin(x1)^2": 1.630},
        },
    },
    "lorenz": {
        "exact": {
            "coordinates": "original",
            "model": [{"x1": -10.000, "x2": 10.000, "u": 1.000},
                      {"x1": 28.000, "x2": -1.000, "x1*x3": -1.000},
                      {"x3": -2.667, "x1*x2": 1.000}],
            "value": {"x1^2": 30.377, "x1*x2": 48.939, "x2^2": 25.311, "x3^2": 1.500,
                      "x1*x2*x3": -1.873, "x1^2*x2^2": 4.719, "x1^2*x3": -3.291,
                      "x1*x3^2": 1.469, "x1^2*x2*x3": -0.012},
        },
        "difference": {
            "coordinates": "shifted",
            "model": [{"x1": -10.070, "x2": 9.973, "u": 0.989},
                      {"x1": 0.993, "x2": -0.997, "x3": 8.483, "x1*x3": -1.000},
                      {"x1": -8.483, "x2": -8.483, "x3": -2.666, "x1*x2": 1.000}],
            "value": {"x1^2": 11.193, "x1*x2": 8.389, "x2^2": 42.855, "x1*x3": -20.950,
                      "x2*x3": 28.441, "x3^2": 32.045, "x1^2*x2": -1.899, "x1*x2^2": -4.777,
                      "x1*x2*x3": -0.456, "x1^2*x2^2": 5.064, "x1^2*x3": 2.953, "x1*x3^2": -8.168,
                      "x1^2*x2*x3": -2.633, "x1^2*x3^2": 1.353},
        },
    },
}

_SHOW = 5e-4        # a coefficient that prints as 0.000 is not listed as a term of ours


def _factors(name: str) -> list[str]:
    """Top-level factors of a term name, powers expanded: 'sin(x1)^2*x2' -> ['sin(x1)', 'sin(x1)', 'x2']."""
    parts, depth, cur = [], 0, ""
    for ch in name.replace(" ", ""):
        if ch == "*" and depth == 0:
            parts.append(cur)
            cur = ""
            continue
        depth += (ch == "(") - (ch == ")")
        cur += ch
    parts.append(cur)
    out = []
    for p in parts:
        m = re.fullmatch(r"(.+)\^(\d+)", p)
        if m and m.group(1).count("(") == m.group(1).count(")"):
            out.extend([m.group(1)] * int(m.group(2)))
        else:
            out.append(p)
    return [f for f in out if f != "1"]


def term_key(name: str) -> tuple:
    """A canonical key of a term name, so 'x2*x1' and 'x1*x2', 'sin(x1)^2' and 'sin(x1)*sin(x1)' match."""
    return tuple(sorted(_factors(name)))


def _random_points(system, K: int, rng):
    lo = np.where(np.isfinite(system.initial_low), system.initial_low, -1.0)
    hi = np.where(np.isfinite(system.initial_high), system.initial_high, 1.0)
    x = rng.uniform(lo, hi, size=(K, system.n))
    u = rng.uniform(-1.0, 1.0, size=(K, system.m))
    return x, u


def _lstsq_on_theta(problem, xs, us, targets):
    Th = np.array([np.asarray(problem.theta(x, u)).ravel() for x, u in zip(xs, us)])
    Xi, *_ = np.linalg.lstsq(Th, targets, rcond=None)
    resid = np.linalg.norm(Th @ Xi - targets) / max(np.linalg.norm(targets), 1e-300)
    return Xi.T, float(resid)


def to_original_coordinates(system, Xi, n_points: int = 400, seed: int = 0):
    """Ξ of a model in x − x_ref re-expressed on Θ(x, u) in the original coordinates.

    The model ẋ = Ξ Θ(x − x_ref, u) is evaluated at random points and refitted
    on Θ(x, u) by least squares.  Exact (residual ~1e-12) when the span of the
    bases is closed under translation (polynomials); otherwise the residual
    says how far from representable it is.

    Returns
    -------
    Xi_original : ndarray, shape (n, K)
    residual : float
        ‖ΘΞ' − ẋ‖ / ‖ẋ‖ of the refit.
    """
    pr = system.problem()
    rng = np.random.default_rng(seed)
    xs, us = _random_points(system, n_points, rng)
    xs = xs + 0.0
    y = np.array([np.asarray(pr.model(x - system.x_ref, u, Xi)).ravel() for x, u in zip(xs, us)])
    return _lstsq_on_theta(pr, xs, us, y)


def true_coefficients(system, coordinates: str = "shifted", n_points: int = 400, seed: int = 0):
    """The true plant projected on Θ: Ξ_true and the relative residual (≈0 when f is in the span of Θ)."""
    if coordinates not in ("shifted", "original"):
        raise ParameterError(f"coordinates must be 'shifted' or 'original', got {coordinates!r}")
    pr, f = system.problem(), system.f()
    rng = np.random.default_rng(seed)
    xs, us = _random_points(system, n_points, rng)
    y = np.array([np.asarray(f(x, u)).ravel() for x, u in zip(xs, us)])
    arg = xs - system.x_ref if coordinates == "shifted" else xs
    return _lstsq_on_theta(pr, arg, us, y)


@dataclass
class Table1Run:
    """One learning trial of Table 1: what was run and what was learned."""

    system: str
    derivative: str
    x0: list
    seed: int
    Xi: np.ndarray
    P: np.ndarray
    summary: dict = field(default_factory=dict)


def table1_run(system: str, derivative: str, x0=None, seed: int = 0, duration: float | None = None) -> Table1Run:
    """One learning trial with ``derivative`` in {'exact', 'backward', 'midpoint'}; keeps Ξ and P."""
    from ..runs import run_learning
    if derivative not in _COLUMN:
        raise ParameterError(f"derivative must be one of {sorted(_COLUMN)}, got {derivative!r}")
    sysobj = get_system(system)
    x0 = TABLE1_X0.get(system) if x0 is None else x0
    settings = sysobj.settings if derivative == "exact" else sysobj.settings.with_(derivative=derivative)
    res, ctrl, _ = run_learning(sysobj, x0, seed, episodes=1, duration=duration,
                                exact_derivative=derivative == "exact", settings=settings)
    keep = ("regulated", "time_to_regulate", "cost", "stop", "identified", "value_function")
    return Table1Run(system, derivative, res["x0"], seed, np.array(ctrl.Xi), np.array(ctrl.P),
                     {k: res[k] for k in keep})


def _fmt(c) -> str:
    return "" if c is None else f"{c:.3f}"


def _rel(ours, paper):
    if paper is None or paper == 0:
        return None
    return abs((ours or 0.0) - paper) / abs(paper)


def _fmt_rel(r, paper, ours) -> str:
    if paper is None:
        return "ours only"
    if r is None:
        return ""
    return f"{100 * r:.2g} %" + (" (missing)" if not ours else "")


def _compare(paper: dict, ours: list[tuple[float, str]]):
    """Rows (term, paper, ours, rel) over the union of terms, paper's order first."""
    mine = {}
    names = {}
    for c, name in ours:
        k = term_key(name)
        mine[k] = mine.get(k, 0.0) + c
        names.setdefault(k, name)
    rows, seen = [], set()
    for name, pc in paper.items():
        k = term_key(name)
        seen.add(k)
        oc = mine.get(k)
        rows.append((names.get(k, name), pc, oc, _rel(oc, pc)))
    for k, oc in mine.items():
        if k not in seen and abs(oc) >= _SHOW:
            rows.append((names[k], None, oc, None))
    return rows


def _block_stats(rows):
    """(max relative difference over the paper's terms, ‖ours − paper‖/‖paper‖ over all terms)."""
    rels = [r for _, p, _, r in rows if r is not None]
    d = np.array([(o or 0.0) - (p or 0.0) for _, p, o, _ in rows])
    ref = np.array([p or 0.0 for _, p, _, _ in rows])
    norm = float(np.linalg.norm(d) / np.linalg.norm(ref)) if np.linalg.norm(ref) else None
    return (max(rels) if rels else None), norm


def _value_expr(terms, n: int):
    """V(x) as a CasADi expression from (coefficient, term name) pairs (names as solcasadi prints them)."""
    import casadi as ca
    x = ca.SX.sym("x", n)
    env = {"sin": ca.sin, "cos": ca.cos, "exp": ca.exp, "tanh": ca.tanh, "__builtins__": {}}
    env.update({f"x{i + 1}": x[i] for i in range(n)})
    V = 0
    for c, name in terms:
        V = V + c * eval(name.replace("^", "**"), env)  # noqa: S307 - names from PAPER_TABLE1 or solcasadi.bases
    return x, V


def value_hessian(terms, n: int) -> np.ndarray:
    """½ ∂²V/∂x² at x − x_ref = 0: the local quadratic form of V, well determined even when bases are collinear."""
    import casadi as ca
    x, V = _value_expr(terms, n)
    H = ca.Function("H", [x], [ca.hessian(V, x)[0]])(np.zeros(n))
    return 0.5 * np.asarray(H)


def compare_run(run: Table1Run) -> dict:
    """Term-by-term comparison of one run with its paper column (model and V), with summary numbers."""
    system = get_system(run.system)
    col = PAPER_TABLE1[run.system][_COLUMN[run.derivative]]
    pr = system.problem()
    Xi, resid = run.Xi, 0.0
    if col["coordinates"] == "original" and np.any(system.x_ref):
        Xi, resid = to_original_coordinates(system, run.Xi)
    true_xi, true_resid = true_coefficients(system, col["coordinates"])
    ours_eq = equation_terms(pr.bases, pr.m, np.where(np.abs(Xi) >= _SHOW, Xi, 0.0))
    true_eq = equation_terms(pr.bases, pr.m, np.where(np.abs(true_xi) >= 1e-9, true_xi, 0.0))
    model_rows, model_true_err = [], []
    for i in range(system.n):
        rows = _compare(col["model"][i], ours_eq[i])
        true_map = {term_key(nm): c for c, nm in true_eq[i]}
        model_rows.append([(t, p, o, r, true_map.get(term_key(t), 0.0)) for t, p, o, r in rows])
    # ours against the true plant over every coefficient of Θ
    if true_resid < 1e-8:
        model_true_err = float(np.abs(Xi - true_xi).max())
    else:
        model_true_err = None
    vrows = _compare(col["value"], value_terms(pr.bases, run.P))
    flat = [(t, p, o, r) for rows in model_rows for t, p, o, r, _ in rows]
    m_max, m_norm = _block_stats(flat)
    v_max, v_norm = _block_stats(vrows)
    S_paper = value_hessian([(c, t) for t, c in col["value"].items()], system.n)
    S_ours = value_hessian(value_terms(pr.bases, run.P), system.n)
    s_rel = float(np.linalg.norm(S_ours - S_paper) / np.linalg.norm(S_paper))
    return {"system": run.system, "derivative": run.derivative, "paper_column": _COLUMN[run.derivative],
            "value_hessian_paper": S_paper.tolist(), "value_hessian_ours": S_ours.tolist(),
            "value_hessian_rel": s_rel,
            "coordinates": col["coordinates"], "transform_residual": resid,
            "model_rows": model_rows, "value_rows": vrows,
            "model_max_rel": m_max, "model_rel_norm": m_norm, "value_max_rel": v_max, "value_rel_norm": v_norm,
            "model_max_abs_err_vs_true": model_true_err, "true_in_span_residual": true_resid,
            "paper_equations": [_eq(i, col["model"][i]) for i in range(system.n)],
            "our_equations": [f"ẋ{i + 1} = " + _join([(o, t) for t, _, o, _, _ in model_rows[i] if o], 3)
                              for i in range(system.n)],
            "paper_value": "V(x) = " + _join([(c, t) for t, c in col["value"].items()], 3),
            "our_value": "V(x) = " + _join([(o, t) for t, _, o, _ in vrows if o is not None], 3),
            "run": {"x0": run.x0, "seed": run.seed, **run.summary}}


def _eq(i, terms):
    return f"ẋ{i + 1} = " + _join([(c, t) for t, c in terms.items()], 3)


_DERIV_TEXT = {"exact": "exact ẋ",
               "backward": "ẋ ≈ (x_{k+1} − x_k)/h paired with x_k (the paper's)",
               "midpoint": "ẋ ≈ (x_{k+1} − x_k)/h paired with the midpoint (ours by default)"}


def _mat(S) -> str:
    return "[" + "; ".join(" ".join(f"{v:.3f}" for v in row) for row in S) + "]"


def _pct(v):
    return "–" if v is None else f"{100 * v:.3g} %"


def table1_markdown(runs: list[Table1Run]) -> tuple[str, list[dict]]:
    """Table 1 as Markdown, and the per-run comparison dicts (for JSON).

    Systems of Table 1 that are not registered in :data:`solcasadi.systems.SYSTEMS`
    get a line saying so.
    """
    lines = ["# Table 1: identified models and value functions", "",
             "Paper values transcribed from the LaTeX of Table 1; relative difference = "
             "|ours − paper| / |paper| per coefficient. \"ours only\": a term the paper does not list; "
             "\"(missing)\": a paper term we did not identify. "
             "Summary: max relative difference over the paper's terms, and ‖ours − paper‖/‖paper‖ over all terms. "
             "V's coefficients depend on the run (P is integrated along the trajectory) and on nearly "
             "collinear bases (x1², x1·sin x1, sin² x1 near 0), so single V coefficients are poorly "
             "determined; the local quadratic form ½∇²V at x_ref is not, and is compared too.", ""]
    comps = []
    for name in PAPER_TABLE1:
        mine = [r for r in runs if r.system == name]
        lines += [f"## {name}", ""]
        if not mine:
            why = "not registered in solcasadi.systems" if name not in SYSTEMS else "not run"
            lines += [f"_{name}: {why}; no comparison._", ""]
            continue
        for run in mine:
            c = compare_run(run)
            comps.append(c)
            r = c["run"]
            status = (f"regulated at t = {r['time_to_regulate']:.2f} s" if r["regulated"]
                      else f"not regulated (stop: {r['stop']})")
            lines += [f"### {name}, {_DERIV_TEXT[run.derivative]}", "",
                      f"Run: x0 = {np.round(r['x0'], 3).tolist()}, seed {r['seed']}, {status}, J = {r['cost']:.4f}. "
                      f"Model compared in {c['coordinates']} coordinates"
                      + (f" (ours re-expressed; refit residual {c['transform_residual']:.1e})"
                         if c["coordinates"] == "original" and c["transform_residual"] else "") + ".", "",
                      "| | paper | ours |", "|---|---|---|"]
            for pe, oe in zip(c["paper_equations"], c["our_equations"]):
                lines.append(f"| model | {pe} | {oe} |")
            lines += [f"| value | {c['paper_value']} | {c['our_value']} |", "",
                      "| state | term | paper | ours | rel. diff | true plant |", "|---|---|---:|---:|---:|---:|"]
            for i, rows in enumerate(c["model_rows"]):
                for t, p, o, rel, tr in rows:
                    lines.append(f"| ẋ{i + 1} | {t} | {_fmt(p)} | {_fmt(o)} | {_fmt_rel(rel, p, o)} | {tr:.3f} |")
            lines += ["", "| V term | paper | ours | rel. diff |", "|---|---:|---:|---:|"]
            for t, p, o, rel in c["value_rows"]:
                lines.append(f"| {t} | {_fmt(p)} | {_fmt(o)} | {_fmt_rel(rel, p, o)} |")
            te = c["model_max_abs_err_vs_true"]
            lines += ["", f"Model: max rel. diff {_pct(c['model_max_rel'])}, norm {_pct(c['model_rel_norm'])}"
                      + (f"; max |Ξ_ours − Ξ_true| = {te:.2g}" if te is not None else "")
                      + f". Value: max rel. diff {_pct(c['value_max_rel'])}, norm {_pct(c['value_rel_norm'])}; "
                      f"local quadratic form ½∇²V(x_ref): paper {_mat(c['value_hessian_paper'])}, "
                      f"ours {_mat(c['value_hessian_ours'])}, rel. diff {_pct(c['value_hessian_rel'])}.", ""]
    return "\n".join(lines) + "\n", comps
