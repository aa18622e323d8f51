/* main.c: closed loop of the generated SOL controller 'lorenz' against the generated plant.
 * The plant is RK4 over each sample period h with u held (zero-order hold), as
 * solcasadi.simulate.simulate.  Prints t, x, u, J as CSV (the last row of an episode has no u).
 *
 *   ./lorenz_example [-q] [--seed k | --x0 x0_1 ... x0_n] [--episodes E] [--duration T]
 *   ./lorenz_example [-q] [duration [x0_1 ... x0_n]]
 *   -q: no CSV; a one-line summary on stderr (no stdio buffer: the run allocates no heap).
 *   --seed k: x0 drawn from the initial set as System.sample_x0(k) does (numpy's
 *     default_rng(k).uniform: SeedSequence and PCG64, ported below).  The exploration is the
 *     one baked in at generation (seed 0): for Python's run of seed k, generate with seed k.
 *   --episodes E: up to E episodes from the same x0, stopping at the first regulated one, as
 *     runner.run_learning (database and model kept; P back to P0 if reset_P = 0).
 *     The CSV holds every episode, each from t = 0.
 * Summary: the last episode's stop reason, samples, J and final x; the controller's counters;
 * regulated (1 or 0: |x - x_ref| < 0.5 from some time on, held >= 1.0 s to the end,
 * as simulate.regulation; -1: no tolerance baked in), time_to_regulate, episodes used, seed.
 */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <math.h>
#include <stdint.h>

#include "lorenz_sol.h"
#include "lorenz_plant.h"

#define NX LORENZ_NX
#define NU LORENZ_NU

static const double X0_DEFAULT[NX] = {
  10.956934985716344, -18.417062898890375, -36.72211808510443};
static const double DURATION_DEFAULT = 10.0;
static const double H = 0.005;
static const double X_GOAL[NX] = {
  -8.48528137423857, -8.48528137423857, 27.0}; /* x_ref */
static const double TOLERANCE = 0.5;     /* < 0: none baked in */
static const double HOLD = 1.0;
static const int RESET_P = 0;
#define HAS_INITIAL_SET 1
static const double INIT_LOW[NX] = {
  -40.0, -40.0, -40.0};
static const double INIT_HIGH[NX] = {
  40.0, 40.0, 40.0};
#define HAS_DOMAIN 1 /* the run stops when x leaves the box D */
#if HAS_DOMAIN
static const double D_LOW[NX] = {
  -150.0, -150.0, -100.0};
static const double D_HIGH[NX] = {
  150.0, 150.0, 200.0};
#endif

/* the plant: RK4 over h with u held, and the running cost (solcasadi.simulate.Plant.step) */
static void plant_step(const lorenz_real* x, const lorenz_real* u, lorenz_real t, lorenz_real h, lorenz_real* xn, lorenz_real* dJ) {
  const lorenz_real* arg[4];
  lorenz_real* res[2];
  casadi_int iw[1];
  lorenz_real w[25];
  arg[0] = x; arg[1] = u; arg[2] = &t; arg[3] = &h;
  res[0] = xn; res[1] = dJ;
  lorenz_plant_rk4(arg, res, iw, w, 0);
}
#if LORENZ_DERIV_MEASURED

/* the measured derivative under the input held over the last sample (derivative Measured) */
static void plant_xdot(const lorenz_real* x, const lorenz_real* u, lorenz_real* xd) {
  const lorenz_real* arg[1];
  lorenz_real* res[1];
  casadi_int iw[1];
  lorenz_real w[1];
  arg[0] = x; arg[1] = u; res[0] = xd;
  lorenz_plant_f(arg, res, iw, w, 0);
}
#endif

/* --- numpy's default_rng(seed).uniform(low, high): SeedSequence, then PCG64 (XSL-RR 128/64) --- */
typedef struct { uint64_t hi, lo; } u128;

static u128 mul64(uint64_t a, uint64_t b) {
  uint64_t a0 = a & 0xffffffffu, a1 = a >> 32, b0 = b & 0xffffffffu, b1 = b >> 32;
  uint64_t p00 = a0 * b0, p01 = a0 * b1, p10 = a1 * b0, p11 = a1 * b1;
  uint64_t mid = (p00 >> 32) + (p01 & 0xffffffffu) + (p10 & 0xffffffffu);
  u128 r;
  r.lo = (p00 & 0xffffffffu) | (mid << 32);
  r.hi = p11 + (p01 >> 32) + (p10 >> 32) + (mid >> 32);
  return r;
}

static u128 pcg_step(u128 s, u128 inc) { /* s * MULT + inc mod 2^128 */
  const uint64_t mh = 2549297995355413924ULL, ml = 4865540595714422341ULL;
  u128 r = mul64(s.lo, ml);
  r.hi += s.hi * ml + s.lo * mh;
  r.lo += inc.lo;
  r.hi += inc.hi + (r.lo < inc.lo);
  return r;
}

