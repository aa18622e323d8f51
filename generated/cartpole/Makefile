# Makefile for the generated SOL controller 'cartpole' (solcasadi 0.7.0).
#   make              library objects + the example closed loop (cartpole_example)
#   make REAL=float   the same in single precision (make clean first when switching)
#   make run          the example: CSV of t, x, u, J on stdout
#   make bench        timing of sol_step and of the P step + control law
#   make ARCH=        portable code for any CPU of the family (default: -march=native if $(CC) accepts it)
#   make ARCH=-mcpu=cortex-m7 CC=arm-none-eabi-gcc ...   cross-compiling: name the target CPU
#   make qemu-m4, qemu-m7, ...   with an example: the closed loop on a Cortex-M under QEMU (see below)
# -ffp-contract=fast lets the compiler fuse a*b+c into one FMA (ISO C mode forbids it by default):
# the results differ from the unfused ones in the last bits only.
CC ?= cc
REAL ?= double
CFLAGS ?= -std=c99 -O3 -ffp-contract=fast -Wall -Wextra -Werror -pedantic
ifeq ($(origin ARCH), undefined)
ARCH := $(shell $(CC) -march=native -E -x c /dev/null >/dev/null 2>&1 && echo -march=native)
endif
CPPFLAGS += -Dcasadi_real=$(REAL)
LDLIBS += -lm

LIB_OBJ = cartpole_funcs.o cartpole_kernels.o cartpole_sol.o
# 1 when the folder has a plant: the example, the bench and the Cortex-M targets below
HAS_PLANT = 1

.PHONY: all run bench clean
ifeq ($(HAS_PLANT),1)
all: $(LIB_OBJ) cartpole_example
else
all: $(LIB_OBJ)
endif

%.o: %.c
	$(CC) $(CPPFLAGS) $(CFLAGS) $(ARCH) -c $< -o $@

cartpole_sol.o: cartpole_sol.c cartpole_sol.h cartpole_funcs.h cartpole_kernels.h
cartpole_kernels.o: cartpole_kernels.c cartpole_kernels.h cartpole_funcs.h
cartpole_funcs.o: cartpole_funcs.c cartpole_funcs.h

clean:
	rm -rf *.o *.su *.ci cartpole_example cartpole_bench *.elf arm-m4 arm-m7

ifeq ($(HAS_PLANT),1)
PLANT_OBJ = cartpole_plant.o
cartpole_plant.o: cartpole_plant.c cartpole_plant.h
main.o: main.c cartpole_sol.h cartpole_plant.h
bench.o: bench.c cartpole_sol.h cartpole_plant.h

cartpole_example: main.o $(LIB_OBJ) $(PLANT_OBJ)
	$(CC) $(CFLAGS) $(ARCH) $^ -o $@ $(LDLIBS)

cartpole_bench: bench.o $(LIB_OBJ) $(PLANT_OBJ)
	$(CC) $(CFLAGS) $(ARCH) $^ -o $@ $(LDLIBS)

run: cartpole_example
	./cartpole_example

bench: cartpole_bench
	./cartpole_bench

