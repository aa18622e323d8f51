"""Offline diagnostic: how the double pendulum's P-ODE and law do with a model given, not learnt.

    PYTHONPATH=. python tools/tuning/double_pendulum_frozen_model.py --range 0.3 --seeds 20
    PYTHONPATH=. python tools/tuning/double_pendulum_frozen_model.py --range 0.3 --fit-box 0.3 --class linear --weighted

Per seed, one episode of 20 s from the system's x₀ with learning off (``learning = False``):
the model is frozen from the start, P starts at P₀ = 0 and gets the system's warm start
(``p_warm_time``, or ``--warm-time``) before the first input, then follows the P-ODE as usual.
The model is either

* ``--fit-box 0`` (default): the true linearisation (A0, B0 of
  :func:`solcasadi.systems.double_pendulum.linearization`) on the linear columns;
* ``--fit-box B``: the controller's own fit, in its model class (``--class``, default the
  system's 'odd'), of 1500 samples of the true ẋ drawn uniformly with |θ| ≤ B, |θ̇| ≤ 3B,
  |q| ≤ 1, |q̇| ≤ 1, |u| ≤ 300 (``--weighted``: with the controller's row weights).

It separates what the control design does with a model from what the data give: the true
model is used only here and never reaches a learning controller.  Prints one line per seed
and ``FROZEN ... k/N``.
"""
import argparse

import casadi as ca
import numpy as np
from threadpoolctl import threadpool_limits

from solcasadi.runs import run_closed_loop, trajectory_summary
from solcasadi.systems import double_pendulum as dp

ap = argparse.ArgumentParser()
ap.add_argument("--range", type=float, default=0.3, help="initial angles in ±RANGE rad")
ap.add_argument("--seeds", type=int, default=20)
ap.add_argument("--first-seed", type=int, default=0)
ap.add_argument("--fit-box", type=float, default=0.0, help="0: the true linearisation; B: fit on a box of ±B rad")
ap.add_argument("--class", dest="model_class", choices=("odd", "linear"), default="odd")
ap.add_argument("--weighted", action="store_true", help="the fit uses the controller's row weights")
ap.add_argument("--warm-time", type=float, default=None, help="p_warm_time (default: the system's)")
a = ap.parse_args()

S = dp.SETTINGS.with_(model_class=a.model_class)
if a.warm_time is not None:
    S = S.with_(p_warm_time=a.warm_time)
sysm = dp.system(a.range, S)
pr = sysm.problem()
x, u = ca.SX.sym("x", 6), ca.SX.sym("u", 1)
f = ca.Function("f", [x, u], [dp.dynamics(x, u)])
A0, B0 = dp.linearization()
lin = list(pr.linear_indices)
gain = pr.p + pr.bases.names.index("1")            # the column of 1·u
rng = np.random.default_rng(0)
N, b = 1500, a.fit_box
X = np.column_stack([rng.uniform(-1, 1, N), rng.uniform(-b, b, (N, 2)), rng.uniform(-1, 1, N),
                     rng.uniform(-3 * b, 3 * b, (N, 2))])
U = rng.uniform(-300, 300, (N, 1))

ok = 0
with threadpool_limits(limits=1):
    for seed in range(a.first_seed, a.first_seed + a.seeds):
        c = sysm.controller(seed, S.with_(seed=seed))
        if b > 0:
            for xi, ui in zip(X, U):
                w = c._row_weight(xi) if a.weighted else 1.0
                c.identifier.observe(np.asarray(pr.theta(xi, ui)).ravel(), np.asarray(f(xi, ui)).ravel(), w,
                                     record=np.r_[xi, ui])
            assert c.identifier.fit()
        else:
            Xi = np.zeros_like(c.identifier.Xi)
            Xi[:, lin], Xi[:, gain] = A0, B0[:, 0]
            c.identifier.Xi[:] = Xi
        err = np.linalg.norm(c.identifier.Xi[:, lin] - A0) / np.linalg.norm(A0)
        c.learning = False
        c._warm_pending = S.p_warm_time > 0
        sm = trajectory_summary(sysm, run_closed_loop(sysm, c, sysm.sample_x0(seed), 20.0))
        ok += sm["regulated"]
        print(seed, "REG" if sm["regulated"] else "---", f"{sm['duration']:.2f} s", f"A error {err:.3f}", flush=True)
print(f"FROZEN range={a.range} fit_box={b} class={a.model_class} weighted={a.weighted} "
      f"warm={S.p_warm_time}: {ok}/{a.seeds}")
