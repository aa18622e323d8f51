"""Offline diagnostic: is a double-pendulum model's error from the data or from the plant's nonlinearity?

    PYTHONPATH=. python examples/double_pendulum_oracle.py 129 --episodes 10

Runs the learning loop of ``double_pendulum_tune.py`` (the system's SETTINGS,
±0.1 rad) and, after each episode, refits the database's own rows four ways. It
prints the relative error of the identified A against the true linearisation A0:

* ``ctrl``: the controller's model;
* ``oracle``: the same rows with ẋ replaced by A0·x + B0·u, the true linearisation
  (fitted with the ridge, and by plain least squares): what the data could give if
  the plant were linear;
* ``data LS``: the measured ẋ by plain least squares;
* ``resid``: ‖ẋ − (A0·x + B0·u)‖ / ‖ẋ‖, the plant's nonlinearity on these rows.

The true model is used only here, offline; it never reaches the controller.
Seeds 100+ are tuning seeds; do not tune on 0–19.
"""
import argparse

import numpy as np
from threadpoolctl import threadpool_limits

from solcasadi.identify import stlsq
from solcasadi.runner import _simulate, trajectory_summary
from solcasadi.systems import double_pendulum as dp

ap = argparse.ArgumentParser()
ap.add_argument("seeds", type=int, nargs="+")
ap.add_argument("--episodes", type=int, default=10)
a = ap.parse_args()

S = dp.SETTINGS
sysm = dp.system(0.1, S)
pr = sysm.problem()
A0, B0 = dp.linearization()
li = list(pr.linear_indices)
one = pr.bases.names.index("1")
cu = pr.p + one                                   # the column 1·u
cols = np.zeros(2 * pr.p, bool)
cols[li] = True
cols[cu] = True                                   # the linear model the controller fits


def rel_a(Xi):
    return np.linalg.norm(Xi[:, li] - A0) / np.linalg.norm(A0)


with threadpool_limits(limits=1):
    for seed in a.seeds:
        x0 = sysm.sample_x0(seed)
        ctrl = sysm.controller(seed, S.with_(seed=seed))
        for ep in range(1, a.episodes + 1):
            if ep > 1:
                ctrl.reset_episode(reset_P=sysm.reset_P)
            tr = _simulate(sysm, ctrl, x0, sysm.duration, S.h, False, False, "")
            T, Y = ctrl.identifier.db.rows()       # rows stored times √(row weight)
            sw = T[:, one]                         # the constant basis carries √w itself
            X, U = T[:, li] / sw[:, None], T[:, cu] / sw
            Yo = (X @ A0.T + np.outer(U, B0[:, 0])) * sw[:, None]
            G = T.T @ T
            fit = lambda Yt, ridge: stlsq(G, T.T @ Yt, S.threshold, ridge, columns=cols)  # noqa: E731
            reg = trajectory_summary(sysm, tr)["regulated"]
            print(f"seed {seed} episode {ep}: {len(T)} rows, {tr.t[-1]:.2f} s, A error: ctrl {rel_a(ctrl.Xi):.2f}, "
                  f"oracle {rel_a(fit(Yo, S.ridge)):.3f} (ridge) {rel_a(fit(Yo, 0.0)):.4f} (LS), "
                  f"data LS {rel_a(fit(Y, 0.0)):.2f}; resid {np.linalg.norm(Y - Yo) / np.linalg.norm(Y):.3f}"
                  + ("  regulated" if reg else ""), flush=True)
            if reg:
                break
