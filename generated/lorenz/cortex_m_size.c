/* cortex_m_size.c: one static lorenz_sol_state, so that its size can be read off the object file:
 *   arm-none-eabi-nm -S cortex_m_size.o   (the size column of lorenz_state_probe, in hex)
 */
#include "lorenz_sol.h"

static lorenz_sol_state lorenz_state_probe;

lorenz_sol_state* lorenz_state_probe_address(void);
lorenz_sol_state* lorenz_state_probe_address(void) { return &lorenz_state_probe; }
