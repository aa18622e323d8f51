/* cortex_m_time.c: time and stack of each double_pendulum_sol_step call of the example, on a Cortex-M.
 *
 * Linked with -Wl,--wrap=double_pendulum_sol_step,--wrap=double_pendulum_sol_step_xdot, main.c's calls land in
 * the wrappers below.  Each call is timed with a free-running 32-bit counter, and its stack
 * use is measured: the STACK_PROBE bytes below the caller's stack pointer are filled with a
 * pattern before the call and searched for the lowest overwritten word after it.  No interrupt
 * runs meanwhile, so the stack is the call's own.  At exit one line on stderr gives the median,
 * the 99th percentile and the worst per call (over all calls: identification refits and
 * control updates included), the worst call's sample, how many calls take longer than the
 * sample period h at CLOCK_HZ, and the deepest stack.
 *
 * The counter: under QEMU, the CMSDK APB timer 0 of the mps2 boards (0x40000000), at their
 * 25 MHz peripheral clock.  With -icount shift=0 the virtual clock advances 1 ns per
 * instruction, so one tick is 40 instructions (TICK_UNITS 40): the numbers count
 * instructions, not cycles, to within 40.  On a board, build with -DUSE_DWT: the DWT cycle
 * counter (which QEMU does not model) counts cycles; set CLOCK_HZ to the core clock.
 */
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>

#include "double_pendulum_sol.h"

#ifdef USE_DWT
#define DEMCR (*(volatile uint32_t*)0xE000EDFCu)
#define DWT_CTRL (*(volatile uint32_t*)0xE0001000u)
#define DWT_CYCCNT (*(volatile uint32_t*)0xE0001004u)
static void timer_start(void) { DEMCR |= 1u << 24; DWT_CYCCNT = 0; DWT_CTRL |= 1u; }
static uint32_t now(void) { return DWT_CYCCNT; }
#define TICK_UNITS 1
#define TICK_NAME "cycles"
#else
#define T0_CTRL (*(volatile uint32_t*)0x40000000u)
#define T0_VALUE (*(volatile uint32_t*)0x40000004u)
#define T0_RELOAD (*(volatile uint32_t*)0x40000008u)
static void timer_start(void) { T0_RELOAD = 0xFFFFFFFFu; T0_VALUE = 0xFFFFFFFFu; T0_CTRL = 1u; }
static uint32_t now(void) { return 0xFFFFFFFFu - T0_VALUE; }  /* counts down: elapsed ticks */
#define TICK_UNITS 40           /* instructions per tick: 40 ns of 25 MHz at 1 ns per instruction */
#define TICK_NAME "instructions"
#endif
#ifndef CLOCK_HZ
#define CLOCK_HZ 168e6          /* the conversion to time: one instruction (or cycle) per clock */
#endif
#ifndef TIME_MAX_STEPS
#define TIME_MAX_STEPS 65536    /* calls kept for the median; the worst case covers all calls */
#endif
#ifndef STACK_PROBE
#define STACK_PROBE 65536       /* bytes painted below the caller's stack pointer */
#endif
#define PATTERN 0xA5C3E187u

static const double H_S = 0.001, CONTROL_EVERY = 10;

int __real_double_pendulum_sol_step(double_pendulum_sol_state* s, const double_pendulum_real* x, double_pendulum_real* u);
int __real_double_pendulum_sol_step_xdot(double_pendulum_sol_state* s, const double_pendulum_real* x, const double_pendulum_real* xdot, double_pendulum_real* u);
int __wrap_double_pendulum_sol_step(double_pendulum_sol_state* s, const double_pendulum_real* x, double_pendulum_real* u);
int __wrap_double_pendulum_sol_step_xdot(double_pendulum_sol_state* s, const double_pendulum_real* x, const double_pendulum_real* xdot, double_pendulum_real* u);

static uint32_t ticks[TIME_MAX_STEPS];
static long calls, worst_call, fit_calls, over_h;   /* over_h: calls longer than h at CLOCK_HZ */
static uint32_t worst, worst_nofit;
static int worst_fit;
static uint32_t stack_used, stack_full;

