/* main.c: closed loop of the generated SOL controller 'cartpole' against the generated plant.
 * The plant is RK4 over each sample period h with u held (zero-order hold), as
 * solcasadi.simulate.simulate.  Prints t, x, u, J as CSV (the last row has no u).
 *
 *   ./cartpole_example [-q] [duration [x0_1 ... x0_n]]
 *   -q: no CSV; a one-line summary on stderr (no stdio buffer: the run allocates no heap).
 */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <math.h>

#include "cartpole_sol.h"
#include "cartpole_plant.h"

#define NX CARTPOLE_NX
#define NU CARTPOLE_NU

static const double X0_DEFAULT[NX] = {
  3.1963773285183747, 0.0, 0.0, 0.0};
static const double DURATION_DEFAULT = 30.0;
static const double H = 0.005;
static const double D_LOW[NX] = {
  -9.42477796076938, -30.0, -10.0, -30.0};
static const double D_HIGH[NX] = {
  9.42477796076938, 30.0, 10.0, 30.0};

static void plant_step(const cartpole_real* x, const cartpole_real* u, cartpole_real t, cartpole_real h, cartpole_real* xn, cartpole_real* dJ) {
  const cartpole_real* arg[4];
  cartpole_real* res[2];
  casadi_int iw[1];
  cartpole_real w[33];
  arg[0] = x; arg[1] = u; arg[2] = &t; arg[3] = &h;
  res[0] = xn; res[1] = dJ;
  cartpole_plant_rk4(arg, res, iw, w, 0);
}

int main(int argc, char** argv) {
  cartpole_sol_state ctrl;
  cartpole_real x[NX], xn[NX], u[NU], dJ, J = 0;
  double duration = DURATION_DEFAULT;
  int quiet = 0, a = 1, i, rc;
  long k, N, k_end;
  const char* stop = "timeout";
  if (a < argc && strcmp(argv[a], "-q") == 0) { quiet = 1; ++a; }
  if (a < argc) duration = strtod(argv[a++], 0);
  for (i = 0; i < NX; ++i) x[i] = (cartpole_real)(a < argc ? strtod(argv[a++], 0) : X0_DEFAULT[i]);
  N = (long)floor(duration / H + 0.5);
  k_end = N;
  cartpole_sol_init(&ctrl);
  if (!quiet) {
    printf("t");
    for (i = 0; i < NX; ++i) printf(",x%d", i + 1);
    for (i = 0; i < NU; ++i) printf(",u%d", i + 1);
    printf(",J\n");
  }
  for (k = 0; k < N; ++k) {
    cartpole_real t = (cartpole_real)((double)k * H);
    rc = cartpole_sol_step(&ctrl, x, u);
    if (rc != CARTPOLE_SOL_OK) { fprintf(stderr, "sol_step failed with %d at k=%ld\n", rc, k); return 1; }
    if (!quiet) {
      printf("%.17g", (double)t);
      for (i = 0; i < NX; ++i) printf(",%.17g", (double)x[i]);
      for (i = 0; i < NU; ++i) printf(",%.17g", (double)u[i]);
      printf(",%.17g\n", (double)J);
    }
    plant_step(x, u, t, (cartpole_real)H, xn, &dJ);
    J += dJ;
    memcpy(x, xn, sizeof(x));
    for (i = 0; i < NX; ++i) if (!isfinite(x[i])) stop = "diverged";
    if (strcmp(stop, "timeout") == 0)
      for (i = 0; i < NX; ++i) if (x[i] < D_LOW[i] || x[i] > D_HIGH[i]) stop = "domain";
    if (strcmp(stop, "timeout") != 0) { k_end = k + 1; break; }
  }
  if (!quiet) {
    printf("%.17g", (double)k_end * H);
    for (i = 0; i < NX; ++i) printf(",%.17g", (double)x[i]);
    for (i = 0; i < NU; ++i) printf(",");
    printf(",%.17g\n", (double)J);
  } else {
    fprintf(stderr, "stop=%s samples=%ld J=%.17g x=", stop, k_end, (double)J);
    for (i = 0; i < NX; ++i) fprintf(stderr, "%s%.17g", i ? "," : "", (double)x[i]);
    fprintf(stderr, " fits=%ld db=%d admitted=%ld rejected_samples=%ld control_updates=%ld stiff_updates=%ld stiff_retries=%ld p_resets=%ld"
            " nonfinite_u=%ld warm_starts=%ld\n",
            ctrl.fits, ctrl.db_size, ctrl.db_total_added, ctrl.rejected_samples, ctrl.control_updates, ctrl.stiff_updates, ctrl.stiff_retries,
            ctrl.p_resets,
            ctrl.nonfinite_u, ctrl.warm_starts);
  }
  return 0;
}
