/* The board interface: everything the portable firmware needs from a chip.
 *
 * Porting to another MCU (STM32, RP2040, ...) is one new board_<chip>.c that
 * implements these functions and, for each axis, a step interrupt that
 * follows the contract in stepper_rt.h (it runs the segments of the axis's
 * ring: the timer hardware raises STEP on each step's tick, the interrupt
 * ends the pulse and computes and programs the next rising edge).
 */
#ifndef BOARD_H
#define BOARD_H
#include <stdint.h>

/* board clock: 32-bit, wrapping, BOARD_CLOCK_HZ ticks per second */
#define BOARD_CLOCK_HZ 2000000UL

void board_init(void);
uint32_t board_clock(void);          /* current tick */
uint32_t board_millis(void);         /* free-running millisecond counter */

/* critical sections (the step interrupts share the run state) */
typedef uint8_t irqstate_t;
irqstate_t board_irq_save(void);
void board_irq_restore(irqstate_t s);

/* UART to the host */
int16_t board_uart_get(void);        /* next received byte or -1 */
uint8_t board_uart_try_put(uint8_t b);  /* queue a byte; 0 when the buffer is full */
uint32_t board_uart_overruns(void);  /* received bytes lost to a full buffer */

/* drivers */
void board_enable(uint8_t axis, uint8_t on);
void board_dir(uint8_t axis, uint8_t negative);   /* DIR pin level (polarity applied by caller) */

/* step timing (the run state and segment ring of each axis: stepper_rt.h).
 * Start an idle axis on the segment in its ring slot `next`, anchored at
 * board tick `anchor`; the caller has checked that the first step is at least
 * START_MARGIN_TICKS ahead.  Called with interrupts disabled. */
void board_step_start(uint8_t axis, uint32_t anchor);
/* end the running segment after the step already programmed (a stop ramp is
 * then queued behind it).  Called with interrupts disabled. */
void board_step_cut(uint8_t axis);
/* stop an axis at once (no further rising edge; the queue stays for the
 * caller to drop).  Returns 1 when a pulse has just risen and its interrupt
 * is pending: that interrupt ends it and stops.  Called with interrupts
 * disabled (also from the estop input's interrupt). */
uint8_t board_step_cancel(uint8_t axis);
/* the rising edge programmed has happened (its interrupt pending).  Called
 * with interrupts disabled, in RT_STEP. */
uint8_t board_step_risen(uint8_t axis);
/* one instant of the axis's step interrupt state: the running segment's
 * steps left after the programmed one, the ring slot taken next, and (the
 * result) 1 while the programmed edge is still to come.  Callable with
 * interrupts on (it disables them for a few cycles). */
uint8_t board_step_snapshot(uint8_t axis, uint16_t *left, uint8_t *next);

/* emergency-stop input (1 = asserted) and its latch set by the pin interrupt */
uint8_t board_estop_input(void);
uint8_t board_estop_take(void);      /* 1 once after each assertion edge */

void board_fault_led(uint8_t on);

/* sleep until there is work: a received byte, the next millisecond tick, or
 * a wake-up from an interrupt (an axis stopped, the estop input) */
void board_idle(void);
uint8_t board_wake_take(void);       /* 1 once after such a wake-up */

#endif
