"""Worst and median Python step of the n-state chain, each step the fastest of 3 runs of the
deterministic closed loop.  usage: PYTHONPATH=. python lab/tools/worst_step_replay.py N STEPS [CHECKOUT]"""
import sys, time, numpy as np
sys.path.insert(0, sys.argv[3] if len(sys.argv) > 3 else ".")
from benchmarks.scale import chain
from solcasadi import SOLController
n = int(sys.argv[1]); N = int(sys.argv[2]); R = 3
sy = chain(n); pr, st, plant = sy.problem(), sy.settings, sy.plant()
allT = []
for r in range(R):
    ctrl = SOLController(pr, st, native=True)
    xs = np.array(sy.sample_x0(0), float); T=[]
    for i in range(N):
        t0 = time.perf_counter(); u = ctrl.step(xs); T.append(time.perf_counter() - t0)
        xs = np.asarray(plant.step(xs, u, i * st.h, st.h)[0]).ravel()
    allT.append(T)
T = np.min(np.array(allT), axis=0)*1e6; o = np.argsort(T)[::-1][:8]
print(sys.argv[3:] , "median", round(np.median(T)), "worst", round(T.max()), "ratio", round(T.max()/np.median(T),2), "worst steps", [(int(k), round(T[k])) for k in o])
