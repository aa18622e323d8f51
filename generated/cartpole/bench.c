/* bench.c: time the generated controller 'cartpole' (make bench).
 * 1. full cartpole_sol_step in the closed loop against the plant, each call timed, >= 2e4 samples
 *    (the plant restarts from x0, P from P0, when it leaves D; the database and model stay);
 * 2. the P step + control law (the substeps RK4 steps of P, then u, V and the stiffness bound; or the
 *    sampled-data law's iterations) on the learned x, P, Xi, in 200 batches of up to 100 calls
 *    (about 50 us each): the driver's cartpole_sol_p_update (what sol_step runs), on the learned and on a
 *    dense Xi.
 * Medians, in microseconds.  Timing only: the numbers vary with the machine and its load.
 */
#define _POSIX_C_SOURCE 199309L
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include <math.h>

#include "cartpole_sol.h"
#include "cartpole_plant.h"

#define NX CARTPOLE_NX
#define NU CARTPOLE_NU
#define NSTEP 20000
#define NBATCH 200
#define NREP 100

static const double X0_DEFAULT[NX] = {
  3.1963773285183747, 0.0, 0.0, 0.0};
static const double H = 0.005;
#define HAS_DOMAIN 1
#if HAS_DOMAIN
static const double D_LOW[NX] = {
  -9.42477796076938, -30.0, -10.0, -30.0};
static const double D_HIGH[NX] = {
  9.42477796076938, 30.0, 10.0, 30.0};
#endif
static double now_us(void) {
  struct timespec ts;
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return (double)ts.tv_sec * 1e6 + (double)ts.tv_nsec * 1e-3;
}

static int cmp(const void* a, const void* b) {
  double x = *(const double*)a, y = *(const double*)b;
  return (x > y) - (x < y);
}

static double median(double* v, int n) {
  qsort(v, (size_t)n, sizeof(double), cmp);
  return n % 2 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
}

/* the plant: RK4 over h with u held, and the running cost (solcasadi.simulate.Plant.step) */
static void plant_step(const cartpole_real* x, const cartpole_real* u, cartpole_real t, cartpole_real h, cartpole_real* xn, cartpole_real* dJ) {
  const cartpole_real* arg[4];
  cartpole_real* res[2];
  casadi_int iw[1];
  cartpole_real w[33];
  arg[0] = x; arg[1] = u; arg[2] = &t; arg[3] = &h;
  res[0] = xn; res[1] = dJ;
  cartpole_plant_rk4(arg, res, iw, w, 0);
}
#if CARTPOLE_DERIV_MEASURED

/* the measured derivative under the input held over the last sample (derivative Measured) */
static void plant_xdot(const cartpole_real* x, const cartpole_real* u, cartpole_real* xd) {
  const cartpole_real* arg[1];
  cartpole_real* res[1];
  casadi_int iw[1];
  cartpole_real w[1];
  arg[0] = x; arg[1] = u; res[0] = xd;
  cartpole_plant_f(arg, res, iw, w, 0);
}
#endif

/* the P step sol_step runs, on the state's x - x_ref and model, from P into Pn */
static void p_step(cartpole_sol_state* s, const cartpole_real* P, cartpole_real* Pn, cartpole_real* uu) {
  cartpole_real V, rho;
#if CARTPOLE_PU_SAMPLED
  (void)rho;
  cartpole_sol_p_sampled(s, s->xt, P, 1L, Pn, uu, &V); /* an update's iterations */
#else
  cartpole_sol_p_update(s, s->xt, P, (cartpole_real)0.01, 2, Pn, uu, &V, &rho);
#endif
}

