/* cortex_m_size.c: one static cartpole_sol_state, so that its size can be read off the object file:
 *   arm-none-eabi-nm -S cortex_m_size.o   (the size column of cartpole_state_probe, in hex)
 */
#include "cartpole_sol.h"

static cartpole_sol_state cartpole_state_probe;

cartpole_sol_state* cartpole_state_probe_address(void);
cartpole_sol_state* cartpole_state_probe_address(void) { return &cartpole_state_probe; }