# Cortex-M under QEMU (arm-none-eabi-gcc with newlib, qemu-system-arm; no CMSIS, no vendor HAL):
#   make qemu-m4        the example on a Cortex-M4F (float, fpv4-sp-d16) of QEMU's mps2-an386
#   make qemu-m7        the example on a Cortex-M7 (double, fpv5-d16) of QEMU's mps2-an500
#   make qemu-m4-time   the same run under -icount shift=0: instructions per cartpole_sol_step
#   make qemu-m7-time   (median, worst) and its stack, from cortex_m_time.c
#   make arm-size       the state's bytes in float and double (arm-none-eabi-nm -S), code size,
#                       and the largest stack frames (-fstack-usage)
#   make qemu-m4 QEMU_ARGS="-q --seed 3"   main's arguments (default -q), given to QEMU as -append:
#                       the start-up code reads them with semihosting's SYS_GET_CMDLINE
# Start-up (vector table, FPU on, .data, .bss, semihosting) is cortex_m_startup.c; the memory
# map is cortex_m.ld.  -ffp-contract=off: no FMA, as the host's portable build (make ARCH=),
# so the summary lines can be compared; a board build may fuse (the last bits change).
.PHONY: qemu-m4 qemu-m7 qemu-m4-time qemu-m7-time arm-size
ARM_CC ?= arm-none-eabi-gcc
ARM_NM ?= arm-none-eabi-nm
ARM_SIZE ?= arm-none-eabi-size
QEMU ?= qemu-system-arm
QEMU_ARGS ?= -q
ARM_CFLAGS ?= -std=c99 -O3 -ffp-contract=off -Wall -Wextra -Werror -pedantic
M4_FLAGS = -mcpu=cortex-m4 -mthumb -mfpu=fpv4-sp-d16 -mfloat-abi=hard -Dcasadi_real=float
M7_FLAGS = -mcpu=cortex-m7 -mthumb -mfpu=fpv5-d16 -mfloat-abi=hard -Dcasadi_real=double
ARM_LDFLAGS = --specs=rdimon.specs -nostartfiles -T cortex_m.ld
ARM_SRC = cortex_m_startup.c cartpole_funcs.c cartpole_kernels.c cartpole_sol.c cartpole_plant.c main.c
ARM_DEPS = $(ARM_SRC) cartpole_sol.h cartpole_funcs.h cartpole_kernels.h cartpole_plant.h cortex_m.ld
ARM_TIME = cortex_m_time.c -Wl,--wrap=cartpole_sol_step,--wrap=cartpole_sol_step_xdot
QEMU_RUN = $(QEMU) -nographic -semihosting -append "$(QEMU_ARGS)"

cartpole_m4.elf: $(ARM_DEPS)
	$(ARM_CC) $(ARM_CFLAGS) $(M4_FLAGS) $(ARM_LDFLAGS) $(ARM_SRC) -o $@ -lm
cartpole_m7.elf: $(ARM_DEPS)
	$(ARM_CC) $(ARM_CFLAGS) $(M7_FLAGS) $(ARM_LDFLAGS) $(ARM_SRC) -o $@ -lm
cartpole_m4_time.elf: $(ARM_DEPS) cortex_m_time.c
	$(ARM_CC) $(ARM_CFLAGS) $(M4_FLAGS) $(ARM_LDFLAGS) $(ARM_SRC) $(ARM_TIME) -o $@ -lm
cartpole_m7_time.elf: $(ARM_DEPS) cortex_m_time.c
	$(ARM_CC) $(ARM_CFLAGS) $(M7_FLAGS) $(ARM_LDFLAGS) $(ARM_SRC) $(ARM_TIME) -o $@ -lm

qemu-m4: cartpole_m4.elf
	$(QEMU_RUN) -M mps2-an386 -kernel cartpole_m4.elf
qemu-m7: cartpole_m7.elf
	$(QEMU_RUN) -M mps2-an500 -kernel cartpole_m7.elf
qemu-m4-time: cartpole_m4_time.elf
	$(QEMU_RUN) -M mps2-an386 -icount shift=0 -kernel cartpole_m4_time.elf
qemu-m7-time: cartpole_m7_time.elf
	$(QEMU_RUN) -M mps2-an500 -icount shift=0 -kernel cartpole_m7_time.elf

arm-size: $(ARM_DEPS) cortex_m_size.c
	@for v in m4 m7; do \
	  if [ $$v = m4 ]; then f="$(M4_FLAGS)"; else f="$(M7_FLAGS)"; fi; \
	  mkdir -p arm-$$v; \
	  for c in cartpole_funcs.c cartpole_kernels.c cartpole_sol.c cortex_m_size.c; do \
	    $(ARM_CC) $(ARM_CFLAGS) $$f -fstack-usage -fcallgraph-info=su -c $$c -o arm-$$v/$${c%.c}.o || exit 1; done; \
	  printf '%s state: %d bytes; code (text): ' "$$v" \
	    0x`$(ARM_NM) -S arm-$$v/cortex_m_size.o | awk '/cartpole_state_probe$$/ {print $$2}'`; \
	  $(ARM_SIZE) arm-$$v/cartpole_funcs.o arm-$$v/cartpole_kernels.o arm-$$v/cartpole_sol.o | awk 'NR > 1 {printf "%s %d, ", $$6, $$1}'; \
	  printf 'largest frames (-fstack-usage): '; \
	  cat arm-$$v/*.su | sort -t'	' -k2 -n -r | head -3 | awk -F'	' '{sub(/.*:/, "", $$1); printf "%s %s %s; ", $$1, $$2, $$3}'; \
	  echo; done
endif
