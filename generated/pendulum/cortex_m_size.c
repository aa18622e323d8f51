/* cortex_m_size.c: one static pendulum_sol_state, so that its size can be read off the object file:
 *   arm-none-eabi-nm -S cortex_m_size.o   (the size column of pendulum_state_probe, in hex)
 */
#include "pendulum_sol.h"

static pendulum_sol_state pendulum_state_probe;

pendulum_sol_state* pendulum_state_probe_address(void);
pendulum_sol_state* pendulum_state_probe_address(void) { return &pendulum_state_probe; }
