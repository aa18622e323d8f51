"""Why SOL's law on the true model (odd class, learning off) holds fewer ±0.3 rad starts than on its linearisation.
argv: first_seed count variant...   variants: ship, lin, speed30, speed100, wide, warm20"""
import dataclasses, os, sys, warnings
import numpy as np
warnings.simplefilter("ignore")
from solcasadi.simulate import simulate
from solcasadi.runs import trajectory_summary
from solcasadi.prior import project_prior, prior_box
from solcasadi.controller import model_class_columns
sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", ".."))
from benchmarks.prior_ceiling import case_system, linearised  # noqa: E402  (the repository root's benchmarks/)

first, count, variants = int(sys.argv[1]), int(sys.argv[2]), sys.argv[3:]
s = case_system("double_pendulum", 0.3)
truth = s.dynamics
tlin = linearised(s)
pr = s.problem()
lo, hi = prior_box(s)
print("box", np.round(lo, 2), np.round(hi, 2))
wide = project_prior(pr, truth, *prior_box(s, widen=0.6), model_class_columns(pr, s.settings))
tally = {}
for seed in range(first, first + count):
    x0 = s.sample_x0(seed)
    out = {}
    for v in variants:
        st, model = s.settings, truth
        if v == "lin": model = tlin
        if v.startswith("speed"): st = st.with_(**{"p_update.speed": float(v[5:])})
        if v.startswith("warm"): st = st.with_(**{"p_update.warm_time": float(v[4:])})
        if v == "noexp": st = st.with_(**{"exploration.amplitude": 0.0})
        if v == "wide":
            from solcasadi.controller import SOLController
            from solcasadi.fastcall import native_available
            ctrl = SOLController(pr, st.with_(seed=seed), native=native_available(), prior=wide)
        else:
            ctrl = dataclasses.replace(s, prior=model).controller(seed, settings=st)
        ctrl.learning = False
        tr = simulate(s.plant(), ctrl, x0, s.duration, h=s.settings.h, domain=s.domain)
        sm = trajectory_summary(s, tr)
        out[v] = (int(sm["regulated"]), round(float(np.abs(tr.x[:, 1:3]).max()), 2), round(float(np.abs(tr.u).max())))
    for k, v in out.items():
        tally[k] = tally.get(k, 0) + v[0]
    print(seed, np.round(x0[1:3], 2), out, flush=True)
print("TOTAL", count, tally)
