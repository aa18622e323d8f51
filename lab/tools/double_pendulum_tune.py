"""Tuning harness for the double pendulum: per seed, the episode durations and (``--diag``) the model's quality.

    PYTHONPATH=. python tools/tuning/double_pendulum_tune.py --seeds $(seq 100 111) --diag \
        --set weight_sigma=0.3 weight_metric=euclid explore_episodes=False

Runs the same loop as ``solcasadi.runs.run_learning`` (same controller, same
episodes) with ``SETTINGS.with_(**--set)``.  ``--diag`` prints, after each
episode, the relative error of the identified A against the true linearisation
and the largest real part of eig(A − B·K_model), K_model the LQR gain designed on
the identified (A, B): a diagnostic computed offline from the true model, which
never reaches the controller.  ``--dom`` narrows the angle limit of D.
``--invariant-states I ...`` replaces the system's invariant states (no index: none, the
model class before the cart position was declared invariant); ``--keep-P`` lets later
episodes keep P; ``--extra-bases`` adds odd cubic bases to Φ (a probe, slow).
Tune only on seeds that are not reported (100+).
"""
import time, argparse
import numpy as np
from threadpoolctl import threadpool_limits
from solcasadi.systems import double_pendulum as dp
from solcasadi.runs import run_closed_loop, trajectory_summary
from solcasadi.lqr import lqr_gain
from double_pendulum_sweep import parse_set   # the same --set parsing (this folder is sys.path[0])

ap = argparse.ArgumentParser()
ap.add_argument("--seeds", type=int, nargs="+", default=list(range(100, 106)))
ap.add_argument("--range", type=float, default=0.1)
ap.add_argument("--episodes", type=int, default=10)
ap.add_argument("--duration", type=float, default=20.0)
ap.add_argument("--set", nargs="*", default=[])
ap.add_argument("--dom", type=float, default=None)
ap.add_argument("--tag", default="")
ap.add_argument("--diag", action="store_true")
ap.add_argument("--keep-P", action="store_true", help="later episodes keep P (reset_P=False)")
ap.add_argument("--extra-bases", choices=["none", "angle3", "centripetal", "both"], default="none",
                help="odd cubic bases added to Φ: θ-cubics, θ_i·θ̇_j² or both")
ap.add_argument("--invariant-states", type=int, nargs="*", default=None,
                help="states the model class treats as not acting on the dynamics (default: the system's; none: empty)")
a = ap.parse_args()
if a.extra_bases != "none":
    from solcasadi import bases as B
    _plain = dp.make_bases

    def _extended():
        x = B.state(6)
        t1, t2, w1, w2 = x[1], x[2], x[4], x[5]
        ex, nm = [], []
        if a.extra_bases in ("angle3", "both"):
            ex += [t1 ** 3, t1 ** 2 * t2, t1 * t2 ** 2, t2 ** 3]; nm += ["x2^3", "x2^2 x3", "x2 x3^2", "x3^3"]
        if a.extra_bases in ("centripetal", "both"):
            ex += [t1 * w1 ** 2, t1 * w2 ** 2, t2 * w1 ** 2, t2 * w2 ** 2]; nm += ["x2 x5^2", "x2 x6^2", "x3 x5^2", "x3 x6^2"]
        return _plain() + B.custom(ex, nm, x=x)
    dp.make_bases = _extended
changes = parse_set(a.set)
S = dp.SETTINGS.with_(**changes)
sysm = dp.system(a.range, S)
if a.invariant_states is not None:
    sysm.invariant_states = tuple(a.invariant_states)
if a.dom is not None:
    sysm.domain_low = sysm.domain_low.copy(); sysm.domain_high = sysm.domain_high.copy()
    sysm.domain_low[1:3] = -a.dom; sysm.domain_high[1:3] = a.dom
A0, B0 = dp.linearization()
pr = sysm.problem()
li = list(pr.linear_indices); cu = pr.p + pr.bases.names.index("1")

def diag(ctrl):
    Xi = ctrl.Xi
    A = Xi[:, li]; Bm = Xi[:, [cu]]
    ea = np.linalg.norm(A - A0) / np.linalg.norm(A0)
    try:
        K = lqr_gain(A, Bm, sysm.Q, np.diag(sysm.R), sysm.gamma)
        st = np.linalg.eigvals(A0 - B0 @ K).real.max()
    except Exception:
        st = np.nan
    return ea, st

ok = 0; t0 = time.time(); rows = []
with threadpool_limits(limits=1):
    for seed in a.seeds:
        x0 = sysm.sample_x0(seed)
        s = S.with_(seed=seed)
        ctrl = sysm.controller(seed, s)
        durs = []; dg = []
        for ep in range(1, a.episodes + 1):
            if ep > 1:
                ctrl.reset_episode(reset_P=sysm.reset_P and not a.keep_P)
            tr = run_closed_loop(sysm, ctrl, x0, a.duration)
            sm = trajectory_summary(sysm, tr)
            durs.append(round(sm["duration"], 2))
            if a.diag:
                dg.append("%.2f/%+.2f" % diag(ctrl))
            if sm["regulated"]:
                break
        ok += sm["regulated"]
        rows.append(dict(seed=seed, reg=sm["regulated"], ep=ep, cost=sm["cost"], durs=durs))
        print(seed, "REG" if sm["regulated"] else "---", ep, "%.1f" % sm["cost"], durs, " ".join(dg), flush=True)
print(f"RESULT {a.tag} {changes} keep_P={a.keep_P} invariant_states={sysm.invariant_states} bases={a.extra_bases} dom={a.dom} range={a.range}: {ok}/{len(a.seeds)}  ({time.time()-t0:.0f}s)", flush=True)
