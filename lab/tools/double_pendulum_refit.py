"""Why a double-pendulum run fails: the learned model after each episode, and what the run's data can identify.

    PYTHONPATH=. python tools/tuning/double_pendulum_refit.py --range 0.3 --seeds 60 --first-seed 20 --json out.json
    PYTHONPATH=. python tools/tuning/double_pendulum_refit.py --range 0.3 --seeds 60 --first-seed 20 --ridge-free gain

Each seed runs the benchmark's episode rule (up to ``--episodes``, default 5) with the
system's settings.  After every episode the learned model ẋ = ΞΘ(x, u) is linearised at
the upright (``casadi.jacobian``) and compared with the true linearisation (relative
Frobenius errors of A and B); an LQR designed on that linearisation (python-control, the
system's Q, R, γ and input bound) is then run on the true plant from the same x₀ for one
episode: whether the model is good enough for the plain LQR design on it, without any
learning (a model with no stabilising LQR solution counts as not, ``no_design``).

For a run that fails, all its samples are refitted offline, with the plant's exact ẋ
(``exact``) and with ẋ replaced by the true linearisation's A x + B u on the same samples
(``linear_data``, which has no nonlinear residual), by four fits: the shipped one (the odd
class, ridge and threshold of the settings), the odd class by plain least squares, and the
linear class with and without the ridge; each refit is judged as the online models are
(errors of A and B, and whether LQR on it regulates the plant).  ``sv_min`` is the smallest singular value of the
row-weighted, unit-norm regressor [θ₁, θ₂, q̇, θ̇₁, θ̇₂, u].

``--refit-bases paper sin centrifugal ...`` refits each failing run's samples (the exact ẋ) in
other bases as well: Φ itself (``paper``) or Φ with one of ``double_pendulum_sweep.py``'s
``--extra-bases`` added, odd class, by plain least squares and with the shipped ridge and
threshold. Each such refit is judged three ways, by whether LQR on it regulates the plant: the
refit's (A, B); its A with the true B; the true A with its B. That tells which half of the model
the data fail to determine.

``--ridge-free gain`` leaves the ridge off the 1·u column (the input gain at the upright),
``--ridge-free linear`` off that column and the x columns: the ridge then acts on the
nonlinear columns only; the offline refits then use the same rule.  The settings are
otherwise the system's.
"""

import argparse
import json

import casadi as ca
import numpy as np
from tqdm.auto import tqdm

import solcasadi.identify as identify
from solcasadi.controller import model_class_columns
from solcasadi.runs import _simulate, run_episodes, trajectory_summary
from solcasadi.lqr import LQRController, lqr_gain
from solcasadi.systems.double_pendulum import dynamics, linearization, system
from double_pendulum_sweep import EXTRA_BASES, with_extra_bases   # this folder is sys.path[0]

_library_stlsq = identify.stlsq