static uint32_t hashmix(uint32_t v, uint32_t* hc) {
  v ^= *hc;
  *hc *= 0x931e8875u;
  v *= *hc;
  return v ^ (v >> 16);
}

static uint32_t mix(uint32_t x, uint32_t y) {
  uint32_t r = 0xca01f9ddu * x - 0x4973f715u * y;
  return r ^ (r >> 16);
}

/* SeedSequence(seed).generate_state(4, uint64) seeds PCG64 (numpy's pcg64_set_seed). */
static void pcg_seed(unsigned long long seed, u128* state, u128* inc) {
  uint32_t ent[2], pool[4], hc = 0x43b0d7e5u, hb = 0x8b51f9ddu, wd[8];
  uint64_t v[4];
  int ne = 0, i, j;
  ent[ne++] = (uint32_t)(seed & 0xffffffffu);
  if (seed >> 32) ent[ne++] = (uint32_t)(seed >> 32);
  for (i = 0; i < 4; ++i) pool[i] = hashmix(i < ne ? ent[i] : 0, &hc);
  for (i = 0; i < 4; ++i)
    for (j = 0; j < 4; ++j)
      if (i != j) pool[j] = mix(pool[j], hashmix(pool[i], &hc));
  for (i = 0; i < 8; ++i) {
    uint32_t d = pool[i % 4] ^ hb;
    hb *= 0x58f38dedu;
    d *= hb;
    wd[i] = d ^ (d >> 16);
  }
  for (i = 0; i < 4; ++i) v[i] = (uint64_t)wd[2 * i] | ((uint64_t)wd[2 * i + 1] << 32);
  inc->hi = (v[2] << 1) | (v[3] >> 63);
  inc->lo = (v[3] << 1) | 1u;
  state->hi = 0;
  state->lo = 0;
  *state = pcg_step(*state, *inc);
  state->lo += v[1];
  state->hi += v[0] + (state->lo < v[1]);
  *state = pcg_step(*state, *inc);
}

static double pcg_double(u128* state, u128 inc) {
  uint64_t x;
  unsigned rot;
  *state = pcg_step(*state, inc);
  x = state->hi ^ state->lo;
  rot = (unsigned)(state->hi >> 58);
  x = (x >> rot) | (x << ((64u - rot) & 63u));
  return (double)(x >> 11) * (1.0 / 9007199254740992.0);
}

static int draw_x0(unsigned long long seed, double* x0) {
  u128 st, inc;
  int i;
  if (!HAS_INITIAL_SET) return 1;
  pcg_seed(seed, &st, &inc);
  for (i = 0; i < NX; ++i) {
    volatile double step = (INIT_HIGH[i] - INIT_LOW[i]) * pcg_double(&st, inc); /* not fused: numpy's rounding */
    x0[i] = INIT_LOW[i] + step;
  }
  return 0;
}

static int usage(const char* prog) {
  fprintf(stderr, "usage: %s [-q] [--seed k | --x0 x0_1 ... x0_%d] [--episodes E] [--duration T]\n"
                  "       %s [-q] [duration [x0_1 ... x0_%d]]\n", prog, NX, prog, NX);
  return 2;
}

