"""Offline diagnostic: is a double-pendulum model's error from the data or from the plant's nonlinearity?

    PYTHONPATH=. python tools/tuning/double_pendulum_oracle.py 129 --episodes 10
    PYTHONPATH=. python tools/tuning/double_pendulum_oracle.py 116 129 --set model_class=linear

Runs the learning loop of ``double_pendulum_tune.py`` (the system's SETTINGS,
±0.1 rad) and, after each episode, refits the database's own rows four ways. It
prints the relative error of the identified A against the true linearisation A0:

* ``ctrl``: the controller's model;
* ``oracle``: the same rows with ẋ replaced by A0·x + B0·u, the true linearisation
  (fitted with the ridge, and by plain least squares): what the data could give if
  the plant were linear;
* ``data LS``: the measured ẋ by plain least squares, on the linear and on the odd columns;
* ``resid``: ‖ẋ − (A0·x + B0·u)‖ / ‖ẋ‖, the plant's nonlinearity on these rows;
* ``explained``: the fraction of that residual's ‖·‖² which least squares on the
  linear columns {x, u}, resp. on the odd columns {x, u, x_i²·u} (``model_class``
  'linear' and 'odd'), absorbs: what a model of that class mistakes the
  nonlinearity for (linear), or can represent of it (odd).

``--set key=value`` runs the loop with ``SETTINGS.with_(...)`` (the linear-model
diagnosis of commit a067ad6 ran ``model_class=linear``).

The true model is used only here, offline; it never reaches the controller.
Seeds 100+ are tuning seeds; do not tune on 0–19.
"""
import argparse

import numpy as np
from threadpoolctl import threadpool_limits

from double_pendulum_sweep import parse_set   # this folder is sys.path[0]
from solcasadi.controller import model_class_columns
from solcasadi.identify import stlsq
from solcasadi.runs import run_closed_loop, trajectory_summary
from solcasadi.systems import double_pendulum as dp

ap = argparse.ArgumentParser()
ap.add_argument("seeds", type=int, nargs="+")
ap.add_argument("--episodes", type=int, default=10)
ap.add_argument("--set", nargs="*", default=[], metavar="KEY=VALUE")
a = ap.parse_args()

S = dp.SETTINGS.with_(**{"decay_samples": 0, **parse_set(a.set)})   # the FIFO: its rows are read below
sysm = dp.system(0.1, S)
pr = sysm.problem()
A0, B0 = dp.linearization()
li = list(pr.linear_indices)
one = pr.bases.names.index("1")
cu = pr.p + one                                   # the column 1·u
cols = model_class_columns(pr, S.with_(model_class="linear"))   # the linear model {x, u}
odd = model_class_columns(pr, S.with_(model_class="odd"))      # {x, u, x_i²·u}


def explained(T, R, mask):
    """Fraction of ‖R‖² that least squares on the columns ``mask`` of T absorbs."""
    coef, *_ = np.linalg.lstsq(T[:, mask], R, rcond=None)
    return 1.0 - np.linalg.norm(R - T[:, mask] @ coef) ** 2 / np.linalg.norm(R) ** 2


def rel_a(Xi):
    return np.linalg.norm(Xi[:, li] - A0) / np.linalg.norm(A0)


with threadpool_limits(limits=1):
    for seed in a.seeds:
        x0 = sysm.sample_x0(seed)
        ctrl = sysm.controller(seed, S.with_(seed=seed))
        for ep in range(1, a.episodes + 1):
            if ep > 1:
                ctrl.reset_episode(reset_P=sysm.reset_P)
            tr = run_closed_loop(sysm, ctrl, x0)
            T, Y = ctrl.identifier.db.rows()       # rows stored times √(row weight)
            sw = T[:, one]                         # the constant basis carries √w itself
            X, U = T[:, li] / sw[:, None], T[:, cu] / sw
            Yo = (X @ A0.T + np.outer(U, B0[:, 0])) * sw[:, None]
            G = T.T @ T
            fit = lambda Yt, ridge, c=cols: stlsq(G, T.T @ Yt, S.threshold, ridge, columns=c)  # noqa: E731
            reg = trajectory_summary(sysm, tr)["regulated"]
            print(f"seed {seed} episode {ep}: {len(T)} rows, {tr.t[-1]:.2f} s, A error: ctrl {rel_a(ctrl.Xi):.2f}, "
                  f"oracle {rel_a(fit(Yo, S.ridge)):.3f} (ridge) {rel_a(fit(Yo, 0.0)):.4f} (LS), "
                  f"data LS {rel_a(fit(Y, 0.0)):.2f} (linear) {rel_a(fit(Y, 0.0, odd)):.2f} (odd); resid {np.linalg.norm(Y - Yo) / np.linalg.norm(Y):.3f}, "
                  f"explained: linear {explained(T, Y - Yo, cols):.2f}, odd {explained(T, Y - Yo, odd):.2f}"
                  + ("  regulated" if reg else ""), flush=True)
            if reg:
                break
