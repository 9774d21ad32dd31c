/* The run state of one axis, shared by the main loop and the step interrupt,
 * and the step arithmetic the interrupt executes (portable, inline).
 *
 * A segment `count interval add` (Q12 ticks) steps at
 *   acc = anchor << 12;  repeat count: acc += interval; step at acc >> 12; interval += add
 * The fixed point is kept split: 32-bit ticks + 12-bit fraction, so the
 * interrupt needs no 64-bit arithmetic (the clock wraps modulo 2^32).
 */
#ifndef STEPPER_RT_H
#define STEPPER_RT_H
#include <stdint.h>
#include "config.h"

#define SEG_NEG 1
#define SEG_FINAL 2
#define SEG_ADD 4          /* add != 0 */
#define SEG_DIRPIN 8       /* level of the DIR pin (direction and the axis polarity) */

struct seg {               /* a queued segment, split for the interrupt */
    uint32_t ihi;          /* interval >> 12 */
    int32_t ahi;           /* add >> 12 (arithmetic) */
    uint16_t ifrac;        /* interval & 4095 */
    uint16_t afrac;        /* add & 4095 */
    uint16_t count;
    uint8_t flags;
};

enum { RT_IDLE = 0, RT_STEP = 1, RT_WAIT = 2 };
enum { RT_SAME = 0, RT_DIR = 1, RT_END = 2 };
#define EV_IDLE 1          /* came to rest after a final (or stop) segment */
#define EV_UNDERRUN 2      /* a non-final segment ended with nothing queued */

#define QSLOTS (QUEUE_CAPACITY + 1)

struct axis_rt {
    volatile uint32_t next;     /* tick of the scheduled rising edge */
    uint32_t ihi;               /* interval of the step after `next` */
    int32_t ahi;
    uint16_t frac;              /* fraction of acc */
    uint16_t ifrac, afrac;
    uint16_t left;              /* steps of the segment not yet executed (incl. `next`) */
    uint16_t cnt;               /* steps of the segment */
    uint8_t flags;              /* SEG_* of the running segment */
    volatile uint8_t mode;      /* RT_IDLE / RT_STEP / RT_WAIT (board's compare state) */
    volatile uint8_t halt;      /* stop after the pulse in progress */
    uint8_t stopping;           /* ramp segments do not count as done */
    volatile uint8_t event;     /* EV_* for the main loop */
    uint32_t wait_ref;          /* RT_WAIT: tick of the last intermediate compare */
    int32_t base;               /* position before the running segment */
    uint32_t exec_base;         /* pulses before the running segment */
    uint32_t done;              /* segments completed */
    uint32_t late;              /* rising edges that could not be placed on their tick */
    volatile uint8_t qhead;     /* producer (main loop) */
    volatile uint8_t qtail;     /* consumer (interrupt) */
    struct seg q[QSLOTS];
};

extern struct axis_rt stepper_rt[3];

/* load segment s anchored at the tick of the step just made (or the anchor) */
static inline void stepper_rt_load(struct axis_rt *a, const struct seg *s, uint32_t anchor)
{
    uint16_t f = s->ifrac + s->afrac;
    a->next = anchor + s->ihi;
    a->frac = s->ifrac;
    a->ihi = s->ihi + s->ahi + (f >> 12);
    a->ifrac = f & 0xFFF;
    a->ahi = s->ahi;
    a->afrac = s->afrac;
    a->cnt = a->left = s->count;
    a->flags = s->flags;
}

/* the running segment ended (or the axis is halted): account it, start the next */
static inline uint8_t stepper_rt_segment_end(struct axis_rt *a)
{
    uint8_t f = a->flags;
    uint16_t n = a->cnt - a->left;
    a->base += (f & SEG_NEG) ? -(int32_t)n : (int32_t)n;
    a->exec_base += n;
    if (a->left == 0 && !a->stopping)
        a->done++;
    uint8_t ended = a->left == 0;
    a->cnt = a->left = 0;
    if (a->halt || !ended || (f & SEG_FINAL)) {
        a->event |= EV_IDLE;
        return RT_END;
    }
    uint8_t t = a->qtail;
    if (t == a->qhead) {
        a->event |= a->stopping ? EV_IDLE : EV_UNDERRUN;
        return RT_END;
    }
    stepper_rt_load(a, &a->q[t], a->next);
    a->qtail = (uint8_t)(t + 1) == QSLOTS ? 0 : t + 1;
    return ((a->flags ^ f) & SEG_DIRPIN) ? RT_DIR : RT_SAME;
}

/* After the rising edge at a->next: account it and compute the next one.
 * RT_SAME: next edge at a->next, same direction; RT_DIR: next edge in the
 * other direction (a->flags & SEG_NEG); RT_END: the axis stops. */
static inline uint8_t stepper_rt_after_step(struct axis_rt *a)
{
    if (--a->left && !a->halt) {
        uint16_t f = a->frac + a->ifrac;
        a->next += a->ihi + (f >> 12);
        a->frac = f & 0xFFF;
        if (a->flags & SEG_ADD) {
            uint16_t g = a->ifrac + a->afrac;
            a->ihi += a->ahi + (g >> 12);
            a->ifrac = g & 0xFFF;
        }
        return RT_SAME;
    }
    return stepper_rt_segment_end(a);
}

/* close the accounting of an axis stopped between pulses (interrupts disabled) */
static inline void stepper_rt_finish(struct axis_rt *a)
{
    uint16_t n = a->cnt - a->left;
    a->base += (a->flags & SEG_NEG) ? -(int32_t)n : (int32_t)n;
    a->exec_base += n;
    a->cnt = a->left = 0;
    a->event |= EV_IDLE;
}

#endif
