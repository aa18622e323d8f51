"""Save and load a learned SOL controller; export its weights as a C header.

File format (``.npz``, one file, written by :func:`save`)
--------------------------------------------------------

A NumPy ``.npz`` archive (``numpy.load`` reads it; no pickle anywhere) with:

``header``
    A 0-d unicode array holding one JSON object:
    ``format`` ("solcasadi-controller"), ``version`` (1), ``n``, ``m``, ``p``,
    ``basis_names`` (list of p str), ``basis_monomials`` (list of p exponent
    lists or null), ``basis_function`` (the CasADi serialisation of the SX
    function x ↦ Φ(x), :meth:`casadi.Function.serialize`, so any expression the
    user wrote survives), ``gamma``, ``settings`` (the :class:`SOLSettings`
    fields), ``stats`` (controller counters), ``t_total`` (seconds the
    controller has run, which positions the exploration signal), ``learning``
    and ``adapt_P`` flags, ``identifier`` (``fits``, ``rejected_fits``,
    ``forgets``, ``rejected_samples``), ``database`` (``size``, ``head``,
    ``total_added``, ``updates``), ``episode`` and ``episode_started`` (the
    episode counter that picks each episode's multisine with
    ``explore_episodes``), ``noise_samples`` (with ``admit_noise``).
``Q`` (n×n), ``R`` (m, the diagonal), ``x_ref`` (n), ``u_min``, ``u_max`` (m; ±inf when unbounded)
``Xi`` (n × p(1+m)), ``P`` (p×p), ``P0`` (p×p)
``db_records`` (N_d × (n+m), or N_d × p(1+m) with ``derivative='smoothed'``), ``db_xdot`` (N_d × n)
    The database ring buffer as stored (rows beyond ``size`` are zero): per
    sample the paired state x − x_ref and the held input, from which the
    controller rebuilds the Θ row (the Θ row itself with a smoothed derivative).
``db_G``, ``db_B``
    Its normal equations ΘᵀΘ and ΘᵀẊ as accumulated (so a resumed run is
    bit-identical to an uninterrupted one).
``noise_d2`` (capacity × n, only with ``admit_noise``)
    The ring buffer of second differences behind the noise estimate.

:func:`load` rebuilds the :class:`SOLProblem` and :class:`SOLController` and
restores Ξ, P and the database exactly, so learning resumes where it stopped
(``ctrl.learning = True``) or the controller runs frozen (:func:`load` with
``frozen=True`` sets ``learning = adapt_P = False``).

C header (:func:`export_c_header`)
----------------------------------

``static const double`` arrays, row-major (C order), printed with 17
significant digits (round-trips exactly)::

    #define SOL_N n            /* states */
    #define SOL_M m            /* inputs */
    #define SOL_P p            /* bases */
    #define SOL_K p*(1+m)      /* regressor length */
    SOL_XI[SOL_N * SOL_K]      /* Xi[i][k] at SOL_XI[i*SOL_K + k]: xdot_i = sum_k Xi[i][k] Theta_k */
    SOL_PMAT[SOL_P * SOL_P]    /* P[i][j] at SOL_PMAT[i*SOL_P + j] */
    SOL_X_REF[SOL_N], SOL_U_MIN[SOL_M], SOL_U_MAX[SOL_M], SOL_R[SOL_M], SOL_GAMMA

Θ(x,u) = [Φ; Φu_1; ...; Φu_m] in the order of the bases named in a comment,
evaluated at x − x_ref.
"""

from __future__ import annotations

import json
import os
from dataclasses import fields

import casadi as ca
import numpy as np

from .bases import Bases, state
from .controller import SOLController, SOLSettings
from .exceptions import ArgumentError, ParameterError
from .problem import SOLProblem

__all__ = ["save", "load", "export_c_header", "FORMAT", "VERSION"]

FORMAT = "solcasadi-controller"
VERSION = 1


