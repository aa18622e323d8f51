# Makefile for the generated SOL controller 'cartpole' (solcasadi 0.1.0).
#   make              library objects + the example closed loop (cartpole_example)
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

LIB_OBJ = cartpole_funcs.o cartpole_sol.o
PLANT_OBJ = cartpole_plant.o

.PHONY: all run bench clean
all: $(LIB_OBJ) cartpole_example

%.o: %.c
	$(CC) $(CPPFLAGS) $(CFLAGS) $(ARCH) -c $< -o $@

cartpole_sol.o: cartpole_sol.c cartpole_sol.h cartpole_funcs.h
cartpole_funcs.o: cartpole_funcs.c cartpole_funcs.h
cartpole_plant.o: cartpole_plant.c cartpole_plant.h
main.o: main.c cartpole_sol.h cartpole_plant.h
bench.o: bench.c cartpole_sol.h cartpole_funcs.h cartpole_plant.h

cartpole_example: main.o $(LIB_OBJ) $(PLANT_OBJ)
	$(CC) $(CFLAGS) $(ARCH) $^ -o $@ $(LDLIBS)

cartpole_bench: bench.o $(LIB_OBJ) $(PLANT_OBJ)
	$(CC) $(CFLAGS) $(ARCH) $^ -o $@ $(LDLIBS)

run: cartpole_example
	./cartpole_example

bench: cartpole_bench
	./cartpole_bench

clean:
	rm -f *.o cartpole_example cartpole_bench
