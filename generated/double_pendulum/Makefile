# Makefile for the generated SOL controller 'double_pendulum' (solcasadi 0.1.0).
#   make              library objects + the example closed loop (double_pendulum_example)
#   make REAL=float   the same in single precision (make clean first when switching)
#   make run          the example: CSV of t, x, u, J on stdout
#   make bench        timing of sol_step and of the P step + control law
#   make ARCH=        portable code for any CPU of the family (default: -march=native if $(CC) accepts it)
#   make ARCH=-mcpu=cortex-m7 CC=arm-none-eabi-gcc ...   cross-compiling: name the target CPU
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

LIB_OBJ = double_pendulum_funcs.o double_pendulum_sol.o
PLANT_OBJ = double_pendulum_plant.o

.PHONY: all run bench clean
all: $(LIB_OBJ) double_pendulum_example

%.o: %.c
	$(CC) $(CPPFLAGS) $(CFLAGS) $(ARCH) -c $< -o $@

double_pendulum_sol.o: double_pendulum_sol.c double_pendulum_sol.h double_pendulum_funcs.h
double_pendulum_funcs.o: double_pendulum_funcs.c double_pendulum_funcs.h
double_pendulum_plant.o: double_pendulum_plant.c double_pendulum_plant.h
main.o: main.c double_pendulum_sol.h double_pendulum_plant.h
bench.o: bench.c double_pendulum_sol.h double_pendulum_funcs.h double_pendulum_plant.h

double_pendulum_example: main.o $(LIB_OBJ) $(PLANT_OBJ)
	$(CC) $(CFLAGS) $(ARCH) $^ -o $@ $(LDLIBS)

double_pendulum_bench: bench.o $(LIB_OBJ) $(PLANT_OBJ)
	$(CC) $(CFLAGS) $(ARCH) $^ -o $@ $(LDLIBS)

run: double_pendulum_example
	./double_pendulum_example

bench: double_pendulum_bench
	./double_pendulum_bench

clean:
	rm -f *.o double_pendulum_example double_pendulum_bench