def save(ctrl: SOLController, path: str) -> str:
    """Write ``ctrl`` (problem, settings, Ξ, P, database) to one ``.npz`` file; returns the path.

    The format is described in the module docstring.
    """
    if not isinstance(ctrl, SOLController):
        raise ArgumentError(f"ctrl must be a SOLController, got {type(ctrl).__name__}")
    pr, idf = ctrl.problem, ctrl.identifier
    b = pr.bases
    header = {
        "format": FORMAT, "version": VERSION, "n": pr.n, "m": pr.m, "p": pr.p,
        "basis_names": list(b.names),
        "basis_monomials": [list(mo) if mo is not None else None for mo in b.monomials],
        "basis_function": ca.Function("phi", [b.x], b.exprs).serialize(),
        "gamma": pr.gamma, "settings": ctrl.settings.as_dict(),
        "stats": {f.name: getattr(ctrl.stats, f.name) for f in fields(ctrl.stats) if f.name != "extra"},
        "t_total": ctrl._t_total, "learning": bool(ctrl.learning), "adapt_P": bool(ctrl.adapt_P),
        # episodes pick their own multisine (explore_episodes); an episode under way ends at load
        "episode": int(ctrl._episode), "episode_started": bool(ctrl._k > 0),
        "noise_samples": int(getattr(ctrl, "_d2_n", 0)),
        "identifier": {"fits": idf.fits, "rejected_fits": idf.rejected_fits, "forgets": idf.forgets,
                       "rejected_samples": idf.rejected_samples},
        "database": {"size": idf.db.size, "head": idf.db._head, "total_added": idf.db.total_added,
                     "updates": idf.db._updates},
    }
    path = os.fspath(path)
    if not path.endswith(".npz"):
        path += ".npz"
    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    np.savez(path, header=np.array(json.dumps(header)), Q=pr.Q, R=pr.r, x_ref=pr.x_ref,
             u_min=pr.u_min, u_max=pr.u_max, Xi=idf.Xi, P=ctrl.P, P0=ctrl.P0,
             db_records=idf.db.records, db_xdot=idf.db.xdot, db_G=idf.db.G, db_B=idf.db.B,
             **({"noise_d2": ctrl._d2} if getattr(ctrl, "_d2", None) is not None else {}))
    return path


def load(path: str, frozen: bool = False) -> SOLController:
    """Rebuild a controller written by :func:`save`.

    Parameters
    ----------
    path : str
        The ``.npz`` file.
    frozen : bool
        If True, model and P are frozen (run only); otherwise the saved
        ``learning``/``adapt_P`` flags are restored and learning resumes.

    Returns
    -------
    SOLController
        Ready for :meth:`SOLController.step` at the start of a new episode.
    """
    try:
        z = np.load(os.fspath(path), allow_pickle=False)
        header = json.loads(str(z["header"]))
    except (OSError, ValueError, KeyError) as e:
        raise ParameterError(f"{path!r} is not a solcasadi controller file ({e})") from None
    if header.get("format") != FORMAT or header.get("version") != VERSION:
        raise ParameterError(f"{path!r} has format {header.get('format')!r} v{header.get('version')!r}; "
                             f"expected {FORMAT!r} v{VERSION}")
    n, m = int(header["n"]), int(header["m"])
    f = ca.Function.deserialize(header["basis_function"])
    exprs = f.call([state(n)])
    exprs = [ca.SX(e) for e in exprs]
    monos = [tuple(mo) if mo is not None else None for mo in header["basis_monomials"]]
    bases = Bases(n, exprs, header["basis_names"], monos)
    u_min, u_max = z["u_min"], z["u_max"]
    pr = SOLProblem(bases, m, z["Q"], z["R"], header["gamma"], z["x_ref"],
                    None if np.all(np.isneginf(u_min)) else u_min,
                    None if np.all(np.isposinf(u_max)) else u_max)
    known = {fl.name for fl in fields(SOLSettings)}
    settings = SOLSettings(**{k: v for k, v in header["settings"].items() if k in known})
    ctrl = SOLController(pr, settings, P0=z["P0"])
    idf, db = ctrl.identifier, ctrl.identifier.db
    idf.Xi = np.array(z["Xi"], dtype=float)
    idf.fits = int(header["identifier"]["fits"])
    idf.rejected_fits = int(header["identifier"]["rejected_fits"])
    idf.forgets = int(header["identifier"].get("forgets", 0))
    idf.rejected_samples = int(header["identifier"].get("rejected_samples", 0))
    if "db_records" in z.files:
        db.records[:] = z["db_records"]
    elif db.row is None:                   # a file from before records: Θ rows, the same layout
        db.records[:] = z["db_theta"]
    else:
        raise ParameterError(f"{path!r} stores the database as Θ rows, from which the (x, u) records "
                             "this version keeps cannot be recovered")
    db.xdot[:] = z["db_xdot"]
    db.size, db._head = int(header["database"]["size"]), int(header["database"]["head"])
    db.total_added = int(header["database"]["total_added"])
    db.G, db.B = np.array(z["db_G"], dtype=float), np.array(z["db_B"], dtype=float)   # as accumulated: exact resume
    db._updates = int(header["database"]["updates"])
    ctrl.P = np.array(z["P"], dtype=float)
    ctrl._t_total = float(header["t_total"])
    for k, v in header["stats"].items():
        setattr(ctrl.stats, k, v)
    if "noise_d2" in z.files and getattr(ctrl, "_d2", None) is not None:     # admit_noise's estimate
        ctrl._d2[:] = z["noise_d2"]
        ctrl._d2_n = int(header.get("noise_samples", 0))
    # an episode under way when saved ends at load: resume at the next one
    ctrl._episode = int(header.get("episode", 0)) + int(bool(header.get("episode_started", False)))
    ctrl.reset_episode()            # draws that episode's exploration from the counter
    ctrl.learning = False if frozen else bool(header["learning"])
    ctrl.adapt_P = False if frozen else bool(header["adapt_P"])
    return ctrl