int main(int argc, char** argv) {
  static lorenz_sol_state ctrl; /* static: the state (K x K normal equations; 20 MB at K = 637) would overflow a default stack */
  lorenz_real x[NX], xn[NX], u[NU], dJ, J = 0;
#if LORENZ_DERIV_MEASURED
  lorenz_real xd[NX], u_prev[NU] = {0}; /* u_prev: the input held over the last sample */
#endif
  double duration = DURATION_DEFAULT, x0[NX], t_in = 0;
  int quiet = 0, a = 1, i, rc, ep, episodes = 1, regulated = 0, positional = 0;
  long k, N, k_end = 0, k_in;
  long long seed = -1;
  const char* stop = "timeout";
  for (i = 0; i < NX; ++i) x0[i] = X0_DEFAULT[i];
  while (a < argc) {
    if (strcmp(argv[a], "-q") == 0) {
      quiet = 1; ++a;
    } else if (strcmp(argv[a], "--seed") == 0 && a + 1 < argc) {
      seed = strtoll(argv[a + 1], 0, 10);
      if (seed < 0 || draw_x0((unsigned long long)seed, x0)) {
        fprintf(stderr, "--seed needs an integer >= 0 and an initial set baked in\n");
        return 2;
      }
      a += 2;
    } else if (strcmp(argv[a], "--x0") == 0 && a + NX < argc) {
      for (i = 0; i < NX; ++i) x0[i] = strtod(argv[a + 1 + i], 0);
      a += 1 + NX;
    } else if (strcmp(argv[a], "--episodes") == 0 && a + 1 < argc) {
      episodes = atoi(argv[a + 1]);
      if (episodes < 1) return usage(argv[0]);
      a += 2;
    } else if (strcmp(argv[a], "--duration") == 0 && a + 1 < argc) {
      duration = strtod(argv[a + 1], 0);
      a += 2;
    } else if (argv[a][0] == '-' && argv[a][1] == '-') {
      return usage(argv[0]);
    } else if (!positional) { /* the older form: duration, then x0 */
      positional = 1;
      duration = strtod(argv[a++], 0);
      for (i = 0; i < NX && a < argc; ++i) x0[i] = strtod(argv[a++], 0);
    } else {
      return usage(argv[0]);
    }
  }
  N = (long)floor(duration / H + 0.5);
  lorenz_sol_init(&ctrl);
  if (!quiet) {
    printf("t");
    for (i = 0; i < NX; ++i) printf(",x%d", i + 1);
    for (i = 0; i < NU; ++i) printf(",u%d", i + 1);
    printf(",J\n");
  }
  for (ep = 1; ep <= episodes; ++ep) {
    if (ep > 1) lorenz_sol_reset_episode(&ctrl, RESET_P);
    for (i = 0; i < NX; ++i) x[i] = (lorenz_real)x0[i];
#if LORENZ_DERIV_MEASURED
    memset(u_prev, 0, sizeof(u_prev));
#endif
    J = 0;
    k_end = N;
    k_in = 0; /* the sample after the last one outside the tolerance */
    stop = "timeout";
    for (k = 0; k <= N; ++k) {
      lorenz_real t = (lorenz_real)((double)k * H);
      double e2 = 0;
      for (i = 0; i < NX; ++i) e2 += ((double)x[i] - X_GOAL[i]) * ((double)x[i] - X_GOAL[i]);
      if (!(sqrt(e2) < TOLERANCE)) k_in = k + 1;
      if (k == N) break;
#if LORENZ_DERIV_MEASURED
      plant_xdot(x, u_prev, xd);
      rc = lorenz_sol_step_xdot(&ctrl, x, xd, u);
      memcpy(u_prev, u, sizeof(u));
#else
      rc = lorenz_sol_step(&ctrl, x, u);
#endif
      if (rc != LORENZ_SOL_OK) { fprintf(stderr, "sol_step failed with %d at k=%ld\n", rc, k); return 1; }
      if (!quiet) {
        printf("%.17g", (double)t);
        for (i = 0; i < NX; ++i) printf(",%.17g", (double)x[i]);
        for (i = 0; i < NU; ++i) printf(",%.17g", (double)u[i]);
        printf(",%.17g\n", (double)J);
      }
      plant_step(x, u, t, (lorenz_real)H, xn, &dJ);
      J += dJ;
      memcpy(x, xn, sizeof(x));
      for (i = 0; i < NX; ++i) if (!isfinite(x[i])) stop = "diverged";
#if HAS_DOMAIN
      if (strcmp(stop, "timeout") == 0)
        for (i = 0; i < NX; ++i) if (x[i] < D_LOW[i] || x[i] > D_HIGH[i]) stop = "domain";
#endif
      if (strcmp(stop, "timeout") != 0) {
        k_end = k + 1;
        e2 = 0;
        for (i = 0; i < NX; ++i) e2 += ((double)x[i] - X_GOAL[i]) * ((double)x[i] - X_GOAL[i]);
        if (!(sqrt(e2) < TOLERANCE)) k_in = k_end + 1;
        break;
      }
    }
    if (!quiet) {
      printf("%.17g", (double)k_end * H);
      for (i = 0; i < NX; ++i) printf(",%.17g", (double)x[i]);
      for (i = 0; i < NU; ++i) printf(",");
      printf(",%.17g\n", (double)J);
    }
    /* simulate.regulation: inside at the end, a timeout, and inside for the last HOLD seconds */
    t_in = (double)k_in * H;
    regulated = k_in <= k_end && strcmp(stop, "timeout") == 0 && (double)k_end * H - t_in >= HOLD - 1e-9;
    if (regulated) break;
  }
  if (ep > episodes) ep = episodes;
  if (quiet) {
    fprintf(stderr, "stop=%s samples=%ld J=%.17g x=", stop, k_end, (double)J);
    for (i = 0; i < NX; ++i) fprintf(stderr, "%s%.17g", i ? "," : "", (double)x[i]);
    fprintf(stderr, " fits=%ld db=%d admitted=%ld rejected_samples=%ld control_updates=%ld stiff_updates=%ld capped_updates=%ld stiff_retries=%ld p_resets=%ld"
            " nonfinite_u=%ld warm_starts=%ld",
            ctrl.fits, ctrl.db_size, ctrl.db_total_added, ctrl.rejected_samples, ctrl.control_updates, ctrl.stiff_updates, ctrl.capped_updates, ctrl.stiff_retries,
            ctrl.p_resets,
            ctrl.nonfinite_u, ctrl.warm_starts);
    fprintf(stderr, " regulated=%d time_to_regulate=%.17g episodes=%d seed=%lld\n",
            TOLERANCE < 0 ? -1 : regulated, regulated ? t_in : (double)NAN, ep, seed);
  }
  return 0;
}
