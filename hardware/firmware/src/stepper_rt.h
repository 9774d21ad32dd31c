/* The step ring of one axis: the main loop (stepper.c) expands segments into
 * the 16-bit compare ticks of their steps; the board's step interrupt pops
 * one entry per step and programs it into the output-compare unit.
 *
 * Entry = (tick, ctl): the low 16 bits of the board tick of a rising STEP
 * edge, or of an intermediate compare (CTL_WAIT) that only carries a step
 * more than FAR ticks away across timer wraps.  CTL_DIR: set DIR to
 * CTL_DIRLVL (after the previous pulse) before this step.  Consecutive
 * entries are less than FAR ticks apart, so a 16-bit compare reaches each
 * exactly once.
 */
#ifndef STEPPER_RT_H
#define STEPPER_RT_H
#include <stdint.h>
#include "config.h"

#define RING 128                 /* entries per axis (power of two) */
#define FAR 0x8000u
#define WAIT_STEP 0x4000u

#define CTL_WAIT 1
#define CTL_DIR 2
#define CTL_DIRLVL 4

enum { RT_IDLE = 0, RT_STEP = 1, RT_WAIT = 2 };
#define EV_EMPTY 1               /* the ring ran empty: the axis stopped */

/* The interrupt pops entry `tail` right after the compare of entry tail-1
 * happened, and counts each rising edge in `executed`.  Emptying the ring
 * (head = tail) stops the axis after its pending compare. */
struct axis_rt {
    volatile uint8_t tail;       /* consumer (interrupt) */
    volatile uint8_t head;       /* producer (main loop) */
    volatile uint8_t mode;       /* compare unit: idle / next compare is a step / is a wait */
    volatile uint8_t event;
    volatile uint16_t executed;  /* rising edges made (wraps; the main loop unwraps) */
    volatile uint16_t late;      /* rising edges that could not be placed on their tick */
    uint16_t tick[RING];
    uint8_t ctl[RING];
};

extern struct axis_rt stepper_rt[3];

#endif
