/* bas.h on its own, compiled with -std=c99 -Wall -Wextra -Werror -pedantic by
 * tests/it/header.rs: every declaration must be valid strict C. */
#include "bas.h"

/* The storage type has the controller's size; its alignment is at least the
 * controller's (C99 has no static assertion: a negative array size fails to compile). */
typedef char bas_size_ok[(sizeof(bas_controller_storage) == BAS_CONTROLLER_SIZE) ? 1 : -1];
typedef char bas_status_is_32_bits[(sizeof(bas_status) == 4) ? 1 : -1];
typedef char bas_max_actions_ok[(BAS_MAX_ACTIONS == 4) ? 1 : -1];

int bas_header_only_marker(void);
int bas_header_only_marker(void) { return BAS_OK + (int)BAS_UNLIMITED; }

#if defined(BAS_EXPECT_CORTEX_M)
/* Built with arm-none-eabi-gcc for a Cortex-M4F: the 32-bit layout and the DWT path. */
#if !defined(BAS_CORTEX_M)
#error "BAS_CORTEX_M is not defined for a Cortex-M target"
#endif
typedef char bas_m4f_size_ok[(BAS_CONTROLLER_SIZE == 1072 && BAS_CONTROLLER_ALIGN == 4) ? 1 : -1];
bas_status (*const bas_dwt_entry)(bas_controller *, const float *, size_t, uint32_t,
                                  bas_decision *) = bas_decide_dwt;
#endif
