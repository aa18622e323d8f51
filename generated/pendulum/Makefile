# Makefile for the generated SOL controller 'pendulum' (solcasadi 0.1.0).
#   make              library objects + the example closed loop (pendulum_example)
#   make REAL=float   the same in single precision (make clean first when switching)
#   make run          the example: CSV of t, x, u, J on stdout
#   make bench        timing of sol_step and of the P step + control law
CC ?= cc
REAL ?= double
CFLAGS ?= -std=c99 -O2 -Wall -Wextra -Werror -pedantic
CPPFLAGS += -Dcasadi_real=$(REAL)
LDLIBS += -lm

LIB_OBJ = pendulum_funcs.o pendulum_sol.o
PLANT_OBJ = pendulum_plant.o

.PHONY: all run bench clean
all: $(LIB_OBJ) pendulum_example

%.o: %.c
	$(CC) $(CPPFLAGS) $(CFLAGS) -c $< -o $@

pendulum_sol.o: pendulum_sol.c pendulum_sol.h pendulum_funcs.h
pendulum_funcs.o: pendulum_funcs.c pendulum_funcs.h
pendulum_plant.o: pendulum_plant.c pendulum_plant.h
main.o: main.c pendulum_sol.h pendulum_plant.h
bench.o: bench.c pendulum_sol.h pendulum_funcs.h pendulum_plant.h

pendulum_example: main.o $(LIB_OBJ) $(PLANT_OBJ)
	$(CC) $(CFLAGS) $^ -o $@ $(LDLIBS)

pendulum_bench: bench.o $(LIB_OBJ) $(PLANT_OBJ)
	$(CC) $(CFLAGS) $^ -o $@ $(LDLIBS)

run: pendulum_example
	./pendulum_example

bench: pendulum_bench
	./pendulum_bench

clean:
	rm -f *.o pendulum_example pendulum_bench
