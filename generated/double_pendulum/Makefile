# Makefile for the generated SOL controller 'double_pendulum' (solcasadi 0.1.0).
#   make              library objects + the example closed loop (double_pendulum_example)
#   make REAL=float   the same in single precision (make clean first when switching)
#   make run          the example: CSV of t, x, u, J on stdout
#   make bench        timing of sol_step and of the P step + control law
CC ?= cc
REAL ?= double
CFLAGS ?= -std=c99 -O2 -Wall -Wextra -Werror -pedantic
CPPFLAGS += -Dcasadi_real=$(REAL)
LDLIBS += -lm

LIB_OBJ = double_pendulum_funcs.o double_pendulum_sol.o
PLANT_OBJ = double_pendulum_plant.o

.PHONY: all run bench clean
all: $(LIB_OBJ) double_pendulum_example

%.o: %.c
	$(CC) $(CPPFLAGS) $(CFLAGS) -c $< -o $@

double_pendulum_sol.o: double_pendulum_sol.c double_pendulum_sol.h double_pendulum_funcs.h
double_pendulum_funcs.o: double_pendulum_funcs.c double_pendulum_funcs.h
double_pendulum_plant.o: double_pendulum_plant.c double_pendulum_plant.h
main.o: main.c double_pendulum_sol.h double_pendulum_plant.h
bench.o: bench.c double_pendulum_sol.h double_pendulum_funcs.h double_pendulum_plant.h

double_pendulum_example: main.o $(LIB_OBJ) $(PLANT_OBJ)
	$(CC) $(CFLAGS) $^ -o $@ $(LDLIBS)

double_pendulum_bench: bench.o $(LIB_OBJ) $(PLANT_OBJ)
	$(CC) $(CFLAGS) $^ -o $@ $(LDLIBS)

run: double_pendulum_example
	./double_pendulum_example

bench: double_pendulum_bench
	./double_pendulum_bench

clean:
	rm -f *.o double_pendulum_example double_pendulum_bench