int main(void) {
  static cartpole_sol_state ctrl; /* static here only to keep large states off the stack of the bench */
  cartpole_real x[NX], xn[NX], u[NU], dJ, uu[NU];
  static cartpole_real Pn[CARTPOLE_NP * CARTPOLE_NP];
#if CARTPOLE_DERIV_MEASURED
  cartpole_real xd[NX], u_prev[NU] = {0}; /* u_prev: the input held over the last sample */
#endif
  double* all = malloc(sizeof(double) * NSTEP);
  double* ctl = malloc(sizeof(double) * NSTEP);
  double* idf = malloc(sizeof(double) * NSTEP);
  static cartpole_real Xi_l[NX * CARTPOLE_NK], Xi_d[NX * CARTPOLE_NK], Pw[CARTPOLE_NP * CARTPOLE_NP];
  static double batch[2][NBATCH];
  double t0, t1, tmax = 0, tsum = 0, sink = 0;
  int i, nc = 0, ni = 0, restarts = 0, nrep, nnz_w = 0;
  long k, nstep = NSTEP;
  const char* env = getenv("BENCH_SAMPLES");
  if (env && atol(env) > 0 && atol(env) < NSTEP) nstep = atol(env);
  if (!all || !ctl || !idf) return 1;
  cartpole_sol_init(&ctrl);
  for (i = 0; i < NX; ++i) x[i] = (cartpole_real)X0_DEFAULT[i];
  for (k = 0; k < nstep; ++k) {
    int phase = ctrl.phase;
    t0 = now_us();
#if CARTPOLE_DERIV_MEASURED
    plant_xdot(x, u_prev, xd);
    cartpole_sol_step_xdot(&ctrl, x, xd, u);
    memcpy(u_prev, u, sizeof(u));
#else
    cartpole_sol_step(&ctrl, x, u);
#endif
    t1 = now_us();
    all[k] = t1 - t0;
    if (phase == 0) ctl[nc++] = t1 - t0; else idf[ni++] = t1 - t0;
    tsum += t1 - t0;
    if (t1 - t0 > tmax) tmax = t1 - t0;
    plant_step(x, u, (cartpole_real)((double)k * H), (cartpole_real)H, xn, &dJ);
    memcpy(x, xn, sizeof(x));
    for (i = 0; i < NX; ++i) {
#if HAS_DOMAIN
      if (!isfinite(x[i]) || x[i] < D_LOW[i] || x[i] > D_HIGH[i]) { /* left D: restart the plant, keep learning */
#else
      if (!isfinite(x[i])) { /* diverged: restart the plant, keep learning */
#endif
        for (i = 0; i < NX; ++i) x[i] = (cartpole_real)X0_DEFAULT[i];
        cartpole_sol_reset_episode(&ctrl, 1);
        restarts += 1;
        break;
      }
    }
  }
  /* the P step + control law in interleaved batches (the same load for both): 0 on the learned Xi,
   * 1 on a dense Xi (every zero coefficient replaced by 1e-3: the worst case) */
  memcpy(Xi_l, ctrl.Xi, sizeof(Xi_l));
  for (i = 0; i < NX * CARTPOLE_NK; ++i) Xi_d[i] = ctrl.Xi[i] != 0 ? ctrl.Xi[i] : (cartpole_real)1e-3;
  for (i = 0; i < NX * CARTPOLE_NP; ++i) nnz_w += ctrl.Xi[i] != 0;
  for (i = 0; i < 21; ++i) { /* calibrate: batches of about 50 us, so preemption rarely hits one */
    t0 = now_us();
    p_step(&ctrl, ctrl.P, Pn, uu);
    batch[0][i] = now_us() - t0;
  }
  nrep = (int)(50.0 / median(batch[0], 21));
  if (nrep < 1) nrep = 1;
  if (nrep > NREP) nrep = NREP;
  for (i = 0; i < NBATCH; ++i) {
    int r, mode;
    for (mode = 0; mode < 2; ++mode) {
      memcpy(ctrl.Xi, mode == 1 ? Xi_d : Xi_l, sizeof(Xi_l));
      memcpy(Pw, ctrl.P, sizeof(Pw));
      t0 = now_us();
      for (r = 0; r < nrep; ++r) {
        p_step(&ctrl, Pw, Pn, uu);
        sink += (double)uu[0];
      }
      t1 = now_us();
      batch[mode][i] = (t1 - t0) / nrep;
    }
  }
  memcpy(ctrl.Xi, Xi_l, sizeof(Xi_l));
  printf("system cartpole (%s)\n", sizeof(cartpole_real) == sizeof(float) ? "float" : "double");
  printf("sizeof(cartpole_sol_state) = %lu bytes\n", (unsigned long)sizeof(cartpole_sol_state));
  printf("P step + control law, median of %d batches of %d calls (%d substeps; nonzeros of the learned W: %d of %d):\n",
         NBATCH, nrep, 2, nnz_w, NX * CARTPOLE_NP);
  printf("  driver cartpole_sol_p_update, learned Xi: %.3f us\n", median(batch[0], NBATCH));
  printf("  driver cartpole_sol_p_update, dense Xi: %.3f us\n", median(batch[1], NBATCH));
  printf("full sol_step over %ld samples: median %.3f us, mean %.3f us, max %.1f us\n", nstep,
         median(all, (int)nstep), tsum / (double)nstep, tmax);
  printf("  control-update samples (%d): median %.3f us; identification-only samples (%d): median %.3f us\n",
         nc, median(ctl, nc), ni, median(idf, ni));
  printf("  fits %ld, database %d, plant restarts %d (checksum %g)\n", ctrl.fits, ctrl.db_size, restarts, sink);
  free(all); free(ctl); free(idf);
  return 0;
}
