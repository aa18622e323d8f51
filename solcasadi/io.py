"""Save and load a learned SOL controller; export its weights as a C header.

File format (``.npz``, one file, written by :func:`save`)
---------------------------------------------------------

A NumPy ``.npz`` archive (``numpy.load`` reads it; no pickle anywhere) with:

``header``
    A 0-d unicode array holding one JSON object:
    ``format`` ("solcasadi-controller"), ``version`` (:data:`VERSION`), ``n``, ``m``, ``p``,
    ``basis_names`` (list of p str), ``basis_monomials`` (list of p exponent
    lists or null), ``basis_function`` (the CasADi serialisation of the SX
    function x ↦ Φ(x), :meth:`casadi.Function.serialize`, so any expression the
    user wrote survives), ``gamma``, ``invariant_states`` (list of state indices;
    absent in older files: none), ``settings`` (the nested form of
    :meth:`SOLSettings.as_dict`), ``stats`` (controller counters), ``t_total`` (seconds the
    controller has run, which positions the exploration signal), ``learning``
    and ``adapt_P`` flags, ``identifier`` (``fits``, ``rejected_fits``,
    ``forgets``, ``rejected_samples``), ``database`` (``size``, ``head``,
    ``total_added``, ``updates``), ``episode`` and ``episode_started`` (the
    episode counter that picks each episode's multisine with
    ``exploration.every_episode``), ``noise_samples`` (with ``identification.admit_noise``),
    ``warm_start`` (a P warm start under way: ``[P-time covered, updates made]``, or null; absent
    in older files: none), ``native`` (whether the controller ran its functions as native code;
    absent in older files: false).
``Q``, ``R``, ``x_ref``, ``u_min``, ``u_max``
    Q (n×n), R (m, the diagonal), x_ref (n), the input bounds (m; ±inf when unbounded).
``Xi``, ``P``, ``P0``
    Ξ (n × p(1+m)), P and P₀ (p×p).
``db_records`` (N_d × (n+m), or N_d × p(1+m) with ``derivative='smoothed'``), ``db_xdot`` (N_d × n)
    The database ring buffer as stored (rows beyond ``size`` are zero): per
    sample the paired state x − x_ref and the held input, from which the
    controller rebuilds the Θ row (the Θ row itself with a smoothed derivative).
``db_G``, ``db_B``, ``db_yy``
    Its normal equations ΘᵀΘ and ΘᵀẊ and the sums of ẋ_i² as accumulated (so a
    resumed run is bit-identical to an uninterrupted one; ``db_yy`` absent in
    older files: summed again from the stored samples).
``prior_Xi``, ``prior_gram``, ``prior_low``, ``prior_high`` (only with a prior model)
    The prior's projection Ξ₀ (n × p(1+m)), its Gram matrix Ĝ₀ (K × K) and the box
    it was projected over; the header's ``prior`` holds its ``residual``,
    ``row_residuals``, ``samples`` and ``weight`` (:class:`solcasadi.prior.ProjectedPrior`).
``noise_d2`` (capacity × n, only with ``identification.admit_noise``)
    The ring buffer of second differences behind the noise estimate.

:func:`load` rebuilds the :class:`SOLProblem` and :class:`SOLController` and
restores Ξ, P and the database exactly, so learning resumes where it stopped
(``ctrl.learning = True``) or the controller runs frozen (:func:`load` with
``frozen=True`` sets ``learning = adapt_P = False``).

Format versions: 3 (this one) keeps the settings in their nested form, one
dict per component.  A file of version 1 or 2 (flat settings) is migrated when
loaded (:func:`solcasadi.settings.from_flat`): each flat name goes to its
component, and a setting since removed is dropped when at its old default; at
any other value the file is refused, since the controller would not behave as
saved.  A file of a newer version is refused with the advice to upgrade
solcasadi.  A file that is not a whole controller file (cut short, corrupt,
another program's) is refused with one line naming it.

:func:`save` writes a temporary file in the same directory and renames it over
the target, so a crash while writing leaves the previous file whole.

C header (:func:`export_c_header`)
----------------------------------

Constant arrays of ``double``, row-major (C order), printed with 17
significant digits (round-trips exactly), from the template
``solcasadi/codegen/templates/weights.h.in``:

``SOL_N``, ``SOL_M``, ``SOL_P``, ``SOL_K``
    Macros: states n, inputs m, bases p, regressor length p(1+m).
``SOL_XI`` (SOL_N × SOL_K)
    Ξ[i][k] at ``SOL_XI[i*SOL_K + k]``: ẋ_i = Σ_k Ξ[i][k] Θ_k.
``SOL_PMAT`` (SOL_P × SOL_P)
    P[i][j] at ``SOL_PMAT[i*SOL_P + j]``.
``SOL_X_REF`` (SOL_N), ``SOL_U_MIN``, ``SOL_U_MAX``, ``SOL_R`` (SOL_M), ``SOL_GAMMA``
    Reference, input bounds (±HUGE_VAL when unbounded), diagonal of R, discount.

Θ(x,u) = [Φ; Φu_1; ...; Φu_m] in the order of the bases named in a comment,
evaluated at x − x_ref.
"""

