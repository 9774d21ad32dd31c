/* Latched faults, stopping, the watchdog and the emergency stop. */
#ifndef FAULT_H
#define FAULT_H
#include <stdint.h>

enum {
    FAULT_NONE = 0, FAULT_WATCHDOG = 1, FAULT_UNDERRUN = 2, FAULT_LATE_SEGMENT = 3,
    FAULT_STEP_RATE = 4, FAULT_POSITION_LIMIT = 5, FAULT_ESTOP = 6, FAULT_BAD_SEGMENT = 7,
};

struct fault_state {
    uint8_t code;
    int8_t axis;
    uint8_t position_read;
    uint32_t tick;
    uint32_t watchdog_ticks;
    uint32_t last_rx;           /* tick of the last valid host frame */
};

extern struct fault_state fault;

void fault_init(void);
void fault_raise(uint8_t code, int8_t axis, uint32_t tick);
void fault_feed(uint32_t now);          /* a valid frame arrived */
void fault_poll(uint32_t now);          /* watchdog, estop input, LED */
uint8_t fault_inhibit(void);            /* no new motion may start (ESTOP) */

#endif
