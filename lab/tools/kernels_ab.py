"""A/B of two kernels.c.in templates in one process: both rendered (prefixes a_ and b_), linked in one
harness that alternates batches of P updates; fastest and median batch of each, and a bit check.
usage: NEWFILE=PATH/kernels.c.in PYTHONPATH=. python lab/tools/kernels_ab.py NAME... (the size names of case())
(EXTRA=-ffp-contract=off for a bit check of the summation order; the largest P difference goes to stderr)"""
import os, sys, subprocess, tempfile, numpy as np
sys.path.insert(0, ".")
from solcasadi.systems import get_system
from benchmarks.scale import chain
from solcasadi.codegen import MAKEFILE_CFLAGS, render
import solcasadi.codegen.renderer as R
from solcasadi.codegen.kernels import p_update_flops
flags = MAKEFILE_CFLAGS.split() + ["-march=native"] + os.environ.get("EXTRA", "").split()
real = R.template_text.__wrapped__
MAIN = r'''
#define _POSIX_C_SOURCE 199309L
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include <math.h>
#include "a_sol.h"
#include "b_sol.h"
static double now(void) { struct timespec t; clock_gettime(CLOCK_MONOTONIC, &t); return t.tv_sec + 1e-9 * t.tv_nsec; }
static int cmp(const void* x, const void* y) { double p = *(const double*)x, q = *(const double*)y; return (p > q) - (p < q); }
static a_pu_work wa; static b_pu_work wb;
static double P[A_NP * A_NP], Xi[A_NX * A_NK], Pa[A_NP * A_NP], Pb[A_NP * A_NP], ta[301], tb[301];
int main(int argc, char** argv) {
  double x[A_NX], ua[A_NU], ub[A_NU], Va, Vb, ra, rb, dt;
  long nsub = atol(argv[2]), reps = atol(argv[3]), r, k, diff = 0;
  FILE* f = fopen(argv[1], "rb");
  (void)argc;
  if (!f || fread(x, sizeof x, 1, f) != 1 || fread(P, sizeof P, 1, f) != 1 || fread(Xi, sizeof Xi, 1, f) != 1 || fread(&dt, sizeof dt, 1, f) != 1) return 2;
  a_pu_update(&wa, x, P, Xi, dt, nsub, Pa, ua, &Va, &ra);
  b_pu_update(&wb, x, P, Xi, dt, nsub, Pb, ub, &Vb, &rb);
  diff = memcmp(Pa, Pb, sizeof Pa) != 0 || memcmp(ua, ub, sizeof ua) != 0 || Va != Vb || ra != rb;
  { double mx = 0; for (k = 0; k < A_NP * A_NP; ++k) if (fabs(Pa[k] - Pb[k]) > mx) mx = fabs(Pa[k] - Pb[k]);
    fprintf(stderr, "P maxdiff %g u %d V %d rho %d %.17g %.17g\n", mx, memcmp(ua, ub, sizeof ua) != 0, Va != Vb, ra != rb, ra, rb); }
  for (r = 0; r < 301; ++r) {
    double t0 = now();
    for (k = 0; k < reps; ++k) a_pu_update(&wa, x, P, Xi, dt, nsub, Pa, ua, &Va, &ra);
    ta[r] = (now() - t0) / reps;
    t0 = now();
    for (k = 0; k < reps; ++k) b_pu_update(&wb, x, P, Xi, dt, nsub, Pb, ub, &Vb, &rb);
    tb[r] = (now() - t0) / reps;
  }
  qsort(ta, 301, sizeof(double), cmp); qsort(tb, 301, sizeof(double), cmp);
  printf("%.9g %.9g %.9g %.9g %ld\n", ta[0], ta[150], tb[0], tb[150], diff);
  return 0;
}
'''


def case(name):
    """(system, problem, settings, plant) of a size name: an even number, the chain; lin or kD, a
    two-state problem with bases 1, x (and x^2 .. x^D) on the pendulum's settings; else a benchmark."""
    from solcasadi import bases as B, SOLProblem
    if name == "lin" or (name.startswith("k") and name[1:].isdigit()):
        b = B.constant(2) + B.linear(2)
        for dd in range(2, (int(name[1:]) if name != "lin" else 1) + 1):
            b = b + B.power(2, dd)
        sy = get_system("pendulum")
        return sy, SOLProblem(b, 1, np.eye(2), 1.0, 0.1), sy.settings, sy.plant()
    sy = chain(int(name)) if name.isdigit() else get_system(name)
    return sy, sy.problem(), sy.settings, sy.plant()


def compare(name, setup):
    """Render the case twice (prefixes a_ and b_, ``setup(prefix)`` before each render), link both
    in one harness, and print the fastest and median batch of each and whether the outputs agree."""
    sy, pr, st, plant = case(name)
    x0 = sy.sample_x0(0)
    d = tempfile.mkdtemp()
    for pre in ("a", "b"):
        setup(pre)
        try:
            files = render(pr, st, prefix=pre, plant=plant, x0=x0, duration=sy.duration, domain=sy.domain)
        finally:
            R.template_text = real
        for k, v in files.items():
            if k.startswith(pre + "_") and (k.endswith(".c") or k.endswith(".h")) and "main" not in k and "plant" not in k:
                open(os.path.join(d, k), "w").write(v)
    open(os.path.join(d, "ab.c"), "w").write(MAIN)
    srcs = [f for f in os.listdir(d) if f.endswith(".c") and f != "ab.c"]
    subprocess.run(["gcc", *flags, "-o", "ab", "ab.c", *srcs, "-lm"], cwd=d, check=True)
    rng = np.random.default_rng(0)
    A = rng.normal(size=(pr.p, pr.p)) / np.sqrt(pr.p); P = np.asfortranarray(A + A.T)
    Xi = np.asfortranarray(rng.normal(size=(pr.n, pr.K)) * 0.3)
    dt, nsub = st.control_every * st.h * getattr(st.p_update, "speed", 1.0), getattr(st.p_update, "substeps", 2)
    open(os.path.join(d, "in.bin"), "wb").write(np.asarray(x0, float).tobytes() + P.tobytes(order="F") + Xi.tobytes(order="F") + np.float64(dt).tobytes())
    fl = p_update_flops(pr, nsub); reps = max(1, int(1e-3 / (fl / 4e9)))
    o = subprocess.run(["./ab", "in.bin", str(nsub), str(reps)], cwd=d, check=True, stdout=subprocess.PIPE, text=True).stdout.split()
    a0, am, b0, bm, diff = float(o[0]), float(o[1]), float(o[2]), float(o[3]), int(o[4])
    print(f"n={name} p={pr.p}: a {a0*1e6:.1f}us (median {am*1e6:.1f}) {fl/a0/1e9:.2f}GF/s | b {b0*1e6:.1f}us (median {bm*1e6:.1f}) {fl/b0/1e9:.2f}GF/s | b/a fastest {b0/a0:.3f} median {bm/am:.3f} | outputs {'differ' if diff else 'bit-identical'}", flush=True)


if __name__ == "__main__":
    new = open(os.environ["NEWFILE"]).read()

    def candidate(pre):
        if pre == "b":
            R.template_text = lambda nm: new if nm == "kernels.c.in" else real(nm)

    for n in sys.argv[1:]:
        compare(n, candidate)