def column_ridge(penalised: np.ndarray):
    """An ``identify.stlsq`` whose (scalar) ridge acts on the ``penalised`` columns only."""
    def stlsq(G, B, threshold, ridge=0.0, max_iter=20, normalize=True, columns=None):
        if np.ndim(ridge) == 0 and G.shape[0] == penalised.size:
            ridge = ridge * penalised.astype(float)
        return _library_stlsq(G, B, threshold, ridge, max_iter, normalize, columns)
    return stlsq


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--range", type=float, default=0.3)
    ap.add_argument("--seeds", type=int, default=20)
    ap.add_argument("--first-seed", type=int, default=0)
    ap.add_argument("--episodes", type=int, default=5)
    ap.add_argument("--ridge-free", choices=["gain", "linear"])
    ap.add_argument("--refit-bases", nargs="+", default=[], choices=["paper"] + sorted(EXTRA_BASES),
                    help="also refit the failing runs' samples (exact ẋ) in these bases")
    ap.add_argument("--json")
    a = ap.parse_args()
    s = system(a.range)
    prob = s.problem()
    A, Bm = linearization()
    if a.ridge_free:
        free = np.zeros(prob.K, dtype=bool)
        free[prob.p + prob.bases.names.index("1")] = True
        if a.ridge_free == "linear":
            free[prob.linear_indices] = True
        identify.stlsq = column_ridge(~free)
    x, u = ca.SX.sym("x", 6), ca.SX.sym("u", 1)
    f_true = ca.Function("f", [x, u], [dynamics(x, u)])

    def model_jacobian(pr):
        """(x, u, Ξ) ↦ the model's (∂f/∂x, ∂f/∂u) in the bases of ``pr``."""
        Xs = ca.SX.sym("Xi", 6, pr.K)
        f = pr.model(x, u, Xs)
        return ca.Function("model_jacobian", [x, u, Xs], [ca.jacobian(f, x), ca.jacobian(f, u)])
    jac = model_jacobian(prob)
    variants = {}
    for name in a.refit_bases:
        pv = with_extra_bases(s, name).problem()
        variants[name] = (pv, model_jacobian(pv), model_class_columns(pv, s.settings))

    def errors(Xi, jac=jac):
        Ah, Bh = [np.array(v) for v in jac(np.zeros(6), np.zeros(1), Xi)]
        return Ah, Bh, float(np.linalg.norm(Ah - A) / np.linalg.norm(A)), float(np.linalg.norm(Bh - Bm) / np.linalg.norm(Bm))

    def lqr_regulates(Ah, Bh, x0, h):
        """Whether LQR on (Ah, Bh) regulates the true plant from x0 in one episode (None: no stabilising design)."""
        try:
            K = lqr_gain(Ah, Bh, s.Q, np.diag(s.R), s.gamma)
        except np.linalg.LinAlgError:
            return None, None
        tr = _simulate(s, LQRController(K, s.x_ref, s.u_min, s.u_max), x0, s.duration, h, False, False, "")
        return bool(np.linalg.eigvals(A - Bm @ K).real.max() < 0), bool(trajectory_summary(s, tr)["regulated"])

    rows = []
    for seed in tqdm(range(a.first_seed, a.first_seed + a.seeds), desc=f"±{a.range} rad", unit="seed"):
        x0 = s.sample_x0(seed)
        st = s.settings.with_(seed=seed)
        ctrl = s.controller(seed, st)
        trajs, eps = [], []

        def episode(ep):
            tr = _simulate(s, ctrl, x0, s.duration, st.h, False, False, "")
            summ = trajectory_summary(s, tr)
            trajs.append(tr)
            row = {"episode": ep, "regulated": bool(summ["regulated"]), "length": float(tr.t[-1])}
            if ctrl.identifier.has_model:
                Ah, Bh, row["A_err"], row["B_err"] = errors(ctrl.Xi)
                stab, reg = lqr_regulates(Ah, Bh, x0, st.h)
                row["no_design"] = stab is None
                row["design_stabilises_true_linearisation"] = bool(stab)
                row["lqr_on_model_regulates"] = bool(reg)
            eps.append(row)
            return tr, summ
        _, _, summ = run_episodes(s, ctrl, episode, a.episodes)
        row = {"seed": seed, "x0": x0.tolist(), "regulated": bool(summ["regulated"]), "episodes": eps}
        if not summ["regulated"]:
            X = np.vstack([t.x[:-1] for t in trajs])
            U = np.vstack([t.u for t in trajs])
            TH = np.array(prob.theta.map(len(X))(X.T, U.T)).T
            w = np.exp(-np.einsum("ij,jk,ik->i", X, s.Q, X) / st.weight_sigma ** 2)
            Z = np.hstack([X[:, 1:], U]) * np.sqrt(w)[:, None]
            row["sv_min"] = float(np.linalg.svd(Z / np.linalg.norm(Z, axis=0), compute_uv=False)[-1])
            exact = np.array(f_true.map(len(X))(X.T, U.T)).T
            for tag, Xd in (("exact", exact), ("linear_data", X @ A.T + U @ Bm.T)):
                G, Bn = (TH * w[:, None]).T @ TH, (TH * w[:, None]).T @ Xd
                for name, cls, ridge, thr in (("shipped", "odd", st.ridge, st.threshold), ("odd_plain", "odd", 0.0, 0.0),
                                               ("linear_plain", "linear", 0.0, 0.0),
                                               ("linear_ridge", "linear", st.ridge, st.threshold)):
                    Xi = identify.stlsq(G, Bn, thr, ridge, columns=model_class_columns(prob, st.with_(model_class=cls)))
                    Ah, Bh, ea, eb = errors(Xi)
                    row[f"{tag}/{name}"] = [ea, eb, bool(lqr_regulates(Ah, Bh, x0, st.h)[1])]
            for vname, (pv, jv, cols) in variants.items():
                TV = np.array(pv.theta.map(len(X))(X.T, U.T)).T
                G, Bn = (TV * w[:, None]).T @ TV, (TV * w[:, None]).T @ exact
                for fit, ridge, thr in (("plain", 0.0, 0.0), ("shipped", st.ridge, st.threshold)):
                    Ah, Bh, ea, eb = errors(identify.stlsq(G, Bn, thr, ridge, columns=cols), jv)
                    row[f"bases/{vname}/{fit}"] = [ea, eb] + [bool(lqr_regulates(Ai, Bi, x0, st.h)[1])
                                                              for Ai, Bi in ((Ah, Bh), (Ah, Bm), (A, Bh))]
        rows.append(row)
        if a.json:
            with open(a.json, "w") as fh:
                json.dump({"range": a.range, "ridge_free": a.ridge_free, "refit_bases": a.refit_bases, "rows": rows},
                          fh, indent=1)
    ok = sum(r["regulated"] for r in rows)
    print(f"±{a.range} rad, seeds {a.first_seed}-{a.first_seed + a.seeds - 1}"
          f"{', ridge free on ' + a.ridge_free if a.ridge_free else ''}: {ok}/{len(rows)} regulated within {a.episodes} episodes")
    after = [(e, r["episodes"][i + 1]["regulated"]) for r in rows for i, e in enumerate(r["episodes"][:-1])]
    for good in (True, False):
        nxt = [n for e, n in after if e.get("lqr_on_model_regulates") is good]
        print(f"  episodes after a model on which LQR {'regulates' if good else 'does not regulate'} the plant: "
              f"{sum(nxt)}/{len(nxt)} regulated")
    failed = [r for r in rows if not r["regulated"]]
    for key in [k for k in (failed[0] if failed else {}) if "/" in k and not k.startswith("bases/")]:
        errs = np.array([r[key] for r in failed])
        print(f"  failed runs' data, {key:26s} median A error {np.median(errs[:, 0]):.3f}, B error "
              f"{np.median(errs[:, 1]):.3f}; LQR on the refit regulates {int(errs[:, 2].sum())}/{len(errs)}")
    for key in [k for k in (failed[0] if failed else {}) if k.startswith("bases/")]:
        errs = np.array([r[key] for r in failed])
        print(f"  exact ẋ, {key:26s} median A error {np.median(errs[:, 0]):.3f}, B error {np.median(errs[:, 1]):.3f}; "
              f"LQR regulates on its (A, B) {int(errs[:, 2].sum())}, its A and the true B {int(errs[:, 3].sum())}, "
              f"the true A and its B {int(errs[:, 4].sum())} of {len(errs)}")


if __name__ == "__main__":
    main()