from __future__ import annotations

import json
import os
import tempfile
import zipfile
from dataclasses import fields

import casadi as ca
import numpy as np

from . import __version__
from .bases import Bases, state
from .codegen.renderer import fill
from .controller import SOLController
from .settings import SOLSettings
from .exceptions import ArgumentError, ParameterError
from .prior import ProjectedPrior
from .problem import SOLProblem

__all__ = ["save", "load", "export_c_header", "FORMAT", "VERSION"]

FORMAT = "solcasadi-controller"
VERSION = 3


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
        "gamma": pr.gamma, "invariant_states": list(pr.invariant_states), "settings": ctrl.settings.as_dict(),
        "stats": {f.name: getattr(ctrl.stats, f.name) for f in fields(ctrl.stats) if f.name != "extra"},
        "t_total": ctrl._t_total, "learning": bool(ctrl.learning), "adapt_P": bool(ctrl.adapt_P),
        # episodes pick their own multisine (exploration.every_episode); an episode under way ends at load
        "episode": int(ctrl._episode), "episode_started": bool(ctrl._k > 0),
        "noise_samples": int(getattr(ctrl, "_d2_n", 0)),
        "warm_start": [float(ctrl._warm_progress[0]), int(ctrl._warm_progress[1])] if ctrl._warm_pending else None,
        "native": bool(ctrl.native),
        "identifier": {"fits": idf.fits, "rejected_fits": idf.rejected_fits, "forgets": idf.forgets,
                       "rejected_samples": idf.rejected_samples},
        "database": {"size": idf.db.size, "head": idf.db._head, "total_added": idf.db.total_added,
                     "updates": idf.db._updates},
    }
    G2, B2, yy2 = idf.db.refresh_sums
    prior = {}
    if ctrl.prior is not None:
        pp = ctrl.prior
        header["prior"] = {"residual": pp.residual, "row_residuals": pp.row_residuals.tolist(),
                           "samples": pp.samples, "weight": pp.weight}
        prior = {"prior_Xi": pp.Xi, "prior_gram": pp.gram, "prior_low": pp.low, "prior_high": pp.high}
    path = os.fspath(path)
    if not path.endswith(".npz"):
        path += ".npz"
    folder = os.path.dirname(os.path.abspath(path))
    try:
        os.makedirs(folder, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=".solcasadi-", suffix=".npz", dir=folder)
    except OSError as e:
        raise ParameterError(f"cannot write {path!r}: {e.strerror or e}") from None
    try:
        with os.fdopen(fd, "wb") as fh:
            np.savez(fh, header=np.array(json.dumps(header)), Q=pr.Q, R=pr.r, x_ref=pr.x_ref,
                     u_min=pr.u_min, u_max=pr.u_max, Xi=idf.Xi, P=ctrl.P, P0=ctrl.P0,
                     db_records=idf.db.records, db_xdot=idf.db.xdot, db_G=idf.db.G, db_B=idf.db.B,
                     db_G2=G2, db_B2=B2, db_yy=idf.db.yy, db_yy2=yy2, **prior,
                     **({"noise_d2": ctrl._d2} if getattr(ctrl, "_d2", None) is not None else {}))
        os.replace(tmp, path)          # atomic: the previous file stays whole until this one is
    except BaseException:
        if os.path.exists(tmp):
            os.remove(tmp)
        raise
    return path


