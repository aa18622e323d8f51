# Makefile for the generated SOL controller 'cartpole' (solcasadi 0.1.0).
#   make              library objects + the example closed loop (cartpole_example)
#   make REAL=float   the same in single precision (make clean first when switching)
#   make run          the example: CSV of t, x, u, J on stdout
#   make bench        timing of sol_step and of the P step + control law
CC ?= cc
REAL ?= double
CFLAGS ?= -std=c99 -O2 -Wall -Wextra -Werror -pedantic
CPPFLAGS += -Dcasadi_real=$(REAL)
LDLIBS += -lm

LIB_OBJ = cartpole_funcs.o cartpole_sol.o
PLANT_OBJ = cartpole_plant.o

.PHONY: all run bench clean
all: $(LIB_OBJ) cartpole_example

%.o: %.c
	$(CC) $(CPPFLAGS) $(CFLAGS) -c $< -o $@

cartpole_sol.o: cartpole_sol.c cartpole_sol.h cartpole_funcs.h
cartpole_funcs.o: cartpole_funcs.c cartpole_funcs.h
cartpole_plant.o: cartpole_plant.c cartpole_plant.h
main.o: main.c cartpole_sol.h cartpole_plant.h
bench.o: bench.c cartpole_sol.h cartpole_funcs.h cartpole_plant.h

cartpole_example: main.o $(LIB_OBJ) $(PLANT_OBJ)
	$(CC) $(CFLAGS) $^ -o $@ $(LDLIBS)

cartpole_bench: bench.o $(LIB_OBJ) $(PLANT_OBJ)
	$(CC) $(CFLAGS) $^ -o $@ $(LDLIBS)

run: cartpole_example
	./cartpole_example

bench: cartpole_bench
	./cartpole_bench

clean:
	rm -f *.o cartpole_example cartpole_bench