def _c_array(name: str, a: np.ndarray, comment: str) -> str:
    vals = ", ".join(f"{v:.17g}" if np.isfinite(v) else ("HUGE_VAL" if v > 0 else "-HUGE_VAL")
                     for v in np.asarray(a, float).ravel(order="C"))
    return f"/* {comment} */\nstatic const double {name}[{np.asarray(a).size}] = {{{vals}}};\n"


def export_c_header(ctrl: SOLController, path: str, guard: str = "SOL_WEIGHTS_H") -> str:
    """Write Ξ, P and the problem constants as a C header (layout in the module docstring); returns the path."""
    if not isinstance(ctrl, SOLController):
        raise ArgumentError(f"ctrl must be a SOLController, got {type(ctrl).__name__}")
    pr = ctrl.problem
    theta_names = list(pr.bases.names) + [f"u{j + 1}" if nm == "1" else f"{nm}*u{j + 1}"
                                          for j in range(pr.m) for nm in pr.bases.names]
    text = ["/* Generated by solcasadi.io.export_c_header: SOL weights, row-major, double. */",
            f"#ifndef {guard}", f"#define {guard}", "#include <math.h>", "",
            f"#define SOL_N {pr.n}", f"#define SOL_M {pr.m}", f"#define SOL_P {pr.p}", f"#define SOL_K {pr.K}",
            f"#define SOL_GAMMA {pr.gamma:.17g}", "",
            f"/* bases Phi (in x - x_ref): {', '.join(pr.bases.names)} */",
            f"/* Theta = [{', '.join(theta_names)}] */", "",
            _c_array("SOL_XI", ctrl.Xi, "Xi[i][k] at SOL_XI[i*SOL_K + k], shape SOL_N x SOL_K"),
            _c_array("SOL_PMAT", ctrl.P, "P[i][j] at SOL_PMAT[i*SOL_P + j], shape SOL_P x SOL_P"),
            _c_array("SOL_X_REF", pr.x_ref, "reference state, SOL_N"),
            _c_array("SOL_U_MIN", pr.u_min, "input lower bounds, SOL_M (-HUGE_VAL: none)"),
            _c_array("SOL_U_MAX", pr.u_max, "input upper bounds, SOL_M (HUGE_VAL: none)"),
            _c_array("SOL_R", pr.r, "diagonal of R, SOL_M"),
            f"#endif /* {guard} */", ""]
    path = os.fspath(path)
    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    with open(path, "w") as fh:
        fh.write("\n".join(text))
    return path
