/* cortex_m_size.c: one static double_pendulum_sol_state, so that its size can be read off the object file:
 *   arm-none-eabi-nm -S cortex_m_size.o   (the size column of double_pendulum_state_probe, in hex)
 */
#include "double_pendulum_sol.h"

static double_pendulum_sol_state double_pendulum_state_probe;

double_pendulum_sol_state* double_pendulum_state_probe_address(void);
double_pendulum_sol_state* double_pendulum_state_probe_address(void) { return &double_pendulum_state_probe; }