static int cmp_u32(const void* a, const void* b) {
  uint32_t x = *(const uint32_t*)a, y = *(const uint32_t*)b;
  return (x > y) - (x < y);
}

static void report(void) {
  long n = calls < TIME_MAX_STEPS ? calls : TIME_MAX_STEPS;
  double med, p99, per_us = TICK_UNITS / (CLOCK_HZ * 1e-6);
  if (n == 0) return;
  qsort(ticks, (size_t)n, sizeof(ticks[0]), cmp_u32);
  med = n % 2 ? (double)ticks[n / 2] : 0.5 * ((double)ticks[n / 2 - 1] + (double)ticks[n / 2]);
  p99 = (double)ticks[(n * 99 - 1) / 100];      /* the smallest value >= 99 % of the calls */
  fprintf(stderr, "sol_step %s: median=%.0f p99=%.0f worst=%.0f worst_without_fit=%.0f"
          " (calls=%ld fits=%ld, worst at sample %ld%s)"
          " | at %.0f MHz: median %.1f us, worst %.1f us; sample period %.3g ms (%ld calls longer),"
          " control period %.3g ms | stack %lu bytes%s\n",
          TICK_NAME, med * TICK_UNITS, p99 * TICK_UNITS, (double)worst * TICK_UNITS, (double)worst_nofit * TICK_UNITS,
          calls, fit_calls, worst_call, worst_fit ? " with a fit" : "", CLOCK_HZ * 1e-6, med * per_us, worst * per_us,
          H_S * 1e3, over_h, H_S * CONTROL_EVERY * 1e3, (unsigned long)stack_used, stack_full ? " (probe full: more)" : "");
}

/* Paint the probe, run the call, time it, find the stack's low-water mark. */
#define MEASURED(call)                                                                   \
  do {                                                                                   \
    uint32_t sp, *lo, *p;                                                                \
    uint32_t t0, t1;                                                                     \
    long fits0 = s->fits;                                                                \
    if (calls == 0) {                                                                    \
      timer_start();                                                                     \
      atexit(report);                                                                    \
    }                                                                                    \
    __asm__ volatile ("mov %0, sp" : "=r"(sp));                                        \
    lo = (uint32_t*)(uintptr_t)(sp - STACK_PROBE);                                       \
    for (p = lo; p < (uint32_t*)(uintptr_t)sp; ++p) *(volatile uint32_t*)p = PATTERN;   \
    t0 = now();                                                                          \
    rc = call;                                                                           \
    t1 = now();                                                                          \
    for (p = lo; p < (uint32_t*)(uintptr_t)sp && *(volatile uint32_t*)p == PATTERN; ++p) {} \
    if ((uint32_t)((uintptr_t)sp - (uintptr_t)p) > stack_used) stack_used = (uint32_t)((uintptr_t)sp - (uintptr_t)p); \
    if (p == lo) stack_full = 1;                                                         \
    record(t1 - t0, s->fits != fits0);  /* modulo 2^32: right for calls under 2^32 ticks */ \
  } while (0)

static void record(uint32_t t, int fit) {
  if (calls < TIME_MAX_STEPS) ticks[calls] = t;
  if (t > worst) { worst = t; worst_call = calls; worst_fit = fit; }
  if (!fit && t > worst_nofit) worst_nofit = t;
  fit_calls += fit;
  over_h += (double)t * TICK_UNITS > H_S * CLOCK_HZ;
  ++calls;
}

int __wrap_double_pendulum_sol_step(double_pendulum_sol_state* s, const double_pendulum_real* x, double_pendulum_real* u) {
  int rc;
  MEASURED(__real_double_pendulum_sol_step(s, x, u));
  return rc;
}

int __wrap_double_pendulum_sol_step_xdot(double_pendulum_sol_state* s, const double_pendulum_real* x, const double_pendulum_real* xdot, double_pendulum_real* u) {
  int rc;
  MEASURED(__real_double_pendulum_sol_step_xdot(s, x, xdot, u));
  return rc;
}
