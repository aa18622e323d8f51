"""The diagnostics of a problem before any run: ``solcasadi check SYSTEM``.

:func:`check` builds the system's problem and reads off what decides whether SOL can
learn it, without running it: the bases at the reference (a learned input gain
W_jΦ(x_ref) is zero when every basis vanishes there), pairs of bases that data near the
reference cannot tell apart, the time scale (given or estimated) and the settings it
leads to, whether the plant's linearisation at x_ref is stabilisable, and whether the
initial set lies inside the domain D.  Each finding that needs the user's attention is
also a line of ``warnings``.
"""

from __future__ import annotations

import numpy as np

from .problem import collinear_bases
from .systems import load_system

__all__ = ["check"]


def _stabilisable(A: np.ndarray, B: np.ndarray, tol: float = 1e-9) -> tuple[bool, list[complex]]:
    """(A, B) stabilisable by the PBH test, and the eigenvalues with Re λ ≥ 0 that B cannot reach."""
    n = A.shape[0]
    bad = []
    for lam in np.linalg.eigvals(A):
        if lam.real >= -tol:
            s = np.linalg.svd(np.hstack([A - lam * np.eye(n), B]), compute_uv=False)
            if s[n - 1] <= tol * max(1.0, s[0]):          # rank [A − λI, B] < n: λ not reachable
                bad.append(complex(lam))
    return not bad, bad


def check(system) -> dict:
    """The diagnostics of ``system`` (a System, a benchmark name or ``FILE.py:NAME``), JSON-ready.

    Returns
    -------
    dict
        ``system``, ``n``, ``m``, ``p``, ``K``, ``bases``; ``phi_at_reference`` (Φ(x_ref)
        by basis name, nonzero entries only) and ``input_gain_vanishes``;
        ``input_gain`` (∂f/∂u at x_ref, n × m, the true plant's); ``collinear_bases``
        ([name, name, 1 − |cos|] pairs); ``open_loop_eigenvalues`` ([re, im] pairs),
        ``stabilisable`` and ``unreachable_unstable_modes``; ``time_scale`` (s) and
        ``time_scale_source`` ('given' or 'estimated'); ``settings`` (the nested form
        of the system's settings) and ``settings_source`` ('documented' or 'suggested');
        ``initial_set_inside_domain``; ``warnings``, one line per finding to act on.
    """
    from .lqr import linearize
    from .suggest import estimate_time_scale
    sy = load_system(system)
    pr = sy.problem()
    names = list(pr.bases.names)
    phi0 = np.asarray(pr.phi(np.zeros(pr.n)), float).ravel()
    A, B = linearize(sy.f(), sy.x_ref)
    ok, bad = _stabilisable(A, B)
    pairs = collinear_bases(pr.bases)
    given = sy.time_scale is not None
    tau = sy.time_scale if given else estimate_time_scale(sy)
    inside = bool(np.all(sy.initial_low >= sy.domain_low) and np.all(sy.initial_high <= sy.domain_high))
    documented = not getattr(sy, "_suggested", False)
    warnings = []
    if not np.any(phi0):
        warnings.append(f"every basis is 0 at x_ref, so the learned input gain vanishes there: add "
                        f"bases.constant({pr.n})")
    for a, b, gap in pairs:
        warnings.append(f"bases {a!r} and {b!r} are collinear near x_ref (1 - |cos| = {gap:.1e}): data near "
                        "the reference cannot tell their coefficients apart; drop one, or keep both if the plant "
                        "needs them far from x_ref (a small identification.ridge helps)")
    if not ok:
        modes = ", ".join(f"{z.real:.4g}{z.imag:+.4g}j" for z in bad)
        warnings.append(f"the linearisation at x_ref is not stabilisable: the input cannot reach the mode(s) {modes}")
    if not np.any(B):
        warnings.append("the input gain ∂f/∂u is 0 at x_ref: the input does not act on the plant there")
    return {
        "system": sy.name, "n": pr.n, "m": pr.m, "p": pr.p, "K": pr.K, "bases": names,
        "phi_at_reference": {nm: float(v) for nm, v in zip(names, phi0) if v != 0},
        "input_gain_vanishes": bool(not np.any(phi0)),
        "input_gain": B.tolist(),
        "collinear_bases": [[a, b, g] for a, b, g in pairs],
        "open_loop_eigenvalues": [[float(z.real), float(z.imag)] for z in np.linalg.eigvals(A)],
        "stabilisable": ok, "unreachable_unstable_modes": [[z.real, z.imag] for z in bad],
        "time_scale": float(tau), "time_scale_source": "given" if given else "estimated",
        "settings": sy.settings.as_dict(), "settings_source": "documented" if documented else "suggested",
        "initial_set_inside_domain": inside,
        "warnings": warnings,
    }
