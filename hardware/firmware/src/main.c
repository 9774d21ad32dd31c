/* Main-board firmware: the PC <-> board link protocol (hardware/PROTOCOL.md)
 * driving three STEP/DIR/ENABLE axes.  The main loop decodes frames, runs
 * commands and polls faults; step timing is all in the board's interrupts. */
#include "board.h"
#include "fault.h"
#include "frame.h"
#include "stepper.h"

int main(void)
{
    board_init();
    stepper_init();
    fault_init();
    __asm__ __volatile__("sei");
    uint32_t ms = board_millis() - 1;
    for (;;) {
        int16_t c;
        while ((c = board_uart_get()) >= 0)
            frame_feed((uint8_t)c, ms);
        /* the periodic work once a millisecond (or when an interrupt asks) */
        uint32_t now_ms = board_millis();
        if (now_ms != ms || board_wake_take()) {
            ms = now_ms;
            frame_poll(ms);
            fault_poll(board_clock());  /* first: an axis the estop input halted is no underrun */
            stepper_poll();
        }
        board_idle();
    }
}
