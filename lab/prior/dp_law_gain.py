"""The law's linear gain at x = 0 and along a failing start: SOL on the truth's odd projection vs its linearisation vs LQR."""
import dataclasses, sys, warnings
import numpy as np, casadi as ca
warnings.simplefilter("ignore")
from solcasadi.systems import get_system
from solcasadi.simulate import simulate
from solcasadi.lqr import linearize
seed = int(sys.argv[1])
s = get_system("double_pendulum")
s = dataclasses.replace(s, initial_low=np.array([0, -0.3, -0.3, 0, 0, 0.]), initial_high=np.array([0, 0.3, 0.3, 0, 0, 0.]))
xs, us = ca.SX.sym("x", 6), ca.SX.sym("u", 1)
truth = lambda x, u: s.dynamics(x, u)
A, B = linearize(ca.Function("p", [xs, us], [truth(xs, us)]), np.zeros(6))
tlin = lambda x, u: ca.mtimes(ca.DM(A), x) + ca.mtimes(ca.DM(B), u)
x0 = s.sample_x0(seed)
lqr = s.lqr()
print("LQR K", np.round(np.asarray(lqr.K).ravel(), 1))
for name, model in (("odd", truth), ("lin", tlin)):
    ctrl = dataclasses.replace(s, prior=model).controller(seed)
    ctrl.learning = False
    tr = simulate(s.plant(), ctrl, x0, s.duration, h=s.settings.h, domain=s.domain)
    # law gain at 0 with the final P: finite differences of the law
    law = lambda x: float(np.asarray(ctrl._law(np.asarray(x, float), ctrl.P, ctrl.Xi)).ravel()[0])
    g = [(law(1e-5 * e) - law(-1e-5 * e)) / 2e-5 for e in np.eye(6)]
    print(name, "stop", tr.stop, "t_end", round(tr.t[-1], 2), "gain@0", np.round(g, 1), "u(0)", round(law(np.zeros(6)), 3))
    for t in (0.2, 0.5, 1.0, 2.0, 4.0, 8.0, 15.0):
        k = min(np.searchsorted(tr.t, t), len(tr.u) - 1)
        print(f"   t={tr.t[k]:5.2f} q={tr.x[k,0]:6.2f} th1={tr.x[k,1]:6.3f} th2={tr.x[k,2]:6.3f} qd={tr.x[k,3]:6.2f} u={tr.u[k,0]:7.1f}")