def load(path: str, frozen: bool = False, native: bool | None = None) -> SOLController:
    """Rebuild a controller written by :func:`save`.

    Parameters
    ----------
    path : str
        The ``.npz`` file.
    frozen : bool
        If True, model and P are frozen (run only); otherwise the saved
        ``learning``/``adapt_P`` flags are restored and learning resumes.
    native : bool, optional
        Run the functions as native code (:class:`SOLController`'s ``native``). Default: as
        the saved controller did, so that a resumed run rounds as the original (native code
        and CasADi's virtual machine differ in the last bits).

    Returns
    -------
    SOLController
        Ready for :meth:`SOLController.step` at the start of a new episode.
    """
    path = os.fspath(path)
    if not os.path.isfile(path):
        raise ParameterError(f"{path!r}: no such controller file")
    try:
        z = np.load(path, allow_pickle=False)
        header = json.loads(str(z["header"]))
        z = {k: z[k] for k in z.files}          # read every array now: a truncated member fails here
    except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile, zipfile.LargeZipFile) as e:
        why = "cut short or corrupt" if isinstance(e, (zipfile.BadZipFile, EOFError)) else str(e)
        raise ParameterError(f"{path!r} is not a whole solcasadi controller file ({why}); "
                             "write it again with solcasadi.io.save") from None
    if not isinstance(header, dict):
        raise ParameterError(f"{path!r} is not a solcasadi controller file (its header is not an object)")
    if header.get("format") != FORMAT:
        raise ParameterError(f"{path!r} has format {header.get('format')!r}, not a {FORMAT!r} file of solcasadi.io.save")
    version = header.get("version", 1)
    if not isinstance(version, int) or isinstance(version, bool) or version < 1:
        raise ParameterError(f"{path!r} has an invalid format version {version!r}")
    if version > VERSION:
        raise ParameterError(f"{path!r} is format version {version}, newer than this solcasadi "
                             f"({__version__}) reads (up to {VERSION}): upgrade solcasadi to load it")
    n, m = int(header["n"]), int(header["m"])
    f = ca.Function.deserialize(header["basis_function"])
    exprs = f.call([state(n)])
    exprs = [ca.SX(e) for e in exprs]
    monos = [tuple(mo) if mo is not None else None for mo in header["basis_monomials"]]
    bases = Bases(n, exprs, header["basis_names"], monos)
    u_min, u_max = z["u_min"], z["u_max"]
    pr = SOLProblem(bases, m, z["Q"], z["R"], header["gamma"], z["x_ref"],
                    None if np.all(np.isneginf(u_min)) else u_min,
                    None if np.all(np.isposinf(u_max)) else u_max, header.get("invariant_states", ()))
    try:
        settings = SOLSettings.from_dict(header["settings"])
    except (ValueError, TypeError) as e:
        raise ParameterError(f"{path!r}: {e}") from None
    prior = None
    if "prior_Xi" in z:
        hp = header["prior"]
        prior = ProjectedPrior(np.array(z["prior_Xi"], dtype=float), float(hp["residual"]),
                               np.array(hp["row_residuals"], dtype=float), np.array(z["prior_gram"], dtype=float),
                               np.array(z["prior_low"], dtype=float), np.array(z["prior_high"], dtype=float),
                               int(hp["samples"]), float(hp["weight"]))
    ctrl = SOLController(pr, settings, P0=z["P0"],
                         native=bool(header.get("native", False)) if native is None else bool(native), prior=prior)
    idf, db = ctrl.identifier, ctrl.identifier.db
    idf.Xi = np.array(z["Xi"], dtype=float)
    idf.fits = int(header["identifier"]["fits"])
    idf.rejected_fits = int(header["identifier"]["rejected_fits"])
    idf.forgets = int(header["identifier"].get("forgets", 0))
    idf.rejected_samples = int(header["identifier"].get("rejected_samples", 0))
    if "db_records" in z:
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
    if "db_G2" in z and z["db_G2"].shape == db._G2.shape:
        db.set_refresh_sums(z["db_G2"], z["db_B2"], z["db_yy2"] if "db_yy2" in z else None)
    else:                                  # an older file: the refresh sums from the stored samples
        db.rebuild_refresh_sums()
    if "db_yy" in z:
        db.yy = np.array(z["db_yy"], dtype=float)
    elif not db.decaying:                  # an older file: summed from the stored samples
        db.yy = np.sum(np.square(db.xdot[:db.size]), axis=0)
    ctrl.P = np.array(z["P"], dtype=float)
    ctrl._t_total = float(header["t_total"])
    for k, v in header["stats"].items():
        setattr(ctrl.stats, k, v)
    if "noise_d2" in z and getattr(ctrl, "_d2", None) is not None:     # admit_noise's estimate
        ctrl._d2[:] = z["noise_d2"]
        ctrl._d2_n = int(header.get("noise_samples", 0))
    # an episode under way when saved ends at load: resume at the next one
    ctrl._episode = int(header.get("episode", 0)) + int(bool(header.get("episode_started", False)))
    ctrl.reset_episode()            # draws that episode's exploration from the counter
    ctrl._warm_pending = header.get("warm_start") is not None    # a warm start under way goes on
    if ctrl._warm_pending:
        ctrl._warm_progress = (float(header["warm_start"][0]), int(header["warm_start"][1]))
    ctrl.learning = False if frozen else bool(header["learning"])
    ctrl.adapt_P = False if frozen else bool(header["adapt_P"])
    return ctrl


