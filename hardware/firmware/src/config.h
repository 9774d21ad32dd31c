/* Compile-time configuration of the Main-board firmware.
 *
 * Override any of these on the make command line, e.g.
 *   make -C hardware/firmware CONFIG='-DSTEP_PULSE_TICKS=10'
 * Times are in board ticks (BOARD_CLOCK_HZ, 2 MHz on the ATmega2560: 0.5 us).
 */
#ifndef CONFIG_H
#define CONFIG_H

/* STEP pulse width (high time), at least.  The source names no driver
 * timing; 5-phase pulse/direction drivers typically need >= 1-2 us, so 2.5 us
 * is a safe minimum.  The step interrupt ends the pulse (a forced compare)
 * once it is this long, after computing the next step: the pulses are
 * 4.5-11 us on the pins (longer for the second and third of coinciding axes). */
#ifndef STEP_PULSE_TICKS
#define STEP_PULSE_TICKS 5
#endif

/* DIR set-up time before the next STEP edge (5 us default, same reasoning).
 * DIR changes right after the falling edge of the previous pulse; a reversal
 * whose first step would come sooner than this after the DIR change is
 * moved later (counted as late) rather than risk a lost step.  At the rates
 * the board accepts (max_rate_axis) a reversal always has the time. */
#ifndef DIR_SETUP_TICKS
#define DIR_SETUP_TICKS 10
#endif

/* Segments queued per axis (beyond the running one). */
#ifndef QUEUE_CAPACITY
#define QUEUE_CAPACITY 64
#endif

/* Frames the host may have in flight; the board holds WINDOW-1 ahead. */
#ifndef WINDOW
#define WINDOW 4
#endif

/* Replies kept for resends (>= WINDOW). */
#ifndef REPLY_CACHE
#define REPLY_CACHE 6
#endif

/* Step rates the board sustains (identity), measured in simavr with
 * hardware/firmware/sim/measure.py, three axes stepping on the same ticks
 * and changing segment on the same step: exact up to 41 052 steps/s each
 * at a constant rate (123 156 in total) and up to 33 057 each with
 * accelerating segments (--add 1: the handler also sums the interval;
 * 99 170 in total).  Stated for the heavier case, with a margin; see
 * docs/firmware.md, "Measured figures". */
#ifndef MAX_RATE_AXIS
#define MAX_RATE_AXIS 30000UL
#endif
#ifndef MAX_RATE_TOTAL
#define MAX_RATE_TOTAL 90000UL
#endif

/* A segment that starts an idle axis must have its first step at least this
 * many ticks after it is processed (time to program the compare unit and set
 * DIR); otherwise it is LATE_SEGMENT. */
#ifndef START_MARGIN_TICKS
#define START_MARGIN_TICKS (DIR_SETUP_TICKS + 20)
#endif

/* Default watchdog (ms) and the partial-frame timeout (ms). */
#define WATCHDOG_MS_DEFAULT 150
#define FRAME_TIMEOUT_MS 20

/* Largest frame payload (v2). */
#define MAX_PAYLOAD 160

#define FIRMWARE_NAME "delta-hw-avr 1"

/* ENABLE output level that energises a driver (1: high = energised). */
#ifndef ENABLE_ACTIVE_HIGH
#define ENABLE_ACTIVE_HIGH 1
#endif

#endif
