"""The law's linear gain at x = 0 and along a failing start: SOL on the truth's odd projection vs its linearisation vs LQR."""
import dataclasses, os, sys, warnings
import numpy as np
warnings.simplefilter("ignore")
from solcasadi.simulate import simulate
sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", ".."))
from benchmarks.prior_ceiling import case_system, linearised  # noqa: E402  (the repository root's benchmarks/)
seed = int(sys.argv[1])
s = case_system("double_pendulum", 0.3)
truth = s.dynamics
tlin = linearised(s)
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