def _c_values(a) -> str:
    """Row-major values with 17 significant digits (round-trip exact); ±inf as math.h's ±HUGE_VAL."""
    return ", ".join(f"{v:.17g}" if np.isfinite(v) else ("HUGE_VAL" if v > 0 else "-HUGE_VAL")
                     for v in np.asarray(a, float).ravel(order="C"))


def export_c_header(ctrl: SOLController, path: str, guard: str = "SOL_WEIGHTS_H") -> str:
    """Write Ξ, P and the problem constants as a C header (layout in the module docstring); returns the path.

    The text is the template ``solcasadi/codegen/templates/weights.h.in``.
    """
    if not isinstance(ctrl, SOLController):
        raise ArgumentError(f"ctrl must be a SOLController, got {type(ctrl).__name__}")
    pr = ctrl.problem
    theta_names = list(pr.bases.names) + [f"u{j + 1}" if nm == "1" else f"{nm}*u{j + 1}"
                                          for j in range(pr.m) for nm in pr.bases.names]
    text = fill("weights.h.in", {
        "GUARD": guard, "N": pr.n, "M": pr.m, "NP": pr.p, "K": pr.K, "GAMMA": f"{pr.gamma:.17g}",
        "BASES": ", ".join(pr.bases.names), "THETA": ", ".join(theta_names),
        "SIZE_XI": np.asarray(ctrl.Xi).size, "XI": _c_values(ctrl.Xi),
        "SIZE_P": np.asarray(ctrl.P).size, "PMAT": _c_values(ctrl.P), "X_REF": _c_values(pr.x_ref),
        "U_MIN": _c_values(pr.u_min), "U_MAX": _c_values(pr.u_max), "R": _c_values(pr.r)})
    path = os.fspath(path)
    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    with open(path, "w") as fh:
        fh.write(text)
    return path
