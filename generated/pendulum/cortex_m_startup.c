/* cortex_m_startup.c: minimal start-up for a Cortex-M with an FPU (M4F, M7), no CMSIS.
 *
 *   vector table  initial stack pointer, the reset handler, a fault handler
 *   reset         enable the FPU (CPACR: CP10, CP11 full access), copy .data from flash,
 *                 zero .bss, open newlib's semihosting files, read the command line
 *                 (semihosting SYS_GET_CMDLINE) into argc/argv, exit(main(argc, argv))
 *   fault         print which fault through semihosting and stop the simulation
 *
 * The symbols _estack, _sidata, _sdata, _edata, _sbss, _ebss come from cortex_m.ld.
 * On a board without a debugger attached, semihosting halts the core: replace
 * initialise_monitor_handles, the command line and exit by the board's own I/O.
 */
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

extern uint32_t _estack, _sidata, _sdata, _edata, _sbss, _ebss;
extern void initialise_monitor_handles(void);   /* newlib's librdimon */
int main(int argc, char** argv);

void Reset_Handler(void);
void Fault_Handler(void);
void SysTick_Handler(void) __attribute__((weak, alias("Fault_Handler")));  /* yours: the sample timer */
void _init(void);
void _fini(void);

typedef union { void (*fn)(void); uint32_t* sp; } vector;

/* ARMv7-M core exceptions 0-15; a peripheral interrupt would follow at 16 */
__attribute__((section(".isr_vector"), used))
const vector cortex_m_vectors[16] = {
  {.sp = &_estack},      {.fn = Reset_Handler}, {.fn = Fault_Handler},  /* SP, reset, NMI */
  {.fn = Fault_Handler}, {.fn = Fault_Handler}, {.fn = Fault_Handler},  /* hard, mem, bus */
  {.fn = Fault_Handler}, {0}, {0}, {0}, {0},                            /* usage, reserved */
  {.fn = Fault_Handler}, {.fn = Fault_Handler}, {0},                    /* SVC, debug mon. */
  {.fn = Fault_Handler}, {.fn = SysTick_Handler}                        /* PendSV, SysTick */
};

/* A semihosting call: operation in r0, parameter block in r1, result in r0. */
static int semihost(int op, void* arg) {
  register int r0 __asm__("r0") = op;
  register void* r1 __asm__("r1") = arg;
  __asm__ volatile ("bkpt 0xab" : "+r"(r0) : "r"(r1) : "memory");
  return r0;
}

#define SYS_WRITE0 0x04
#define SYS_GET_CMDLINE 0x15
#define SYS_EXIT 0x18
#define MAX_ARGS 32

static char cmdline[1024];
static char* argv_buf[MAX_ARGS + 1];

/* argv from the semihosting command line: QEMU passes "-kernel file" and "-append args"
 * as "file args"; split at blanks (no quoting). */
static int read_args(void) {
  struct { char* buf; int len; } blk;
  int argc = 0;
  char* c = cmdline;
  blk.buf = cmdline;
  blk.len = (int)sizeof(cmdline) - 1;
  if (semihost(SYS_GET_CMDLINE, &blk) != 0) {   /* longer than the buffer: say so, not run without it */
    semihost(SYS_WRITE0, "the semihosting command line is longer than 1023 bytes\n");
    exit(2);
  }
  cmdline[blk.len] = 0;
  while (*c && argc < MAX_ARGS) {
    while (*c == ' ') *c++ = 0;
    if (!*c) break;
    argv_buf[argc++] = c;
    while (*c && *c != ' ') ++c;
  }
  if (argc == 0) argv_buf[argc++] = cmdline;   /* no command line: argv[0] = "" */
  argv_buf[argc] = 0;
  return argc;
}

/* After the FPU is on: the compiler may use FP registers from here on. */
__attribute__((noinline, noreturn)) static void start(void) {
  int argc;
  memcpy(&_sdata, &_sidata, (size_t)((char*)&_edata - (char*)&_sdata));
  memset(&_sbss, 0, (size_t)((char*)&_ebss - (char*)&_sbss));
  initialise_monitor_handles();
  argc = read_args();
  exit(main(argc, argv_buf));
}

__attribute__((noreturn)) void Reset_Handler(void) {
  *(volatile uint32_t*)0xE000ED88u |= 0xFu << 20;   /* CPACR: CP10, CP11 full access */
  __asm__ volatile ("dsb\n\tisb" ::: "memory");
  start();
}

void Fault_Handler(void) {
  static const uint32_t stop[2] = {0x20023u, 1u};  /* ADP_Stopped_RunTimeErrorUnknown */
  uint32_t ipsr;
  char msg[] = "fault: exception 00\n";
  __asm__ volatile ("mrs %0, ipsr" : "=r"(ipsr));
  msg[17] = (char)('0' + (ipsr & 0x1ff) / 10 % 10);
  msg[18] = (char)('0' + (ipsr & 0x1ff) % 10);
  semihost(SYS_WRITE0, msg);
  for (;;) semihost(SYS_EXIT, (void*)(uintptr_t)stop[0]);
}

/* newlib's exit runs __libc_fini_array, which wants these (crti/crtn are not linked). */
void _init(void) {}
void _fini(void) {}
