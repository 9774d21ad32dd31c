/* Faults: latched until clear_fault; every fault but ESTOP ramps the axes
 * down at max_accel with the drivers kept energised; ESTOP (message or input
 * pin) stops pulsing at once.  The watchdog trips when no valid host frame
 * came for watchdog_ms while moving (not while already stopping). */
#include "board.h"
#include "config.h"
#include "fault.h"
#include "stepper.h"

struct fault_state fault;

void fault_init(void)
{
    fault.axis = -1;
    fault.watchdog_ticks = WATCHDOG_MS_DEFAULT * (BOARD_CLOCK_HZ / 1000);
}

void fault_raise(uint8_t code, int8_t axis, uint32_t tick)
{
    if (fault.code == FAULT_NONE) {
        fault.code = code;
        fault.axis = axis;
        fault.tick = tick;
    }
    fault.position_read = 0;
    if (code == FAULT_ESTOP)
        stepper_halt();
    else
        stepper_decelerate();
    board_fault_led(1);
}

void fault_feed(uint32_t now) { fault.last_rx = now; }

uint8_t fault_inhibit(void) { return fault.code == FAULT_ESTOP || board_estop_input(); }

void fault_poll(uint32_t now)
{
    static uint8_t pin_seen;    /* the asserted input was already acted on */
    uint8_t pin = board_estop_input();
    if (board_estop_take() || (pin && !pin_seen))
        fault_raise(FAULT_ESTOP, -1, now);
    pin_seen = pin;
    if (stepper_moving() && !stepper_any_stopping() && now - fault.last_rx > fault.watchdog_ticks)
        fault_raise(FAULT_WATCHDOG, -1, fault.last_rx + fault.watchdog_ticks);
    board_fault_led(fault.code != FAULT_NONE);
}
