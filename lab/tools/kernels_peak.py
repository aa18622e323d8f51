"""% of the 1000^3 single-thread peak of the C P update, current template vs NEWFILE, alternating in one
process (ctypes, scale_pu_batch.c.in), fastest batches.  usage: [NEWFILE=F] PYTHONPATH=. python lab/tools/kernels_peak.py N..."""
import os, sys, subprocess, tempfile, ctypes, numpy as np
sys.path.insert(0, ".")
from benchmarks.scale import chain, dense_peak
from solcasadi.codegen import MAKEFILE_CFLAGS, render
import solcasadi.codegen.renderer as R
from solcasadi.codegen.renderer import fill
from solcasadi.codegen.kernels import p_update_flops
flags = MAKEFILE_CFLAGS.split() + ["-march=native"]
real = R.template_text.__wrapped__
new = os.environ.get("NEWFILE")
variants = [("cur", None)] + ([("new", open(new).read())] if new else [])
rounds = int(os.environ.get("ROUNDS", "5"))
for n in sys.argv[1:]:
    sy = chain(int(n)); pr, st, plant = sy.problem(), sy.settings, sy.plant()
    x0 = np.asarray(sy.sample_x0(0), float)
    rng = np.random.default_rng(0)
    A = rng.normal(size=(pr.p, pr.p)) / np.sqrt(pr.p); P = np.asfortranarray(A + A.T)
    Xi = np.asfortranarray(rng.normal(size=(pr.n, pr.K)) * 0.3)
    dt, nsub = st.control_every * st.h * st.p_update.speed, st.p_update.substeps
    fl = p_update_flops(pr, nsub); reps = max(1, int(2e-3 / (fl / 3e9)))
    fns = {}
    for name, text in variants:
        R.template_text = (lambda nm, _t=text: _t if (nm == "kernels.c.in" and _t is not None) else real(nm))
        files = render(pr, st, prefix="scale", plant=plant, x0=x0, duration=sy.duration, domain=sy.domain)
        R.template_text = real
        d = tempfile.mkdtemp()
        for k, v in files.items(): open(os.path.join(d, k), "w").write(v)
        open(os.path.join(d, "pu_batch.c"), "w").write(fill("scale_pu_batch.c.in", {"P": "scale", "UP": "SCALE"}))
        subprocess.run(["gcc", *flags, "-fPIC", "-shared", "-o", "libpu.so", "pu_batch.c", "scale_kernels.c", "scale_funcs.c", "-lm"], cwd=d, check=True)
        lib = ctypes.CDLL(os.path.join(d, "libpu.so")); b = lib.scale_pu_batch
        b.restype = ctypes.c_double; b.argtypes = [ctypes.c_void_p] * 3 + [ctypes.c_double, ctypes.c_long, ctypes.c_long]
        fns[name] = b
    ptrs = [np.ascontiguousarray(x0).ctypes.data, P.ctypes.data, Xi.ctypes.data]
    best = {k: np.inf for k in fns}; peak = 0
    for _ in range(rounds):
        peak = max(peak, dense_peak(repeat=3))
        for _ in range(31):
            for k, b in fns.items(): best[k] = min(best[k], b(*ptrs, dt, nsub, reps))
    print(f"n={n} p={pr.p} nsub={nsub} peak {peak:.1f} GF/s  " + "  ".join(f"{k}: {best[k]*1e6:.1f} us {fl/best[k]/1e9/peak*100:.1f}%" for k in fns), flush=True)
