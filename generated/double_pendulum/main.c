/* main.c: closed loop of the generated SOL controller 'double_pendulum' against the generated plant.
 * The plant is RK4 over each sample period h with u held (zero-order hold), as
 * solcasadi.simulate.simulate.  Prints t, x, u, J as CSV (the last row has no u).
 *
 *   ./double_pendulum_example [-q] [duration [x0_1 ... x0_n]]
 *   -q: no CSV; a one-line summary on stderr (no stdio buffer: the run allocates no heap).
 */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <math.h>

#include "double_pendulum_sol.h"
#include "double_pendulum_plant.h"

#define NX DOUBLE_PENDULUM_NX
#define NU DOUBLE_PENDULUM_NU

static const double X0_DEFAULT[NX] = {
  0.0, -0.04604265724722594, -0.09180529521276107, 0.0,
  0.0, 0.0};
static const double DURATION_DEFAULT = 20.0;
static const double H = 0.001;
static const double D_LOW[NX] = {
  -5.0, -0.6, -0.6, -10.0,
  -10.0, -10.0};
static const double D_HIGH[NX] = {
  5.0, 0.6, 0.6, 10.0,
  10.0, 10.0};

static void plant_step(const double_pendulum_real* x, const double_pendulum_real* u, double_pendulum_real t, double_pendulum_real h, double_pendulum_real* xn, double_pendulum_real* dJ) {
  const double_pendulum_real* arg[4];
  double_pendulum_real* res[2];
  casadi_int iw[1];
  double_pendulum_real w[61];
  arg[0] = x; arg[1] = u; arg[2] = &t; arg[3] = &h;
  res[0] = xn; res[1] = dJ;
  double_pendulum_plant_rk4(arg, res, iw, w, 0);
}

int main(int argc, char** argv) {
  double_pendulum_sol_state ctrl;
  double_pendulum_real x[NX], xn[NX], u[NU], dJ, J = 0;
  double duration = DURATION_DEFAULT;
  int quiet = 0, a = 1, i, rc;
  long k, N, k_end;
  const char* stop = "timeout";
  if (a < argc && strcmp(argv[a], "-q") == 0) { quiet = 1; ++a; }
  if (a < argc) duration = strtod(argv[a++], 0);
  for (i = 0; i < NX; ++i) x[i] = (double_pendulum_real)(a < argc ? strtod(argv[a++], 0) : X0_DEFAULT[i]);
  N = (long)floor(duration / H + 0.5);
  k_end = N;
  double_pendulum_sol_init(&ctrl);
  if (!quiet) {
    printf("t");
    for (i = 0; i < NX; ++i) printf(",x%d", i + 1);
    for (i = 0; i < NU; ++i) printf(",u%d", i + 1);
    printf(",J\n");
  }
  for (k = 0; k < N; ++k) {
    double_pendulum_real t = (double_pendulum_real)((double)k * H);
    rc = double_pendulum_sol_step(&ctrl, x, u);
    if (rc != DOUBLE_PENDULUM_SOL_OK) { fprintf(stderr, "sol_step failed with %d at k=%ld\n", rc, k); return 1; }
    if (!quiet) {
      printf("%.17g", (double)t);
      for (i = 0; i < NX; ++i) printf(",%.17g", (double)x[i]);
      for (i = 0; i < NU; ++i) printf(",%.17g", (double)u[i]);
      printf(",%.17g\n", (double)J);
    }
    plant_step(x, u, t, (double_pendulum_real)H, xn, &dJ);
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
